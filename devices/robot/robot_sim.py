"""The robot side of the DaNI UDP protocol, simulated: what the LabVIEW program on
the sbRIO does, with the simulated body of :mod:`physics` in a :mod:`world`.

Each tick it drains the socket (valid commands set the wheel speeds; anything else
is counted and dropped), applies the robot-side deadman (no valid command for the
command's timeout: motors to zero, on its own), advances the body and sends one
feedback datagram to the proxy that spoke last. It also reports the simulator
extension (collision flag and count, goal reached) flagged ``SIM``.
"""

from __future__ import annotations

import logging
import math
import socket
import threading
from dataclasses import dataclass
from pathlib import Path

from lbg_net.devices.robot import protocol as proto
from lbg_net.sim.world.robot import OdometryParams, SimRobotBody, SimRobotParams
from lbg_net.control.skid_steer import SkidSteerParams
from lbg_net.devices.robot.udp import new_session_id, stamp_ms
from lbg_net.sim.world.obstacles import UltrasonicParams, World

from lbg_net.bus.config import positive
from lbg_net.errors import ConfigError, DeviceError

log = logging.getLogger("lbg_net.devices.robot.robot_sim")


@dataclass(frozen=True)
class RobotSimParams:
    """``port`` 0 binds any free port (see :attr:`RobotSimulator.address`).
    ``rate_hz``: physics and feedback rate (50-100 Hz like the real robot).
    ``peer_hold_s``: keep sending feedback this long after the proxy fell silent.
    ``report_pose``: false emulates a robot without localisation (proxy dead-reckons).
    ``episode``: live (the ``sim_robot`` service); a change puts the robot back at the
    world's start, standing (a new study trial, docs/studies.md)."""

    world: Path
    port: int = proto.DEFAULT_PORT
    bind: str = "127.0.0.1"
    rate_hz: float = 100.0
    peer_hold_s: float = 5.0
    report_pose: bool = True
    kinematics: SkidSteerParams = SkidSteerParams()
    ultrasonic: UltrasonicParams = UltrasonicParams()
    wheel_time_constant_s: float = 0.05
    seed: int = 0
    episode: int = 0
    odometry: OdometryParams = OdometryParams()

    def __post_init__(self) -> None:
        if not 0 <= self.port <= 65535:
            raise ValueError(f"port must be in 0..65535 (got {self.port})")
        positive("rate_hz", self.rate_hz)
        positive("peer_hold_s", self.peer_hold_s)


