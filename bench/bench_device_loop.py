"""500 Hz wheel/pedal servo loop while the whole simulated demo runs (every service a
process on this machine), against a plain RateLoop with an empty body in the same run.

Reports late cycles (> 1 ms after the deadline), p99 and max lateness from the
services' own health. Target: < 1 % late over 30 s.

    python bench/bench_device_loop.py [--duration 30] [--no-rt]
"""

from __future__ import annotations

import argparse
import threading
import time
from pathlib import Path

from lbg_net.ops.launch import Launcher
from lbg_net.bus.runtime import RateLoop, set_realtime
from lbg_net.ops.watch import SetupWatcher

ROOT = Path(__file__).resolve().parents[1]


def plain_loop(duration_s: float, rt: bool, out: dict) -> None:
    if rt:
        set_realtime(20)
    loop = RateLoop(500.0, 1e-3)
    loop.run(lambda now: None, threading.Event(), until=time.monotonic() + duration_s)
    out["report"] = loop.stats.report()


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--duration", type=float, default=30.0)
    ap.add_argument("--no-rt", action="store_true", help="run the servo loops at normal scheduling")
    args = ap.parse_args()
    cfg = ROOT / "configs" / "sim_teleop.yaml"
    if args.no_rt:
        text = cfg.read_text().replace("realtime_priority: 20", "realtime_priority: 0")
        cfg = Path("/tmp") / "bench_sim_teleop_nort.yaml"
        cfg.write_text(text.replace("worlds/slalom.yaml", str(ROOT / "configs" / "worlds" / "slalom.yaml")))
    launcher = Launcher(cfg, on_line=lambda n, l: None)
    launcher.start()
    watcher = SetupWatcher(launcher.setup.rig, launcher.hub_endpoint)
    base: dict = {}
    try:
        time.sleep(2.0)
        t = threading.Thread(target=plain_loop, args=(args.duration, not args.no_rt, base))
        t.start()
        t.join()
        wheel = watcher.obs.health.get("wheel")
    finally:
        watcher.close()
        launcher.stop()
    b = base["report"]
    print(f"{'500 Hz loop':<28}{'cycles':>8}{'late':>7}{'late %':>8}{'p99 ms':>9}{'max ms':>9}")
    print(f"{'plain RateLoop (baseline)':<28}{b.cycles:>8}{b.late_cycles:>7}{100 * b.late_fraction:>8.2f}"
          f"{b.p99_late_s * 1e3:>9.3f}{b.max_late_s * 1e3:>9.3f}")
    if wheel is None:
        print("wheel service published no health")
        return
    late = 100.0 * wheel.late_cycles / max(wheel.cycles, 1)
    print(f"{'wheel service (in demo)':<28}{wheel.cycles:>8}{wheel.late_cycles:>7}{late:>8.2f}"
          f"{wheel.p99_late_s * 1e3:>9.3f}{wheel.max_late_s * 1e3:>9.3f}")
    print(f"target < 1 % late: {'PASS' if late < 1.0 else 'FAIL'}  (whole-life figures of the wheel service; "
          f"the demo track is ~25 s, the robot then waits at the goal)")


if __name__ == "__main__":
    main()
