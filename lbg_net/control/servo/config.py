"""How a device runs its compiled servo loop, and the service-side helpers: nothing
here imports numba, so a service on the Python servo never loads it."""

from __future__ import annotations

import dataclasses
import logging
from contextlib import contextmanager
from dataclasses import dataclass

from lbg_net.bus.config import check_realtime_priority
from lbg_net.bus.messages import Health
from lbg_net.control.passivity import Passivity, TankParams, tank_or_none
from lbg_net.control.render import MAX_VALID_S
from lbg_net.errors import ConfigError

log = logging.getLogger("lbg_net.control.servo")


@dataclass(frozen=True)
class ServoScheduling:
    """How the OS schedules a compiled servo loop's thread besides its SCHED_FIFO priority:
    ``spin_s`` and ``cpus`` hold under either policy, ``slice_s`` and ``nice`` only under
    normal scheduling (docs/servo.md has the measured effect of each on this project's hosts).

    spin_s : sleep to this long before each deadline, then busy-wait on the clock (s;
        0: sleep all the way). Costs that share of a core; hides the wake-up latency of
        the kernel and, in a virtual machine, of the hypervisor waking an idle vCPU
    slice_s : EEVDF time slice (s; 0: the kernel's default; Linux >= 6.12, clamped to
        [1e-4, 0.1]): a short slice lets the waking loop preempt a thread that has run
        longer, e.g. a spinning interpreter (lbg_net.bus.scheduling)
    nice : niceness (< 0 needs CAP_SYS_NICE; refused -> a warning): a weight, not a
        real-time guarantee
    cpus : CPUs the loop thread may run on (empty: any)
    """

    spin_s: float = 0.0
    slice_s: float = 0.0
    nice: int = 0
    cpus: tuple[int, ...] = ()

    def __post_init__(self) -> None:
        if not 0.0 <= self.spin_s < 1.0:
            raise ValueError(f"spin_s must be in [0, 1) s (got {self.spin_s})")
        if not (self.slice_s == 0.0 or 1e-4 <= self.slice_s <= 0.1):
            raise ValueError(f"slice_s must be 0 (the kernel's default) or in [1e-4, 0.1] s (got {self.slice_s})")
        if not -20 <= self.nice <= 19:
            raise ValueError(f"nice must be in [-20, 19] (got {self.nice})")
        if any(c < 0 for c in self.cpus):
            raise ValueError(f"cpus must be CPU numbers >= 0 (got {list(self.cpus)})")


@dataclass(frozen=True)
class ServoConfig:
    """How a device runs its compiled servo loop.

    rate_hz : servo rate (Hz)
    late_threshold_s : a cycle starting later than this after its deadline is late (s)
    fade_s : ramp to zero after a command expires (s)
    realtime_priority : SCHED_FIFO priority of the loop thread (0: normal scheduling)
    scheduling : the loop thread's spin, CPUs and normal-policy slice and niceness
    max_valid_s : longest a command is rendered after it arrived (s)
    window : cycles whose lateness is kept for the percentiles
    max_substeps : periods a simulated plant may catch up after a stall
    passivity : ``tank`` (the renderers pay injected energy from an energy tank) | ``none``
    tank : the tank's size (None: the device's default, e.g. WHEEL_TANK / STYLUS_TANK)
    """

    rate_hz: float = 1000.0
    late_threshold_s: float = 0.5e-3
    fade_s: float = 0.02
    realtime_priority: int = 0
    scheduling: ServoScheduling = ServoScheduling()
    max_valid_s: float = MAX_VALID_S
    window: int = 8192
    max_substeps: int = 25
    passivity: Passivity = "tank"
    tank: TankParams | None = None

    def tank_for(self, default: TankParams) -> TankParams | None:
        """The tank the device's renderers run with (None: passivity off)."""
        return tank_or_none(self.passivity, self.tank or default)

    def __post_init__(self) -> None:
        if not self.rate_hz > 0:
            raise ValueError(f"rate_hz must be > 0 (got {self.rate_hz})")
        if not (self.late_threshold_s > 0 and self.fade_s >= 0 and self.max_valid_s > 0):
            raise ValueError("late_threshold_s and max_valid_s must be > 0, fade_s >= 0")
        if not self.scheduling.spin_s < 1.0 / self.rate_hz:
            raise ValueError(f"scheduling.spin_s must be below one period, {1.0 / self.rate_hz} s "
                             f"(got {self.scheduling.spin_s})")
        if self.window < 1 or self.max_substeps < 1:
            raise ValueError("window and max_substeps must be >= 1")
        check_realtime_priority(self.realtime_priority)
        tank_or_none(self.passivity, self.tank)   # a bad passivity name fails here, not in the loop



