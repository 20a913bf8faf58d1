"""Haptic stylus (Phantom Omni / Touch) device I/O service.

Runs the device's 1 kHz servo loop: read the tool, render the latest
:class:`~lbg_net.bus.messages.StylusImpedanceCommand` (path guidance, eq. 9/16) locally,
write the clamped force, step the device; publishes :class:`StylusState` every
``publish_every`` cycles. Commands arrive on the bus thread and are only swapped in;
they expire on the device, so no guidance means no force.

A self-servoing driver (OpenHaptics) renders in its own scheduler; this loop then
only reads its latest state and publishes it.

An e-stop (:mod:`lbg_net.bus.estop`) latches zero force: the driver's latch (inside a
compiled servo's kernel too), the command cleared, new ones ignored until a signed
release.

With the simulated stylus and an ``operator``, a simulated human traces the
square or peg task (see :mod:`lbg_net.sim.operators.stylus`); the gesture it is
performing is kept in :attr:`PhantomService.gesture` (no bus message carries it yet).
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from typing import Literal

from lbg_net.devices.phantom.base import FAULT_STALE, checked_force_ceiling

from lbg_net.errors import ConfigError
from lbg_net.bus.estop import EstopConfig, EstopLatch
from lbg_net.bus.messages import IMPEDANCE_STYLUS, PHANTOM_ESTOP, STYLUS_STATE, StylusImpedanceCommand, StylusState
from lbg_net.bus.config import check_range, check_realtime_priority
from lbg_net.bus.runtime import RealtimeBoost, Service, SubstepClock, set_realtime
from lbg_net.control.servo import ServoKind
from lbg_net.control.passivity import STYLUS_TANK, Passivity, TankParams, tank_or_none, wire_tank_j
from lbg_net.control.servo.config import (ServoScheduling, as_param_error, check_live_ceiling, enable_compiled_servo,
                                          service_servo_config,
                                          join_detail, servo_health, tank_detail)


@dataclass(frozen=True)
class StylusOperatorConfig:
    task: Literal["square", "peg"] = "square"
    skill: Literal["expert", "novice"] = "expert"
    seed: int = 0
    task_seed: int | None = None     # peg task: None = the default route, else a random one
    laps: int = 0                    # 0 = trace the task forever


@dataclass(frozen=True)
class PhantomParams:
    rate_hz: float = 1000.0
    late_threshold_s: float = 0.5e-3
    publish_every: int = 1           # 1: 1 kHz state, 2: 500 Hz
    fade_s: float = 0.02
    operator: StylusOperatorConfig | None = None
    #: > 0: run the servo loop thread SCHED_FIFO at this priority (1-99; needs CAP_SYS_NICE
    #: or an rtprio limit). On a loaded 2-core host this is what keeps 1 kHz cycles on time.
    realtime_priority: int = 0
    #: compiled: the driver renders (and a simulation steps) in compiled code on its own
    #: thread, without the GIL (lbg_net.control.servo; the compiled thread runs at
    #: realtime_priority + 1); python: this service's loop renders. Drivers without a
    #: compiled loop keep the Python one.
    servo: ServoKind = "compiled"
    #: the compiled loop thread's spin, EEVDF slice, niceness and CPUs (docs/servo.md:
    #: spin_s 0.0008 is what keeps a 1 kHz loop on time in a virtual machine)
    servo_scheduling: ServoScheduling = ServoScheduling()
    #: tank: the renderer pays injected energy from an energy tank (docs/passivity.md);
    #: none: the thesis's law as printed
    passivity: Passivity = "tank"
    tank: TankParams = STYLUS_TANK
    estop: EstopConfig = EstopConfig()
    #: live force ceiling (N) below the device's peak (None: the device's); the guidance's
    #: own ``stylus.force_limit`` is separate and only lowers what commands ask for
    force_limit_n: float | None = None

    def __post_init__(self) -> None:
        if self.servo not in ("compiled", "python"):
            raise ValueError(f"servo must be 'compiled' or 'python' (got {self.servo!r})")
        if self.publish_every < 1:
            raise ValueError(f"publish_every must be >= 1 (got {self.publish_every})")
        check_realtime_priority(self.realtime_priority)
        check_range(self, 0.0, 1e5, "rate_hz", above=True)
        check_range(self, 0.0, 1.0, "late_threshold_s", above=True)
        check_range(self, 0.0, 10.0, "fade_s")
        check_live_ceiling("force_limit_n", self.force_limit_n)


class PhantomService(Service):
    KIND = "phantom"
    Params = PhantomParams
    #: the energy tank (passivity, tank.*) is not live: a new size would refill it (docs/passivity.md)
    LIVE_PARAMS = ("force_limit_n",)

    def setup(self) -> None:
        p = self.params
        dev = self.device
        self.prepare_params(p)   # a ceiling above the device's refuses the start before it opens
        dev.init_rendering(p.fade_s, tank_or_none(p.passivity, p.tank), 1.0 / p.rate_hz)
        self.operator = None
        #: index into GESTURE_LABELS of the simulated operator's current gesture (-1: none)
        self.gesture = -1
        if p.operator is not None:
            self._setup_operator(p.operator)
        self._compiled = p.servo == "compiled" and enable_compiled_servo(dev, service_servo_config(p), self.log)
        dev.open()
        # the live force ceiling, before any command (checked again: a driver may learn its real limits at open)
        self.apply_params(p, self.prepare_params(p))
        # before the subscriptions: their handlers call it from the first command on
        self._boost = RealtimeBoost(p.realtime_priority, self.log)
        self.pub = self.bus.publisher(STYLUS_STATE)
        # before the command subscription: a start during an e-stop is latched from the first command
        self.estop = EstopLatch(self.bus, self.name, p.estop, self.bus.publisher(PHANTOM_ESTOP), self._on_estop,
                                self.log)
        self._cmd_key = IMPEDANCE_STYLUS.key(self.rig)
        self.bus.subscriber(IMPEDANCE_STYLUS, self._on_command)
        self._dt = 1.0 / p.rate_hz
        self._substeps = SubstepClock(self._dt)
        self._cycle_n = 0
        if p.realtime_priority:
            set_realtime(p.realtime_priority, self.log)

    @classmethod
    def check_device(cls, params: PhantomParams, driver_cls: type, device_params) -> None:
        peak = driver_cls.force_peak_max(device_params)
        if peak is not None:
            checked_force_ceiling(params.force_limit_n, peak)

    def prepare_params(self, new: PhantomParams) -> float:
        """The force ceiling ``new`` asks for, checked against the device's peak."""
        with as_param_error(self.name):
            return self.device.force_ceiling(new.force_limit_n)

    def apply_params(self, new: PhantomParams, prepared: float | None = None) -> None:
        """The device's force ceiling (its clamp, renderer and compiled loop), then the params."""
        with as_param_error(self.name):
            self.device.set_force_limit(self.prepare_params(new) if prepared is None else prepared)
        self.params = new

    def _setup_operator(self, op: StylusOperatorConfig) -> None:
        from lbg_net.sim.operators.stylus import make_operator

        if not hasattr(self.device, "apply_human"):
            raise ConfigError("a simulated operator needs a simulated stylus (driver: sim)", key="params.operator")
        self.operator = make_operator(op.task, op.skill, seed=op.seed, laps=op.laps, task_seed=op.task_seed)
        self._arm = (self.operator.skill.arm_stiffness, self.operator.skill.arm_damping)
        self.device.reset(self.operator.task.points[0])

    def _on_command(self, cmd: StylusImpedanceCommand) -> None:
        self._boost()
        if self.estop.latched:
            return
        try:
            self.device.set_command(cmd, time.monotonic())
        except ValueError as exc:
            self.bus.rejects.add(self._cmd_key, "path", str(exc))

    def step(self, now: float) -> None:
        dev = self.device
        if dev.self_servo:
            s, force = dev.read(), dev.last_force_n
        else:
            s, force = dev.servo(now)
        if self.operator is not None:
            hand = self.operator.hand_force(now, s.position_m, s.velocity_m_s)
            # the compiled loop also needs the arm's impedance to follow the tool between calls
            dev.apply_human(hand, *(self._arm if self._compiled else ()))
            self.gesture = self.operator.gesture_at(self.operator.elapsed(now))
        for _ in range(self._substeps.due(now)):
            dev.step(self._dt)
        self._watch_fault(s.fault)
        self._cycle_n += 1
        if self._cycle_n % self.params.publish_every == 0 and not s.fault & FAULT_STALE:
            self.pub.put(StylusState(
                seq=self.next_seq(), stamp_s=now, position_m=tuple(s.position_m.tolist()),
                velocity_m_s=tuple(s.velocity_m_s.tolist()), force_n=tuple(force.tolist()),
                buttons=s.buttons, fault=s.fault, tank_j=wire_tank_j(dev.tank_j),
            ))

    def _on_estop(self, latched: bool) -> None:
        self.device.set_estop(latched)
        if latched:   # and no command survives the latch (a release starts from the next one)
            self.device.renderer.clear()

    def health_detail(self) -> str:
        return join_detail(super().health_detail(), tank_detail(("stylus",), (self.device.tank_j,)))

    def health(self):
        health = servo_health(super().health(), self.device)
        estop = getattr(self, "estop", None)   # none yet if setup failed early
        return health if estop is None else estop.health(health)

    def _watch_fault(self, fault: int) -> None:
        if fault:
            self.set_fault(f"stylus fault 0x{fault:x} {getattr(self.device, 'fault_detail', '')}".strip())
        elif self.state == "fault":
            self.clear_fault()

    def safe_stop(self) -> None:
        self.device.close()
