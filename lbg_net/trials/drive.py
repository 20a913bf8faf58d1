"""Lock-step simulation of one teleoperated drive: the same device, operator,
teleop, robot, inference and guidance code the services run, stepped in one loop
without the bus, faster than real time. Used to record demonstrations, train the
chapter 4 models and run the simulated study; the closed loop over real Zenoh is
exercised by the services (tests/test_guidance_loop.py).

Rates as in the services: wheel/pedal servo 500 Hz; teleop, robot proxy,
inference and guidance 50 Hz.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np

from lbg_net.control.laws import AxisReading, ObstacleView, WheelPedalObservation
from lbg_net.control.passivity import WHEEL_TANK, Passivity, TankParams, tank_or_none
from lbg_net.control.render import ImpedanceRenderer
from lbg_net.control.teleop import TeleopMapping
from lbg_net.sim.world.robot import OdometryParams, SimRobotBody, SimRobotParams
from lbg_net.control.skid_steer import SkidSteerParams, wheel_speeds
from lbg_net.sim.world.obstacles import UltrasonicParams, World, WorldSpec
from lbg_net.sim.operators.driver import DriverOperator, DriverParams
from lbg_net.sim.world.wheel_pedal import SimWheelPedalParams, WheelPedalPlant
from lbg_net.guidance.wheel import WheelGuidance
from lbg_net.guidance.inference import InferenceEngine
from lbg_net.bus.messages import RobotState, UltrasonicReading, WheelPedalState

SERVO_HZ = 500
CONTROL_EVERY = 10  # servo cycles per 50 Hz control cycle

#: columns recorded at 50 Hz. x, y, heading, speed, vx, vy: what the robot reports (its
#: odometry, dead-reckoned by default; the models' features); x_true, y_true: the body in the
#: world (what cones hit is measured on)
COLUMNS = ("t", "steer", "steer_rate", "pedal", "pedal_rate", "x", "y", "heading", "speed", "vx", "vy",
           "distance", "angle", "echo_valid", "collision", "steer_torque", "pedal_torque", "stiffness",
           "damping", "steer_ref", "pedal_ref", "x_true", "y_true", "steer_law_k", "steer_law_b")


@dataclass(frozen=True)
class DriveSetup:
    world: World
    mapping: TeleopMapping = TeleopMapping()
    wheel: SimWheelPedalParams = SimWheelPedalParams()
    kinematics: SkidSteerParams = SkidSteerParams()
    ultrasonic: UltrasonicParams = UltrasonicParams()
    #: what the robot reports as pose and velocity (``dead_reckoning``; ``oracle``: the true body)
    odometry: OdometryParams = OdometryParams()
    max_time_s: float = 90.0
    #: the wheel/pedal renderers' energy tank (``none``: the law as printed)
    passivity: Passivity = "tank"
    tank: TankParams = WHEEL_TANK
    #: the pedal renderer's own tank (None: ``tank``, one size for both axes)
    pedal_tank: TankParams | None = None

    @classmethod
    def from_world_file(cls, path: str | Path, **kw) -> DriveSetup:
        return cls(World.load(path), **kw)

    def on(self, spec: WorldSpec) -> DriveSetup:
        """The same setup on another track (e.g. a generated one)."""
        return replace(self, world=World(spec))


@dataclass
class DriveTrial:
    """One run: 50 Hz columns (see COLUMNS) and the chapter 4 metrics."""

    data: dict[str, np.ndarray]
    finished: bool
    completion_time_s: float
    collisions: int
    mean_closeness_m: float
    obstacles_hit: int = 0       # distinct round obstacles (cones) the robot touched
    obstacles: int = 0           # round obstacles on the track
    meta: dict = field(default_factory=dict)

    @property
    def obstacles_hit_pct(self) -> float:
        """Share of the track's cones hit, % (one reading of the thesis's "NC (%)")."""
        return 100.0 * self.obstacles_hit / self.obstacles if self.obstacles else float("nan")

    def guidance_torque_rms_nm(self) -> float:
        """RMS of the rendered wheel torque: how much guidance the operator felt."""
        t = self.data["steer_torque"]
        return float(np.sqrt(np.mean(t**2))) if t.size else float("nan")

    def damping_share(self) -> float:
        """Σ|τ_B| / (Σ|τ_K| + Σ|τ_B|) of the guidance law's wheel torque (its stiffness and
        damping terms at the 50 Hz commands, before fade, clamps and tank); NaN without guidance."""
        k, b = np.abs(self.data["steer_law_k"]).sum(), np.abs(self.data["steer_law_b"]).sum()
        return float(b / (k + b)) if k + b > 0 else float("nan")

    def features(self, names) -> np.ndarray:
        """(T, len(names)) array of recorded columns (feature names of lbg_net.guidance.features)."""
        return np.column_stack([self.data[n] for n in names])

    def messages_at(self, k: int, range_m: float = 3.0) -> dict[str, object]:
        """The wheel, robot and echo messages of recorded sample ``k``: what the
        inference engine (or a bus publisher) is fed. Robot angular rate and wheel
        speeds are not recorded and come back as 0."""
        d = {c: float(v[k]) for c, v in self.data.items()}
        wheel = WheelPedalState(seq=k, stamp_s=d["t"], steer_rad=d["steer"], steer_rate_rad_s=d["steer_rate"],
                                pedal_rad=d["pedal"], pedal_rate_rad_s=d["pedal_rate"],
                                steer_torque_nm=d["steer_torque"], pedal_torque_nm=d["pedal_torque"], fault=0)
        robot = RobotState(seq=k, stamp_s=d["t"], x_m=d["x"], y_m=d["y"], heading_rad=d["heading"],
                           linear_m_s=d["speed"], angular_rad_s=0.0, wheel_left_rad_s=0.0, wheel_right_rad_s=0.0,
                           collision=bool(d["collision"]), collisions=0, finished=False, stop_reason="")
        echo = UltrasonicReading(seq=k, stamp_s=d["t"], distance_m=d["distance"], angle_rad=d["angle"],
                                 range_m=range_m, valid=bool(d["echo_valid"]))
        return {"wheel": wheel, "robot": robot, "echo": echo}


def _messages(now, s, t_s, t_p, body, echo, range_m):
    x, y, heading, lin, ang = body.odometry  # what the robot reports
    wheel = WheelPedalState(seq=0, stamp_s=now, steer_rad=s.steer_rad, steer_rate_rad_s=s.steer_rate_rad_s,
                            pedal_rad=s.pedal_rad, pedal_rate_rad_s=s.pedal_rate_rad_s,
                            steer_torque_nm=t_s, pedal_torque_nm=t_p, fault=0)
    robot = RobotState(seq=0, stamp_s=now, x_m=x, y_m=y, heading_rad=heading, linear_m_s=lin,
                       angular_rad_s=ang, wheel_left_rad_s=body.left, wheel_right_rad_s=body.right,
                       collision=body.collision, collisions=body.collisions, finished=body.finished, stop_reason="")
    us = UltrasonicReading(seq=0, stamp_s=now, distance_m=echo.distance_m, angle_rad=echo.angle_rad,
                           range_m=range_m, valid=echo.valid)
    return wheel, robot, us


def run_drive(setup: DriveSetup, operator: DriverParams, *, engine: InferenceEngine | None = None,
              guidance: WheelGuidance | None = None, seed: int = 0) -> DriveTrial:
    """Drive the track once with ``operator``; guidance (and the engine it needs) optional."""
    dev = WheelPedalPlant(setup.wheel)
    tanks = {"steer": tank_or_none(setup.passivity, setup.tank),
             "pedal": tank_or_none(setup.passivity, setup.pedal_tank or setup.tank)}
    renderers = {axis: ImpedanceRenderer(lim, tank=tanks[axis], period_s=1.0 / SERVO_HZ)
                 for axis, lim in (("steer", dev.steer_limits), ("pedal", dev.pedal_limits))}
    op = DriverOperator(operator, setup.world, setup.mapping, setup.wheel)
    body = SimRobotBody(setup.world, SimRobotParams("", setup.kinematics, setup.ultrasonic, 0.05, seed,
                                                             setup.odometry))
    rows: list[tuple] = []
    dt = 1.0 / SERVO_HZ
    n_steps = int(setup.max_time_s * SERVO_HZ)
    started = finished_at = None
    out = None
    closeness = []
    t_s = t_p = 0.0
    law_k = law_b = 0.0
    for i in range(n_steps):
        now = i * dt
        s = dev.reading()
        if i % CONTROL_EVERY == 0:
            # 50 Hz: robot proxy (the previous cycle's command, as over the bus), sensing, operator,
            # teleop, inference, guidance
            body.step(CONTROL_EVERY * dt)
            echo = body.sense()
            wheel_msg, robot_msg, echo_msg = _messages(now, s, t_s, t_p, body, echo, setup.ultrasonic.range_m)
            op.observe(now, body.x, body.y, body.heading)
            op.plan(now)
            v, w = setup.mapping.drive(s.steer_rad, s.pedal_rad)
            body.command(*wheel_speeds(setup.kinematics, v, w))
            if started is None and abs(body.velocity[0]) > 0.02:  # the true body started
                started = now
            if body.finished and finished_at is None:
                finished_at = now
            if started is not None and finished_at is None and echo.valid:
                closeness.append(echo.distance_m)
            if engine is not None:
                out = engine.step("sim", {"wheel": wheel_msg, "robot": robot_msg, "echo": echo_msg})
            if guidance is not None:
                obs = WheelPedalObservation(AxisReading(s.steer_rad, s.steer_rate_rad_s),
                                            AxisReading(s.pedal_rad, s.pedal_rate_rad_s),
                                            ObstacleView(echo.distance_m, echo.angle_rad, echo.valid),
                                            abs(robot_msg.linear_m_s))
                cs, cp = guidance.commands(now, i, out, obs)
                renderers["steer"].set_command(cs, now)
                law_k = -cs.stiffness * (s.steer_rad - cs.setpoint_rad)
                law_b = -cs.damping * (s.steer_rate_rad_s - cs.setpoint_rate_rad_s)
                renderers["pedal"].set_command(cp, now)
            sp = out.setpoints if out is not None else {}
            rx, ry, rh = robot_msg.x_m, robot_msg.y_m, robot_msg.heading_rad
            rows.append((now, s.steer_rad, s.steer_rate_rad_s, s.pedal_rad, s.pedal_rate_rad_s, rx, ry,
                         rh, abs(robot_msg.linear_m_s),
                         robot_msg.linear_m_s * np.cos(rh), robot_msg.linear_m_s * np.sin(rh),
                         echo.distance_m if echo.valid else setup.ultrasonic.range_m,
                         echo.angle_rad if echo.valid else 0.0, float(echo.valid), float(body.collision),
                         t_s, t_p, out.stiffness if out else 0.0, out.damping if out else 0.0,
                         sp.get("steer", (np.nan,))[0], sp.get("pedal", (np.nan,))[0], body.x, body.y, law_k, law_b))
            if finished_at is not None and now - finished_at > 0.5:
                break
        t_s = renderers["steer"].torque(s.steer_rad, s.steer_rate_rad_s, now)
        t_p = renderers["pedal"].torque(s.pedal_rad, s.pedal_rate_rad_s, now)
        t_s, t_p = dev.write_torque(t_s, t_p)
        hand, foot = op.limb_torques(s.steer_rad, s.steer_rate_rad_s, s.pedal_rad, s.pedal_rate_rad_s)
        dev.apply_human(hand, foot)
        dev.step(dt)
    data = {c: np.array([r[k] for r in rows]) for k, c in enumerate(COLUMNS)}
    done = finished_at is not None and started is not None
    return DriveTrial(
        data=data, finished=done,
        completion_time_s=(finished_at - started) if done else float("nan"),
        collisions=body.collisions,
        mean_closeness_m=float(np.mean(closeness)) if closeness else float("nan"),
        obstacles_hit=obstacles_hit(setup.world, data["x_true"], data["y_true"]), obstacles=len(setup.world.radii),
        meta={"skill": operator.skill, "seed": operator.seed, "world": setup.world.spec.name},
    )


def obstacles_hit(world: World, x: np.ndarray, y: np.ndarray) -> int:
    """Round obstacles whose surface the robot's disc reached at some 50 Hz sample (the
    robot body checks collisions at the same instants)."""
    if not world.radii.size or not x.size:
        return 0
    d = np.hypot(x[:, None] - world.centres[:, 0], y[:, None] - world.centres[:, 1]) - world.radii
    return int(np.sum(d.min(axis=0) < world.spec.robot_radius_m))