def service_servo_config(params) -> ServoConfig:
    """The compiled loop's config from a device service's params (rate_hz,
    late_threshold_s, fade_s, realtime_priority, passivity, tank, servo_scheduling): the
    loop thread runs a step above the service's own real-time priority."""
    prio = params.realtime_priority
    return ServoConfig(rate_hz=params.rate_hz, late_threshold_s=params.late_threshold_s, fade_s=params.fade_s,
                       realtime_priority=min(99, prio + 1) if prio else 0, scheduling=params.servo_scheduling,
                       passivity=params.passivity, tank=params.tank)


def enable_compiled_servo(device, config: ServoConfig, logger: logging.Logger = log) -> bool:
    """Have ``device`` run its servo loop compiled (before it is opened); False (and a
    log line) for a driver that has no compiled loop, which then keeps the Python one."""
    use = getattr(device, "use_compiled_servo", None)
    if use is None or not use(config):
        logger.info("driver %s has no compiled servo loop here: the Python one runs", type(device).__name__)
        return False
    return True


def servo_health(health: Health, device) -> Health:
    """``health`` with the loop figures of ``device``'s compiled servo loop, when it runs one."""
    report = getattr(device, "servo_report", None)
    rep = report() if report is not None else None
    if rep is None:
        return health
    return dataclasses.replace(health, cycles=rep.cycles, late_cycles=rep.late_cycles,
                               max_late_s=rep.max_late_s, p99_late_s=rep.p99_late_s)


class CompiledServoOwner:
    """Mixin of a device driver that can run a compiled servo loop (``servo_loop``,
    set by its ``use_compiled_servo``): started by :meth:`open`, reported by
    :meth:`servo_report` (None while it has none)."""

    servo_loop = None

    def servo_report(self):
        return None if self.servo_loop is None else self.servo_loop.thread.report()

    def open(self) -> None:
        if self.servo_loop is not None:
            self.servo_loop.start()


def check_live_ceiling(name: str, value: float | None) -> None:
    """A service's live output ceiling as its params hold it: None (the device's own) or a
    number >= 0 (the device's maximum is checked when the device is known)."""
    if value is not None and not value >= 0.0:
        raise ValueError(f"{name} must be >= 0 or null (the device's own limit) (got {value!r})")


@contextmanager
def as_param_error(service: str):
    """A ValueError inside (a value the device refuses) becomes the config loader's
    ConfigError, ``services.<service>.params: <reason>``, as a live set or the setup file
    would report it."""
    try:
        yield
    except ValueError as exc:
        raise ConfigError(str(exc), key=f"services.{service}.params") from None


def tank_detail(groups: tuple[str, ...], levels_j: tuple[float, ...]) -> str:
    """Health detail words for the tank levels of a device's axis groups ("" without tanks)."""
    words = [f"{g} {e:.3g} J" for g, e in zip(groups, levels_j) if e == e]   # NaN: passivity off
    return "tank " + ", ".join(words) if words else ""


def join_detail(*parts: str) -> str:
    """Health detail parts joined by "; ", empty ones left out."""
    return "; ".join(p for p in parts if p)
