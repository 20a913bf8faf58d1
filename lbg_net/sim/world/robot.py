"""The simulated skid-steer robot body in an obstacle world: wheel-speed commands
through the kinematics of :mod:`lbg_net.control.skid_steer`, integrated pose, and the
ultrasonic echo it senses.

Two poses: the true one (``x``, ``y``, ``heading``: what collisions, cones hit, the goal
line and the operator's eyes use) and the one the robot reports (:attr:`odometry`).
``odometry.model: dead_reckoning`` (default): the robot integrates its encoders' wheel
speeds through its nominal kinematics (its reported velocity is that too), but the ground
does not follow the wheels exactly (skid-steer slip): each wheel's effective rolling
radius is off by a fixed error drawn per robot, and slip adds white noise to each wheel's
ground speed, so the body moves a little otherwise and the reported pose drifts with the
distance driven. ``oracle``: the body moves as the encoders say and the report is the
body (the model before).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from lbg_net.bus.config import positive
from lbg_net.errors import ConfigError
from lbg_net.control.skid_steer import SkidSteerParams, body_velocity, wheel_speeds
from lbg_net.sim.world.obstacles import Echo, Ultrasonic, UltrasonicParams, World


ODOMETRY_MODELS = ("dead_reckoning", "oracle")
#: Per-wheel effective rolling-radius error, 1σ, fixed per robot: an assumed 1 % tyre /
#: load tolerance (unequal wheel diameters, the dominant systematic odometry error in
#: Borenstein & Feng's UMBmark, 1996; no DaNI figure found).
WHEEL_RADIUS_ERROR = 0.01
#: Skid-steer slip on each wheel's speed, 1σ relative, white at the 50 Hz robot cycle
#: (scaled by sqrt(0.02 s / dt) so the drift does not depend on the step): an assumed 2 %.
WHEEL_SLIP_NOISE = 0.02
_SLIP_REF_DT_S = 0.02


@dataclass(frozen=True)
class OdometryParams:
    """What the robot reports as its pose and velocity: ``dead_reckoning`` (default) or
    ``oracle`` (the true body); the error figures apply to ``dead_reckoning``."""

    model: str = "dead_reckoning"
    wheel_radius_error: float = WHEEL_RADIUS_ERROR
    slip_noise: float = WHEEL_SLIP_NOISE

    def __post_init__(self) -> None:
        if self.model not in ODOMETRY_MODELS:
            raise ConfigError(f"must be one of {', '.join(ODOMETRY_MODELS)} (got {self.model!r})", key="model")
        for name in ("wheel_radius_error", "slip_noise"):
            v = getattr(self, name)
            if not (math.isfinite(v) and 0.0 <= v < 0.5):
                raise ConfigError(f"must be in [0, 0.5) (got {v})", key=name)


@dataclass(frozen=True)
class SimRobotParams:
    world: str = ""  # path of the world YAML (resolved by the driver)
    kinematics: SkidSteerParams = SkidSteerParams()
    ultrasonic: UltrasonicParams = UltrasonicParams()
    wheel_time_constant_s: float = 0.05  # first-order motor response
    seed: int = 0
    odometry: OdometryParams = OdometryParams()


class SimRobotBody:
    """The simulated robot: integrates wheel commands, senses, detects collisions.

    Collisions are counted as contact events (rising edges); the robot passes
    through obstacles rather than sticking, so a run always ends and the count stays
    comparable across operators (the thesis reports the share of runs/obstacles hit)."""

    def __init__(self, world: World, params: SimRobotParams):
        self.world = world
        self.p = params
        self.sensor = Ultrasonic(params.ultrasonic, np.random.default_rng(params.seed))
        self._odo_rng = np.random.default_rng([params.seed, 1])  # the odometry's own stream
        o = params.odometry
        self.radius_error = tuple(o.wheel_radius_error * self._odo_rng.standard_normal(2))  # (left, right)
        self.reset()

    def reset(self) -> None:
        """Back at the world's start, standing, no contact, not finished, nothing counted:
        a new run in the same world (what the experimenter does between two trials). The
        echo noise stream goes on (it is the sensor's, not the run's); the pan sweep and the
        ping schedule restart with the clock at 0."""
        self.x, self.y, self.heading = self.world.spec.start
        self.odo_x, self.odo_y, self.odo_heading = self.x, self.y, self.heading  # odometry zeroed at the start
        self.odo_v = self.odo_w = 0.0
        self.v = self.w = 0.0  # the body's true velocity (m/s, rad/s)
        self.t = 0.0  # the body's own clock (s), advanced by step(dt): drives the pan sweep
        self.sensor.reset()
        self.left = self.right = 0.0
        self.cmd_left = self.cmd_right = 0.0
        self.collision = False
        self.collisions = 0
        self.finished = False
        self.closeness_sum = 0.0
        self.closeness_n = 0

    def command(self, left: float, right: float) -> None:
        lim = self.p.kinematics.max_wheel_rad_s
        self.cmd_left = min(max(left, -lim), lim) if math.isfinite(left) else 0.0
        self.cmd_right = min(max(right, -lim), lim) if math.isfinite(right) else 0.0

    def step(self, dt: float) -> None:
        self.t += dt
        a = min(1.0, dt / self.p.wheel_time_constant_s)
        self.left += a * (self.cmd_left - self.left)
        self.right += a * (self.cmd_right - self.right)
        # the encoders' wheel speeds through the nominal kinematics: what the robot computes
        v, w = body_velocity(self.p.kinematics, self.left, self.right)
        self.v, self.w = self._ground_velocity(dt, v, w)
        self.heading += self.w * dt
        self.x += self.v * math.cos(self.heading) * dt
        self.y += self.v * math.sin(self.heading) * dt
        if self.p.odometry.model == "oracle":
            self.odo_x, self.odo_y, self.odo_heading = self.x, self.y, self.heading
        else:  # dead reckoning: the robot integrates what its encoders say
            self.odo_heading += w * dt
            self.odo_x += v * math.cos(self.odo_heading) * dt
            self.odo_y += v * math.sin(self.odo_heading) * dt
        self.odo_v, self.odo_w = v, w
        hit = self.world.collides(np.array([self.x, self.y]))
        if hit and not self.collision:
            self.collisions += 1
        self.collision = hit
        if not self.finished and self.x >= self.world.spec.goal_x_m:
            self.finished = True

    def _ground_velocity(self, dt: float, v: float, w: float) -> tuple[float, float]:
        """How the body really moves for encoder velocity (v, w): each wheel's effective
        rolling radius is off by its fixed error, and slip adds white noise to each wheel's
        ground speed (``oracle``: exactly as the encoders say)."""
        o = self.p.odometry
        if o.model == "oracle":
            return v, w
        el, er = self.radius_error
        nl, nr = self._odo_rng.standard_normal(2)  # every step, moving or not: a fixed draw order
        s = o.slip_noise * math.sqrt(_SLIP_REF_DT_S / dt) if dt > 0 else 0.0
        return body_velocity(self.p.kinematics, self.left * (1 + el + s * nl), self.right * (1 + er + s * nr))

    @property
    def odometry(self) -> tuple[float, float, float, float, float]:
        """What the robot reports: (x m, y m, heading rad, linear m/s, angular rad/s)."""
        return self.odo_x, self.odo_y, self.odo_heading, self.odo_v, self.odo_w

    def sense(self) -> Echo:
        """The ultrasonic echo now. ``pan_sweep``: a new ping when one is due at the body's
        clock (every 1/ping_hz s), otherwise the last ping's echo again (the PING))) has
        no newer reading); bearing = the pan servo's angle at that ping."""
        echo = self.sensor.read(self.world, self.x, self.y, self.heading, self.t)
        if echo.valid and not self.finished:
            self.closeness_sum += echo.distance_m
            self.closeness_n += 1
        return echo

    @property
    def velocity(self) -> tuple[float, float]:
        """The true body velocity (v m/s, ω rad/s); the reported one is in :attr:`odometry`."""
        return self.v, self.w
