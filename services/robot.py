"""Robot proxy service: owns robot safety.

Each cycle it drives the robot with the newest drive command only if that command
is younger than ``timeout_s`` and every watched operator station is alive
(liveliness tokens); otherwise it commands zero wheel speed and reports why.
A link that returns nothing fresh is a fault, with zero output, until it recovers.
An e-stop (:mod:`lbg_net.bus.estop`) latches zero wheel speed, in this loop and in the
driver, until a signed release.

The checks run from the proxy's own fixed-rate loop, not on message arrival, so
silence stops the robot as surely as a message does. Because that loop owns the
robot's safety it runs at SCHED_FIFO ``realtime_priority`` where permitted (a
warning otherwise); the bus threads that deliver drive commands and liveliness
events are raised just below it (on a loaded host a normal-priority proxy loop
was seen stalling 100 ms, which alone breaks a 0.3 s stop deadline).
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

from lbg_net.control.skid_steer import body_velocity, wheel_speeds
from lbg_net.bus.linkwatch import AliveWatch, RouterLink
from lbg_net.bus.estop import EstopConfig, EstopLatch
from lbg_net.bus.messages import DRIVE, ROBOT_ESTOP, ROBOT_STATE, ROBOT_TRUTH, ULTRASONIC, RobotState, UltrasonicReading
from lbg_net.bus.config import check_range, check_realtime_priority
from lbg_net.bus.runtime import RealtimeBoost, Service, set_realtime
from lbg_net.devices.robot.base import RobotFeedback
from lbg_net.errors import ConfigError


@dataclass(frozen=True)
class RobotProxyParams:
    rate_hz: float = 50.0
    timeout_s: float = 0.25
    watch: tuple[str, ...] = ()   # services whose liveliness token must be present
    max_linear_m_s: float = 0.6
    max_angular_rad_s: float = 2.5
    require_router: bool = False  # stop while this session has no router (multi-host setups)
    drive_max_rate_hz: float = 200.0  # drive commands beyond this rate are dropped and counted
    realtime_priority: int = 10   # SCHED_FIFO priority of the proxy loop (0: normal scheduling)
    estop: EstopConfig = EstopConfig()
    #: live: a change puts a simulated robot back at its world's start, standing (the study
    #: executor's reset between trials); refused for a real robot (the experimenter carries it)
    episode: int = 0

    def __post_init__(self) -> None:
        check_realtime_priority(self.realtime_priority)
        check_range(self, 0.0, 1e4, "rate_hz", "drive_max_rate_hz", above=True)
        check_range(self, 0.0, 60.0, "timeout_s", above=True)
        check_range(self, 0.0, 10.0, "max_linear_m_s", above=True)
        check_range(self, 0.0, 100.0, "max_angular_rad_s", above=True)
        check_range(self, 0, 2**62, "episode")


class RobotProxyService(Service):
    KIND = "robot"
    Params = RobotProxyParams
    LIVE_PARAMS = ("episode",)

    def setup(self) -> None:
        self.device.open()
        p = self.params
        # before the drive subscription: a start during an e-stop is latched from the first cycle
        self.estop = EstopLatch(self.bus, self.name, p.estop, self.bus.publisher(ROBOT_ESTOP),
                                self.device.set_estop, self.log)
        self._boost = RealtimeBoost(p.realtime_priority, self.log)
        if p.realtime_priority:
            set_realtime(p.realtime_priority, self.log)
        # the handler only raises the delivering thread; the loop reads the latest command
        self.drive_sub = self.bus.subscriber(DRIVE, lambda _cmd: self._boost(), max_rate_hz=p.drive_max_rate_hz)
        self.router_link = RouterLink(self.bus.session) if self.params.require_router else None
        self.state_pub = self.bus.publisher(ROBOT_STATE)
        self.truth_pub = self.bus.publisher(ROBOT_TRUTH)  # used only by a simulated robot
        self.echo_pub = self.bus.publisher(ULTRASONIC)
        self.liveness = AliveWatch(self.bus, self.params.watch, on_event=self._boost)
        self.stop_reason = "no command yet"
        self.driving_since: float | None = None

    def prepare_params(self, new: RobotProxyParams) -> None:
        if new.episode != self.params.episode and not self.device.resets_world:
            raise ConfigError(f"the {type(self.device).__name__} driver drives a real robot, which software cannot "
                              "put back at the start (the experimenter does)", key=f"services.{self.name}.params.episode")

    def apply_params(self, new: RobotProxyParams, prepared=None) -> None:
        if new.episode != self.params.episode:
            self.device.reset_world()
            self.log.info("episode %d: robot back at the world's start", new.episode)
        self.params = new

    def _command(self, now: float) -> tuple[float, float, str]:
        if self.estop.latched:
            return 0.0, 0.0, f"e-stop latched ({self.estop.engaged_by})"
        if self.router_link is not None and not self.router_link.connected():
            return 0.0, 0.0, "no router connection"
        missing = self.liveness.missing(now)
        if missing:
            return 0.0, 0.0, f"operator station not alive: {', '.join(missing)}"
        rec = self.drive_sub.latest()
        if rec is None:
            return 0.0, 0.0, "no command yet"
        if now - rec.received_s > self.params.timeout_s:
            return 0.0, 0.0, f"drive command older than {self.params.timeout_s:.3f} s"
        p = self.params
        v = min(max(rec.msg.linear_m_s, -p.max_linear_m_s), p.max_linear_m_s)
        w = min(max(rec.msg.angular_rad_s, -p.max_angular_rad_s), p.max_angular_rad_s)
        return v, w, ""

    def step(self, now: float) -> None:
        fb = self.device.poll(now)
        if fb is None:
            # zero output while the link is lost, so a robot that comes back does not
            # start on a command issued while nobody could see it
            self.device.send_wheel_speeds(0.0, 0.0)
            self.set_fault("robot link silent")
            return
        if self.state == "fault":
            self.clear_fault()
        v, w, reason = self._command(now)
        left, right = wheel_speeds(self.device.kinematics, v, w)
        if reason and reason != self.stop_reason:
            self.log.info("stopping robot: %s", reason)
        self.stop_reason = reason
        self.device.send_wheel_speeds(left, right)
        lin, ang = body_velocity(self.device.kinematics, fb.wheel_left_rad_s, fb.wheel_right_rad_s)
        seq = self.next_seq()
        truth = self.device.true_state()
        if truth is not None:   # a simulator's body: the same cycle and seq as the state, sent first so
            # whatever acts on the state (the study's goal line) has the truth before it
            self.truth_pub.put(_robot_state(seq, now, *truth, reason))
        self.state_pub.put(_robot_state(seq, now, fb, lin, ang, reason))
        self.echo_pub.put(UltrasonicReading(
            seq=seq, stamp_s=now, distance_m=fb.distance_m, angle_rad=fb.angle_rad,
            range_m=fb.range_m, valid=fb.echo_valid,
        ))

    def health_detail(self) -> str:
        return self.fault_detail or self.stop_reason

    def health(self):
        # datagrams the robot link dropped (UDP driver) count with the bus rejects
        h = self.estop.health(super().health())
        link = getattr(self.device, "rejects", None)
        if not link:
            return h
        return dataclasses.replace(h, rejected={**h.rejected, **{f"robot_link:{k}": n for k, n in link.items()}})

    def safe_stop(self) -> None:
        self.device.close()
        if getattr(self, "router_link", None) is not None:
            self.router_link.undeclare()


def _robot_state(seq: int, now: float, fb: RobotFeedback, lin: float, ang: float, reason: str) -> RobotState:
    """A robot/state (or robot/truth) message of feedback ``fb`` with body rates (m/s, rad/s)."""
    return RobotState(seq=seq, stamp_s=now, x_m=fb.x_m, y_m=fb.y_m, heading_rad=fb.heading_rad,
                      linear_m_s=lin, angular_rad_s=ang, wheel_left_rad_s=fb.wheel_left_rad_s,
                      wheel_right_rad_s=fb.wheel_right_rad_s, collision=fb.collision, collisions=fb.collisions,
                      finished=fb.finished, stop_reason=reason)
