"""``lbg-net probe`` for wheel/pedal drivers: open, read a few samples with zero torque,
close, and say what was seen."""

from __future__ import annotations

import time

from lbg_net.devices.wheel_pedal.base import WheelPedalDevice, WheelPedalSample


def probe_device(dev: WheelPedalDevice, samples: int = 50, period_s: float = 0.002) -> str:
    """Read ``samples`` samples ``period_s`` apart (stepping simulations, torque zero).

    Drivers may define ``describe() -> list[str]`` for extra lines (bus, device name,
    counters); it may raise :class:`~lbg_net.errors.DeviceError` when what it sees is
    not a working device."""
    dev.open()
    try:
        seen: list[WheelPedalSample] = []
        for _ in range(samples):
            dev.write_torque(0.0, 0.0)
            dev.step(period_s)
            seen.append(dev.read())
            time.sleep(period_s)
        describe = getattr(dev, "describe", None)
        extra = describe() if describe is not None else []
    finally:
        dev.close()
    return "\n".join([f"{type(dev).__name__}: {len(seen)} samples"] + extra + [summarize(seen)])


def summarize(seen: list[WheelPedalSample]) -> str:
    last = seen[-1]
    faults = sorted({s.fault for s in seen})
    steer = [s.steer_rad for s in seen]
    pedal = [s.pedal_rad for s in seen]
    return (f"steer {last.steer_rad:+.4f} rad ({min(steer):+.4f}..{max(steer):+.4f}), "
            f"rate {last.steer_rate_rad_s:+.3f} rad/s; pedal {last.pedal_rad:+.4f} rad "
            f"({min(pedal):+.4f}..{max(pedal):+.4f}), rate {last.pedal_rate_rad_s:+.3f} rad/s; "
            f"fault {' '.join(f'0x{f:x}' for f in faults)}" + ("" if faults == [0] else " (see the driver's fault bits)"))
