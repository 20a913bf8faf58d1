"""How fast a live guidance mode switch reaches the device (target: < 50 ms).

On loopback Zenoh: a simulated wheel (``wheel`` service, 500 Hz, Python servo) and a
wheel guidance service (50 Hz timer, constant mode: K = 3 N·m/rad to a set-point of
1 rad: against the autocentre spring the torque stays >= 0.27 N·m wherever the wheel
is). ``--n`` times, at a random phase of the guidance loop, ``ParamClient.set("guidance", "mode", ...)`` toggles none <-> constant;
the figure is the time from the set call to the first steering command with the new
mode's stiffness arriving at the wheel service's own session (the device swaps a command
in as it arrives and renders it from its next servo cycle). The rendered torque is not
used: the device's energy tank (passivity) may hold it at zero for a while whatever the
mode. Baseline in the same run: the round trip of a ``get`` (query, reply, no loop
hand-over), and the set call's own round trip (until the service applied it).

    python bench/bench_param_switch.py [--n 40]
"""

from __future__ import annotations

import argparse
import random
import statistics
import threading
import time

from lbg_net.bus import messages as m
from lbg_net.bus.params import ParamClient
from lbg_net.bus.transport import Bus, open_session
from lbg_net.devices.wheel.sim import SimWheelPedal
from lbg_net.guidance.wheel import ConstantAxis, WheelGuidanceConfig
from lbg_net.services.wheel import WheelPedalParams, WheelPedalService
from lbg_net.services.wheel_guidance import WheelGuidanceParams, WheelGuidanceService
from lbg_net.testing import connector_config, listener_config, wait_for


def ms(xs: list[float]) -> str:
    return f"median {statistics.median(xs) * 1e3:6.1f} ms, max {max(xs) * 1e3:6.1f} ms (n={len(xs)})"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--n", type=int, default=40, help="mode switches")
    args = ap.parse_args()
    cfg, endpoint = listener_config()
    hub = open_session(cfg)
    wheel = WheelPedalService("wheel", "bench", WheelPedalParams(rate_hz=500.0, servo="python"),
                              Bus.open(connector_config(endpoint), "bench"), SimWheelPedal())
    guidance = WheelGuidanceService("guidance", "bench", WheelGuidanceParams(
        mode="none", rate_hz=50.0, wheel=WheelGuidanceConfig(steer=ConstantAxis(stiffness=3.0, setpoint_rad=1.0))),
        Bus.open(connector_config(endpoint), "bench"))
    threads = [threading.Thread(target=s.run, daemon=True) for s in (wheel, guidance)]
    for t in threads:
        t.start()
    obs = Bus.open(connector_config(endpoint), "bench")
    states: list[tuple[float, float]] = []
    obs.subscriber(m.WHEEL_STATE, lambda s: states.append((time.monotonic(), s.steer_torque_nm)))
    arrived: list[tuple[float, float]] = []  # (arrival at the device's session, stiffness)
    wheel.bus.subscriber(m.IMPEDANCE_STEER, lambda c: arrived.append((time.monotonic(), c.stiffness)))
    client = ParamClient(obs, "bench")
    try:
        assert wait_for(lambda: len(states) > 100, timeout=15), "no wheel state"
        assert wait_for(lambda: client.get("guidance", "mode") == "none", timeout=15)
        gets, sets, device = [], [], []
        for i in range(args.n):
            time.sleep(0.1 + random.uniform(0.0, 0.02))  # a random phase of the 50 Hz guidance loop
            t0 = time.monotonic()
            client.get("guidance", "mode")
            gets.append(time.monotonic() - t0)
            mode = "constant" if i % 2 == 0 else "none"
            want = 3.0 if mode == "constant" else 0.0
            t0 = time.monotonic()
            client.set("guidance", "mode", mode)
            sets.append(time.monotonic() - t0)
            assert wait_for(lambda t0=t0, want=want: any(t >= t0 and k == want for t, k in arrived[-20:]), timeout=5)
            device.append(next(t for t, k in arrived[-40:] if t >= t0 and k == want) - t0)
        print("per switch (ms):", " ".join(f"{d * 1e3:.0f}" for d in device))
        print(f"get round trip (baseline):         {ms(gets)}")
        print(f"set round trip (applied):          {ms(sets)}")
        print(f"set -> new command at the device:  {ms(device)}  target < 50 ms: "
              f"{'met' if max(device) < 0.05 else 'NOT met'} (max)")
    finally:
        for s in (wheel, guidance):
            s.request_stop()
        for t in threads:
            t.join(10)
        obs.close()
        hub.close()


if __name__ == "__main__":
    main()
