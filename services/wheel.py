"""Wheel/pedal device I/O service: runs the device's servo loop (500 Hz), renders the
latest impedance command per axis locally, publishes the device state.

With a simulated device and an ``operator`` preset, a simulated human drives it,
watching the robot over the bus.

An e-stop (:mod:`lbg_net.bus.estop`) latches zero torque: the driver's latch (inside
the compiled servo's kernels too), the commands cleared, new ones ignored until a
signed release.
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from functools import partial
from pathlib import Path
from queue import SimpleQueue
from typing import Literal

from lbg_net.control.passivity import WHEEL_TANK, Passivity, TankParams, tank_or_none
from lbg_net.control.teleop import TeleopMapping
from lbg_net.bus.config import check_range, check_realtime_priority, existing_file
from lbg_net.errors import ConfigError
from lbg_net.bus.estop import EstopConfig, EstopLatch
from lbg_net.bus.messages import (IMPEDANCE_PEDAL, IMPEDANCE_STEER, ROBOT_STATE, ROBOT_TRUTH, STUDY_TRIAL, WHEEL_ESTOP,
                                  WHEEL_STATE, WheelPedalState)
from lbg_net.bus.runtime import RealtimeBoost, Service, SubstepClock, set_realtime
from lbg_net.control.servo import ServoKind
from lbg_net.devices.wheel.base import checked_torque_ceilings
from lbg_net.control.servo.config import (ServoScheduling, as_param_error, check_live_ceiling, enable_compiled_servo,
                                          service_servo_config,
                                          join_detail, servo_health, tank_detail)
from lbg_net.control.passivity import wire_tank_j


@dataclass(frozen=True)
class OperatorConfig:
    skill: str = "expert"
    seed: int = 0
    world: Path | None = None
    plan_rate_hz: float = 50.0
    #: none: drives from the start; study: drives from each study trial's "start" to its
    #: "stop", afresh each time, like a subject told so (lbg_net.sim.operators.cue)
    cue: Literal["none", "study"] = "none"

    def __post_init__(self) -> None:
        existing_file("world", self.world)
        if self.world is None:
            raise ValueError("a simulated operator needs a world file")
        check_range(self, 0.0, 1e4, "plan_rate_hz", above=True)


@dataclass(frozen=True)
class WheelPedalParams:
    rate_hz: float = 500.0
    late_threshold_s: float = 1e-3
    publish_every: int = 1
    fade_s: float = 0.01
    operator: OperatorConfig | None = None
    mapping: TeleopMapping = TeleopMapping()
    robot_stale_s: float = 0.5
    command_max_rate_hz: float = 1000.0  # per axis: a device uses at most one command per servo cycle
    realtime_priority: int = 0      # SCHED_FIFO priority of the servo loop (0: normal scheduling)
    #: compiled: the driver renders and steps in compiled code on its own thread, without
    #: the GIL (lbg_net.control.servo; at realtime_priority + 1); python: this loop renders.
    #: Drivers without a compiled loop keep the Python one.
    servo: ServoKind = "compiled"
    #: the compiled loop thread's spin, EEVDF slice, niceness and CPUs (docs/servo.md:
    #: spin_s 0.0008 is what keeps a 1 kHz loop on time in a virtual machine)
    servo_scheduling: ServoScheduling = ServoScheduling()
    #: tank: the renderers pay injected energy from an energy tank per axis (docs/passivity.md);
    #: none: the thesis's law as printed
    passivity: Passivity = "tank"
    tank: TankParams = WHEEL_TANK
    estop: EstopConfig = EstopConfig()
    #: live torque ceilings (N·m) below the device's own limits (None: the device's);
    #: the guidance's own limits are separate and only lower what commands ask for
    steer_torque_limit_nm: float | None = None
    pedal_torque_limit_nm: float | None = None

    def __post_init__(self) -> None:
        if self.servo not in ("compiled", "python"):
            raise ValueError(f"servo must be 'compiled' or 'python' (got {self.servo!r})")
        check_realtime_priority(self.realtime_priority)
        check_range(self, 0.0, 1e5, "rate_hz", "command_max_rate_hz", above=True)
        check_range(self, 0.0, 1.0, "late_threshold_s", above=True)
        check_range(self, 1, 1000, "publish_every")
        check_range(self, 0.0, 10.0, "fade_s")
        check_range(self, 0.0, 60.0, "robot_stale_s", above=True)
        for name in ("steer_torque_limit_nm", "pedal_torque_limit_nm"):
            check_live_ceiling(name, getattr(self, name))


class WheelPedalService(Service):
    KIND = "wheel"
    Params = WheelPedalParams
    #: the energy tank (passivity, tank.*) is not live: a new size would refill it (docs/passivity.md)
    LIVE_PARAMS = ("steer_torque_limit_nm", "pedal_torque_limit_nm")
    #: (steer, pedal) tank levels at the latest cycle (J, NaN: no tank / not set up)
    tank_j: tuple[float, float] = (float("nan"), float("nan"))

    def setup(self) -> None:
        p = self.params
        dev = self.device
        ceilings = self.prepare_params(p)   # a ceiling above the device's refuses the start before it opens
        tank = tank_or_none(p.passivity, p.tank)
        dev.init_rendering(p.fade_s, tank, 1.0 / p.rate_hz)   # the Python servo path's renderers
        self._compiled = p.servo == "compiled" and enable_compiled_servo(dev, service_servo_config(p), self.log)
        dev.open()
        self.renderers = dev.command_slots if self._compiled else dev.renderers
        self.apply_params(p, ceilings)   # the live torque ceilings, before any command
        # before the subscriptions: their handlers call it from the first command on
        self._boost = RealtimeBoost(p.realtime_priority, self.log)
        self.pub = self.bus.publisher(WHEEL_STATE)
        # before the command subscriptions: a start during an e-stop is latched from the first command
        self.estop = EstopLatch(self.bus, self.name, p.estop, self.bus.publisher(WHEEL_ESTOP), self._on_estop,
                                self.log)
        for topic, axis in ((IMPEDANCE_STEER, "steer"), (IMPEDANCE_PEDAL, "pedal")):
            self.bus.subscriber(topic, self._command_handler(axis), max_rate_hz=p.command_max_rate_hz)
        self.operator = None
        if p.operator is not None:
            self._setup_operator(p.operator)
        self._dt = 1.0 / p.rate_hz
        self._substeps = SubstepClock(self._dt)
        self._cycle_n = 0
        self._next_plan = 0.0
        if p.realtime_priority:
            set_realtime(p.realtime_priority, self.log)

    @classmethod
    def check_device(cls, params: WheelPedalParams, driver_cls: type, device_params) -> None:
        maxima = driver_cls.torque_maxima(device_params)
        if maxima is not None:
            checked_torque_ceilings(params.steer_torque_limit_nm, params.pedal_torque_limit_nm, maxima)

    def prepare_params(self, new: WheelPedalParams) -> tuple[float, float]:
        """The torque ceilings ``new`` asks for, checked against the device's own limits."""
        with as_param_error(self.name):
            return self.device.torque_ceilings(new.steer_torque_limit_nm, new.pedal_torque_limit_nm)

    def apply_params(self, new: WheelPedalParams, prepared: tuple[float, float] | None = None) -> None:
        """The device's torque ceilings (its clamp, renderers and compiled loop), then the params."""
        with as_param_error(self.name):
            self.device.set_torque_limits(*(prepared or self.prepare_params(new)))
        self.params = new

    def _command_handler(self, axis: str):
        renderer = self.renderers[axis]

        def on_command(cmd) -> None:
            self._boost()
            if cmd.axis != axis:
                self.bus.rejects.add(f"impedance/{axis}", "axis", f"command for {cmd.axis!r}")
                return
            if not self.estop.latched:
                renderer.set_command(cmd, time.monotonic())

        return on_command

    def _on_estop(self, latched: bool) -> None:
        self.device.set_estop(latched)
        if latched:   # and no command survives the latch (a release starts from the next one)
            for r in self.renderers.values():
                r.clear()

    def _setup_operator(self, op: OperatorConfig) -> None:
        from lbg_net.sim.world.obstacles import World
        from lbg_net.sim.operators.cue import CuedDriver, heard
        from lbg_net.sim.operators.driver import PRESETS, DriverOperator, preset

        if not hasattr(self.device, "apply_human"):
            raise ConfigError("a simulated operator needs a simulated device", key="params.operator")
        if op.skill not in PRESETS:
            raise ConfigError(f"unknown skill {op.skill!r} (known: {', '.join(PRESETS)})", key="params.operator.skill")
        person = partial(DriverOperator, preset(op.skill, op.seed), World.load(op.world), self.params.mapping)
        self.operator = person() if op.cue == "none" else CuedDriver(person)
        if op.cue == "study":
            self._cues: SimpleQueue = SimpleQueue()   # heard on Zenoh's thread, taken by the loop
            self.bus.subscriber(STUDY_TRIAL, lambda marker: self._cues.put(heard(marker)))
        limb = self.operator.p
        self._limb_gains = ((limb.hand_stiffness, limb.hand_damping), (limb.foot_stiffness, limb.foot_damping))
        # a person sees the robot itself: the simulator's true body where one is published
        # (robot/truth), else what the robot reports (a real robot, or a simulator behind its
        # real interface: then the operator sees its odometry)
        self.robot_sub = self.bus.subscriber(ROBOT_STATE)
        self.truth_sub = self.bus.subscriber(ROBOT_TRUTH)
        self._watching = ""

    def _seen_robot(self, now: float):
        for sub, what in ((self.truth_sub, "robot/truth"), (self.robot_sub, "robot/state")):
            rs = sub.latest_if_fresh(self.params.robot_stale_s, now)
            if rs is not None:
                if what != self._watching:
                    self._watching = what
                    self.log.info("the simulated operator watches the robot through %s", what)
                return rs
        return None

    def _drive_operator(self, now: float, s) -> None:
        while self.params.operator.cue == "study" and not self._cues.empty():
            word = self._cues.get()
            self.operator.hear(word)
            self.log.info("the simulated operator heard %r", word)
        if now >= self._next_plan:
            self._next_plan = now + 1.0 / self.params.operator.plan_rate_hz
            rs = self._seen_robot(now)
            if rs is not None:
                self.operator.observe(now, rs.x_m, rs.y_m, rs.heading_rad)
            self.operator.plan(now)
        hand, foot = self.operator.limb_torques(s.steer_rad, s.steer_rate_rad_s, s.pedal_rad, s.pedal_rate_rad_s)
        # the compiled loop also needs the limbs' impedance to follow the device between calls
        self.device.apply_human(hand, foot, *(self._limb_gains if self._compiled else ()))

    def step(self, now: float) -> None:
        dev = self.device
        s = dev.read()
        if s.fault:
            self.set_fault(f"device fault 0x{s.fault:x}")
        elif self.state == "fault":
            self.clear_fault()
        if self._compiled:
            t_s, t_p = dev.last_torques   # what the device's compiled loop rendered at s
            self.tank_j = dev.last_tank_j
        else:
            t_s = self.renderers["steer"].torque(s.steer_rad, s.steer_rate_rad_s, now)
            t_p = self.renderers["pedal"].torque(s.pedal_rad, s.pedal_rate_rad_s, now)
            t_s, t_p = dev.write_torque(t_s, t_p)
            self.tank_j = (self.renderers["steer"].tank_j, self.renderers["pedal"].tank_j)
        if self.operator is not None:
            self._drive_operator(now, s)
        for _ in range(self._substeps.due(now)):
            dev.step(self._dt)
        self._cycle_n += 1
        if self._cycle_n % self.params.publish_every == 0:
            self.pub.put(WheelPedalState(
                seq=self.next_seq(), stamp_s=now, steer_rad=s.steer_rad, steer_rate_rad_s=s.steer_rate_rad_s,
                pedal_rad=s.pedal_rad, pedal_rate_rad_s=s.pedal_rate_rad_s,
                steer_torque_nm=t_s, pedal_torque_nm=t_p, fault=s.fault,
                steer_tank_j=wire_tank_j(self.tank_j[0]), pedal_tank_j=wire_tank_j(self.tank_j[1]),
            ))

    def health_detail(self) -> str:
        return join_detail(super().health_detail(), tank_detail(("steer", "pedal"), self.tank_j))

    def health(self):
        health = servo_health(super().health(), self.device)
        estop = getattr(self, "estop", None)   # none yet if setup failed early
        return health if estop is None else estop.health(health)

    def safe_stop(self) -> None:
        for r in getattr(self, "renderers", {}).values():   # none yet if setup failed early
            r.clear()
        self.device.close()