class RobotSimulator:
    def __init__(self, params: RobotSimParams):
        if not params.world.is_file():
            raise ConfigError(f"world file not found: {params.world}", key="world")
        self.params = params
        self.body = SimRobotBody(
            World.load(params.world),
            SimRobotParams(str(params.world), params.kinematics, params.ultrasonic,
                           params.wheel_time_constant_s, params.seed, params.odometry),
        )
        self.session = new_session_id()
        self.seq = 0
        self.rejects: dict[str, int] = {}
        # A new controller may take over once the current one has been silent longer
        # than the deadman timeout: the motors are stopped by then.
        self.guard = proto.SequenceGuard(proto.DEADMAN_DEFAULT_MS / 1000.0)
        self.peer: tuple[str, int] | None = None
        self.peer_seen = -math.inf
        self.ack_seq = 0
        self.last_command_at = -math.inf
        self.deadman_s = proto.DEADMAN_DEFAULT_MS / 1000.0
        self.deadman = True  # no command yet: motors stopped
        self._sock: socket.socket | None = None
        self._last_tick: float | None = None

    # -- socket --------------------------------------------------------------
    def open(self) -> None:
        sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        try:
            sock.bind((self.params.bind, self.params.port))
        except OSError as exc:
            sock.close()
            raise DeviceError(f"sim-robot cannot bind UDP {self.params.bind}:{self.params.port}: {exc.strerror}") from None
        sock.setblocking(False)
        self._sock = sock

    @property
    def address(self) -> tuple[str, int]:
        if self._sock is None:
            raise DeviceError("sim-robot socket is not open")
        return self._sock.getsockname()

    def reset_world(self) -> None:
        """Back at the world's start, standing (the deadman and the controller session stay)."""
        self.body.reset()
        log.info("robot put back at the world's start")

    def close(self) -> None:
        self.body.command(0.0, 0.0)
        if self._sock is not None:
            self._sock.close()
            self._sock = None

    # -- protocol ------------------------------------------------------------
    def _reject(self, kind: str, detail: str) -> None:
        n = self.rejects.get(kind, 0) + 1
        self.rejects[kind] = n
        if n == 1:
            log.warning("dropped datagram (%s): %s (further ones counted only)", kind, detail)

    @property
    def rx_rejects(self) -> int:
        return sum(self.rejects.values())

    def handle(self, data: bytes, addr: tuple[str, int], now: float) -> None:
        """Validate one datagram; a valid command drives the motors, nothing else does."""
        try:
            dg = proto.unpack(data)
            if dg.type is proto.MsgType.FEEDBACK:
                raise proto.ProtocolError("type", "a FEEDBACK datagram sent to the robot")
            if self.guard.check(dg, now):
                log.info("controller session %#010x from %s:%d", dg.session, *addr[:2])
        except proto.ProtocolError as exc:
            self._reject(exc.kind, exc.detail)
            return
        self.peer, self.peer_seen = addr[:2], now
        if isinstance(dg.body, proto.Command):
            self.ack_seq = dg.seq
            self.last_command_at = now
            self.deadman_s = self.guard.takeover_s = proto.deadman_s(dg.body)
            if self.deadman:
                log.info("commands resumed")
            self.deadman = False
            self.body.command(dg.body.left_rad_s, dg.body.right_rad_s)
            if dg.body.flags & proto.CommandFlag.RELEASE:
                self.body.command(0.0, 0.0)
                self.deadman = True
                self.guard.release()
                log.info("controller session %#010x released; motors stopped", dg.session)

    def _check_deadman(self, now: float) -> None:
        if not self.deadman and now - self.last_command_at > self.deadman_s:
            self.deadman = True
            self.body.command(0.0, 0.0)
            log.warning("deadman: no command for %.3f s, motors stopped", self.deadman_s)

    def feedback(self) -> proto.Feedback:
        b = self.body
        echo = b.sense()
        flags = proto.Flag.SIM
        if self.params.report_pose:
            flags |= proto.Flag.POSE_VALID
        if echo.valid:
            flags |= proto.Flag.ECHO_VALID
        if self.deadman:
            flags |= proto.Flag.DEADMAN
        if b.collision:
            flags |= proto.Flag.COLLISION
        if b.finished:
            flags |= proto.Flag.FINISHED
        ox, oy, oh, _, _ = b.odometry  # the robot's dead-reckoned pose, not the simulator's body
        pose = (ox, oy, (oh + math.pi) % (2 * math.pi) - math.pi) if self.params.report_pose else (0, 0, 0)
        return proto.Feedback(
            self.ack_seq, b.left, b.right, *pose, echo.distance_m, echo.angle_rad,
            b.p.ultrasonic.range_m, flags, b.collisions, self.rx_rejects,
        )

    def tick(self, now: float) -> None:
        """One robot cycle at time ``now`` (s, monotonic)."""
        while self._sock is not None:
            try:
                data, addr = self._sock.recvfrom(proto.MAX_DATAGRAM + 1)
            except BlockingIOError:
                break
            except OSError:  # an ICMP error from a vanished proxy surfaced here; read on next tick
                break
            self.handle(data, addr, now)
        self._check_deadman(now)
        if self._last_tick is not None:
            self.body.step(min(now - self._last_tick, 0.1))
        self._last_tick = now
        if self.peer is not None and now - self.peer_seen <= self.params.peer_hold_s and self._sock is not None:
            self.seq += 1
            data = proto.pack(self.feedback(), session=self.session, seq=self.seq, stamp_ms=stamp_ms(now))
            try:
                self._sock.sendto(data, self.peer)
            except OSError:
                pass  # the proxy is gone; its silence ends feedback after peer_hold_s

    def run(self, stop: threading.Event) -> None:
        from lbg_net.bus.runtime import RateLoop

        RateLoop(self.params.rate_hz).run(self.tick, stop)
