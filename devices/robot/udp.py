"""The DaNI robot over UDP (protocol in :mod:`lbg_net.devices.robot.protocol`).

The proxy side of the link: a non-blocking socket that sends one wheel-speed
command per service cycle and, at each poll, drains every datagram that arrived,
keeps the newest valid feedback and counts the rest in :attr:`UdpRobotLink.rejects`
by kind. A link without valid feedback for ``link_timeout_s`` is silent: poll
returns None and the robot proxy faults with zero output. The robot stops its
motors on its own after the deadman timeout sent in every command.
"""

from __future__ import annotations

import logging
import math
import os
import socket
import time
from dataclasses import dataclass

from lbg_net.devices.robot import protocol as proto
from lbg_net.devices.robot.base import RobotFeedback, RobotLink
from lbg_net.control.skid_steer import SkidSteerParams, body_velocity

from lbg_net.bus.config import positive
from lbg_net.errors import DeviceError

log = logging.getLogger("lbg_net.devices.robot.udp")


@dataclass(frozen=True)
class UdpRobotLinkParams:
    """``host``/``port``: the robot (sbRIO) address; ``bind_host``/``bind_port``: this
    end (port 0: any free port); ``link_timeout_s``: feedback silence that makes the
    link lost; ``deadman_s``: the timeout the robot applies to our commands;
    ``odometry``: dead-reckon the pose from the encoder speeds when the robot sends
    none; ``check_source``: accept datagrams only from ``host:port``."""

    host: str
    port: int = proto.DEFAULT_PORT
    bind_host: str = "0.0.0.0"
    bind_port: int = 0
    link_timeout_s: float = 0.25
    deadman_s: float = 0.25
    probe_timeout_s: float = 1.0
    odometry: bool = True
    check_source: bool = True
    kinematics: SkidSteerParams = SkidSteerParams()

    def __post_init__(self) -> None:
        if not self.host:
            raise ValueError("host must name the robot")
        if not 1 <= self.port <= 65535:
            raise ValueError(f"port must be in 1..65535 (got {self.port})")
        if not 0 <= self.bind_port <= 65535:
            raise ValueError(f"bind_port must be in 0..65535 (got {self.bind_port})")
        positive("link_timeout_s", self.link_timeout_s)
        positive("probe_timeout_s", self.probe_timeout_s)
        lo, hi = proto.DEADMAN_MIN_MS / 1000, proto.DEADMAN_MAX_MS / 1000
        if not lo <= self.deadman_s <= hi:
            raise ValueError(f"deadman_s must be in [{lo}, {hi}] (got {self.deadman_s})")


def _wrap(angle: float) -> float:
    return (angle + math.pi) % (2 * math.pi) - math.pi


def new_session_id() -> int:
    return int.from_bytes(os.urandom(4), "big")


def stamp_ms(now: float | None = None) -> int:
    return int((time.monotonic() if now is None else now) * 1000) & 0xFFFFFFFF


class UdpRobotLink(RobotLink):
    Params = UdpRobotLinkParams

    def __init__(self, params: UdpRobotLinkParams):
        self.params = params
        self.kinematics = params.kinematics
        self.rejects: dict[str, int] = {}
        self.send_errors = 0
        self.received = 0
        self.robot_rx_rejects = 0
        self.robot_flags = 0  # flags of the newest feedback (protocol.Flag)
        self.session = new_session_id()
        self.seq = 0
        self.guard = proto.SequenceGuard(params.link_timeout_s)
        self._sock: socket.socket | None = None
        self._robot: tuple[str, int] | None = None
        self._fresh_at = -math.inf
        self._latest: RobotFeedback | None = None
        self._wrapped: float | None = None  # last heading on the wire, for unwrapping
        self._heading = 0.0
        self._odo = (0.0, 0.0, 0.0)
        self._last_stamp: int | None = None

    # -- lifecycle -----------------------------------------------------------
    def open(self) -> None:
        p = self.params
        try:
            info = socket.getaddrinfo(p.host, p.port, socket.AF_INET, socket.SOCK_DGRAM)
        except socket.gaierror as exc:
            raise DeviceError(f"robot host {p.host!r}: cannot resolve ({exc.strerror})") from None
        self._robot = info[0][4][:2]
        sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        try:
            sock.bind((p.bind_host, p.bind_port))
        except OSError as exc:
            sock.close()
            raise DeviceError(f"cannot bind UDP {p.bind_host}:{p.bind_port}: {exc.strerror}") from None
        sock.setblocking(False)
        self._sock = sock
        self._transmit(proto.Heartbeat())  # the robot learns where to send feedback, motors stay put
        log.info("UDP link to robot %s:%d from %s:%d (session %#010x)",
                 *self._robot, *sock.getsockname(), self.session)

    def close(self) -> None:
        if self._sock is None:
            return
        for _ in range(2):  # a datagram can be lost; the robot's deadman covers the rest
            self.send_wheel_speeds(0.0, 0.0)
        # goodbye: the robot stops and lets the next proxy (or probe) in without waiting
        self._transmit(proto.Command(0.0, 0.0, round(self.params.deadman_s * 1000), proto.CommandFlag.RELEASE))
        self._sock.close()
        self._sock = None

    @property
    def local_address(self) -> tuple[str, int]:
        if self._sock is None:
            raise DeviceError("UDP link is not open")
        return self._sock.getsockname()

    # -- sending -------------------------------------------------------------
    def _send(self, left_rad_s: float, right_rad_s: float) -> None:
        deadman_ms = round(self.params.deadman_s * 1000)
        self._transmit(proto.Command(left_rad_s, right_rad_s, deadman_ms))

    def _transmit(self, body: proto.Body) -> None:
        if self._sock is None:
            return
        self.seq += 1
        data = proto.pack(body, session=self.session, seq=self.seq, stamp_ms=stamp_ms())
        try:
            self._sock.sendto(data, self._robot)
        except OSError as exc:  # no route, refused: the silence shows up in poll as a lost link
            self.send_errors += 1
            if self.send_errors == 1:
                log.warning("cannot send to robot %s:%d: %s (further errors counted only)", *self._robot, exc)

    # -- receiving -----------------------------------------------------------
    def _reject(self, kind: str, detail: str) -> None:
        n = self.rejects.get(kind, 0) + 1
        self.rejects[kind] = n
        if n == 1:
            log.warning("dropped datagram from robot link (%s): %s (further ones counted only)", kind, detail)

    def poll(self, now: float) -> RobotFeedback | None:
        while self._sock is not None:
            try:
                data, addr = self._sock.recvfrom(proto.MAX_DATAGRAM + 1)
            except BlockingIOError:
                break
            except OSError:  # e.g. an ICMP error surfaced on the socket: nothing to read
                break
            self._accept(data, addr, now)
        if now - self._fresh_at > self.params.link_timeout_s:
            return None
        return self._latest

    def _accept(self, data: bytes, addr: tuple, now: float) -> None:
        if self.params.check_source and addr[:2] != self._robot:
            self._reject("source", f"datagram from {addr[0]}:{addr[1]}, robot is {self._robot[0]}:{self._robot[1]}")
            return
        try:
            dg = proto.unpack(data)
            if dg.type is proto.MsgType.COMMAND:
                raise proto.ProtocolError("type", "a COMMAND datagram sent to the proxy")
            if self.guard.check(dg, now):
                log.info("robot session %#010x from %s:%d", dg.session, *addr[:2])
                self._last_stamp = None
        except proto.ProtocolError as exc:
            self._reject(exc.kind, exc.detail)
            return
        if isinstance(dg.body, proto.Feedback):
            self._latest = self._to_feedback(dg.body, dg.stamp_ms)
            self._fresh_at = now
            self.received += 1

    def _to_feedback(self, fb: proto.Feedback, stamp: int) -> RobotFeedback:
        self.robot_rx_rejects = fb.rx_rejects
        self.robot_flags = fb.flags
        if fb.rx_rejects:
            self.rejects["robot_side"] = fb.rx_rejects
        if fb.has(proto.Flag.POSE_VALID):
            x, y = fb.x_m, fb.y_m
            heading = self._unwrap(fb.heading_rad)
        elif self.params.odometry:
            x, y, heading = self._dead_reckon(fb, stamp)
        else:
            x = y = heading = 0.0
        sim = fb.has(proto.Flag.SIM)
        return RobotFeedback(
            x, y, heading, fb.wheel_left_rad_s, fb.wheel_right_rad_s, fb.distance_m, fb.servo_angle_rad,
            fb.has(proto.Flag.ECHO_VALID), fb.range_m,
            collision=sim and fb.has(proto.Flag.COLLISION),
            collisions=fb.collisions if sim else 0,
            finished=sim and fb.has(proto.Flag.FINISHED),
        )

    def _unwrap(self, wrapped: float) -> float:
        """Continuous heading from the robot's [-π, π] one (like the in-process sim's)."""
        if self._wrapped is None:
            self._heading = wrapped
        else:
            self._heading += _wrap(wrapped - self._wrapped)
        self._wrapped = wrapped
        return self._heading

    def _dead_reckon(self, fb: proto.Feedback, stamp: int) -> tuple[float, float, float]:
        """Integrate eq. 32-34 over the robot's own clock (stamps), gaps capped at 0.2 s."""
        x, y, h = self._odo
        if self._last_stamp is not None:
            dt = min(((stamp - self._last_stamp) & 0xFFFFFFFF) / 1000.0, 0.2)
            v, w = body_velocity(self.kinematics, fb.wheel_left_rad_s, fb.wheel_right_rad_s)
            h += w * dt
            x += v * math.cos(h) * dt
            y += v * math.sin(h) * dt
        self._last_stamp = stamp
        self._odo = (x, y, h)
        return self._odo

    # -- diagnostics ---------------------------------------------------------
    @classmethod
    def probe(cls, params: UdpRobotLinkParams) -> str:
        """Send zero commands until a valid feedback datagram comes back; describe it.

        Raises DeviceError naming the address and what was (not) received."""
        link = cls(params)
        link.open()
        try:
            start = time.monotonic()
            deadline = start + params.probe_timeout_s
            while time.monotonic() < deadline:
                link.send_wheel_speeds(0.0, 0.0)
                time.sleep(0.02)
                fb = link.poll(time.monotonic())
                if fb is not None:
                    rtt = time.monotonic() - start
                    flags = link.robot_flags
                    return (
                        f"{'simulated ' if flags & proto.Flag.SIM else ''}DaNI at {params.host}:{params.port}: "
                        f"protocol v{proto.VERSION}, session {link.guard.session:#010x}, first feedback after "
                        f"{rtt * 1e3:.1f} ms; wheels {fb.wheel_left_rad_s:+.2f}/{fb.wheel_right_rad_s:+.2f} rad/s, "
                        f"pose {'reported' if flags & proto.Flag.POSE_VALID else 'dead-reckoned'}, echo "
                        f"{f'{fb.distance_m:.2f} m at {fb.angle_rad:+.2f} rad' if fb.echo_valid else 'none'}, "
                        f"robot deadman {'engaged' if flags & proto.Flag.DEADMAN else 'off'}, robot-side rejects "
                        f"{link.robot_rx_rejects}, our rejects {dict(link.rejects) or 'none'}"
                    )
            seen = f"rejected {link.rejects}" if link.rejects else "nothing received"
            raise DeviceError(
                f"no valid feedback from robot {params.host}:{params.port} within {params.probe_timeout_s} s "
                f"({seen}; send errors {link.send_errors}): is the robot program running, the address and "
                f"port right, UDP {params.port} open in the firewall, and no other proxy connected?"
            )
        finally:
            link.close()
