"""Benchmark: the simulated Phantom servo loop at 1 kHz, while other services run.

    python bench/bench_phantom_loop.py [--duration 60] [--load teleop|none] [--publish-every 1]
                                       [--rt-priority 20]

Same run, same load, one after the other, each for ``--duration`` s:

1. baseline: a plain ``time.sleep`` loop on absolute 1 ms deadlines doing nothing;
2. PhantomService (sim stylus + simulated novice on the square task) over Zenoh,
   rendering path guidance (K = 118 N/m) streamed at 50 Hz by a separate guidance
   process, publishing StylusState every ``--publish-every`` cycles;

both with normal scheduling and with the loop thread SCHED_FIFO at ``--rt-priority``
(the PhantomService ``realtime_priority`` param; 0 skips the real-time rows).

Load (``--load teleop``): the whole simulated teleoperation setup
(configs/sim_teleop.yaml: 500 Hz wheel/pedal with its operator, teleop, DaNI robot,
guidance) runs as separate processes meanwhile.

Prints, for both loops, the fraction of cycles starting more than 0.5 ms late and
the p50/p99/max lateness, plus the servo step's own duration. Target: < 0.5 % late.
"""

from __future__ import annotations

import argparse
import math
import os
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
RATE_HZ = 1000.0
LATE_S = 0.5e-3


def sleep_loop(duration_s: float) -> np.ndarray:
    """Lateness (s) of each cycle of a bare time.sleep loop on absolute deadlines."""
    period = 1.0 / RATE_HZ
    n = int(duration_s * RATE_HZ)
    late = np.empty(n)
    deadline = time.monotonic()
    for i in range(n):
        now = time.monotonic()
        late[i] = max(0.0, now - deadline)
        if now - deadline > period:  # skip missed cycles, as the service loop does
            deadline += (now - deadline) // period * period
        deadline += period
        delay = deadline - time.monotonic()
        if delay > 0:
            time.sleep(delay)
    return late


def run_guidance(endpoint: str, rig: str) -> None:
    """(child process) Stream CS-HG path guidance for the square task at 50 Hz."""
    from lbg_net.sim.operators.stylus import square_task

    from lbg_net.bus.config import SessionConfig
    from lbg_net.bus.messages import IMPEDANCE_STYLUS, STYLUS_STATE, StylusImpedanceCommand
    from lbg_net.bus.transport import Bus

    bus = Bus.open(SessionConfig(connect=(endpoint,)), rig)
    pub = bus.publisher(IMPEDANCE_STYLUS)
    state = bus.subscriber(STYLUS_STATE)
    path = square_task().polyline
    seq = 0
    while True:
        now = time.monotonic()
        latest = state.latest()
        x = np.array(latest.msg.position_m) if latest else path.points[0]
        piece = path.local_piece(x, 1, 3)
        seq += 1
        pub.put(
            StylusImpedanceCommand(
                seq=seq,
                stamp_s=now,
                stiffness=118.0,
                damping=0.5,
                force_limit=3.3,
                valid_until_s=now + 0.1,
                path_m=tuple(piece.reshape(-1).tolist()),
            )
        )
        time.sleep(0.02)


def set_fifo(priority: int) -> None:
    if priority:
        os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(priority))
    else:
        os.sched_setscheduler(0, os.SCHED_OTHER, os.sched_param(0))


def phantom_loop(duration_s: float, endpoint: str, rig: str, publish_every: int, rt_priority: int):
    from lbg_net.devices.phantom.sim import SimStylus
    from lbg_net.services.phantom import PhantomParams, PhantomService, StylusOperatorConfig

    from lbg_net.bus.config import SessionConfig
    from lbg_net.bus.runtime import LoopStats
    from lbg_net.bus.transport import Bus

    step_s: list[float] = []
    guided = [0]

    class TimedPhantom(PhantomService):
        def step(self, now: float) -> None:
            t0 = time.perf_counter()
            super().step(now)
            step_s.append(time.perf_counter() - t0)
            guided[0] += self.device.last_force_n.any()

    params = PhantomParams(
        rate_hz=RATE_HZ,
        late_threshold_s=LATE_S,
        publish_every=publish_every,
        operator=StylusOperatorConfig(task="square", skill="novice", seed=1, laps=0),
        realtime_priority=rt_priority,
    )
    bus = Bus.open(SessionConfig(connect=(endpoint,)), rig)
    svc = TimedPhantom("phantom", rig, params, bus, SimStylus())
    svc.loop.stats = LoopStats(
        LATE_S, window=int(duration_s * RATE_HZ * 1.1) + 1000
    )  # keep every cycle
    svc.run(duration_s)
    stats = svc.loop.stats
    late = stats._recent[: min(stats.cycles, stats._recent.size)]
    return late, stats.skipped_cycles, np.array(step_s), guided[0] / max(1, len(step_s))


def describe(name: str, late: np.ndarray, skipped: int = 0) -> str:
    n = late.size + skipped
    frac = (np.count_nonzero(late > LATE_S) + skipped) / n
    p50, p99 = np.percentile(late, [50, 99])
    return (
        f"{name:<22}{n:>9}{100 * frac:>9.3f}{p50 * 1e3:>10.3f}{p99 * 1e3:>10.3f}"
        f"{late.max() * 1e3:>10.3f}{skipped:>9}"
    )


def run_child(kind: str, args, endpoint: str, prio: int, out: Path) -> dict:
    """Run one measured loop in its own process (as the launcher runs a service)."""
    cmd = [
        sys.executable,
        __file__,
        "--role",
        kind,
        "--endpoint",
        endpoint,
        "--duration",
        str(args.duration),
        "--publish-every",
        str(args.publish_every),
        "--rt-priority",
        str(prio),
        "--out",
        str(out),
    ]
    subprocess.run(cmd, check=True, timeout=args.duration * 3 + 60)
    with np.load(out) as z:
        return {k: z[k] for k in z.files}


def child(args) -> int:
    if args.role == "guidance":
        run_guidance(args.endpoint, "bench")
    elif args.role == "baseline":
        set_fifo(args.rt_priority)
        np.savez(args.out, late=sleep_loop(args.duration), skipped=0)
    else:
        late, skipped, step_s, guided = phantom_loop(
            args.duration, args.endpoint, "bench", args.publish_every, args.rt_priority
        )
        np.savez(args.out, late=late, skipped=skipped, step_s=step_s, guided=guided)
    return 0


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--duration", type=float, default=60.0, help="seconds per loop (default 60)")
    ap.add_argument("--load", choices=("teleop", "none"), default="teleop")
    ap.add_argument("--publish-every", type=int, default=1)
    ap.add_argument(
        "--rt-priority",
        type=int,
        default=20,
        help="SCHED_FIFO priority of the loop thread (0: off)",
    )
    ap.add_argument("--role", default="bench", help=argparse.SUPPRESS)
    ap.add_argument("--endpoint", default="", help=argparse.SUPPRESS)
    ap.add_argument("--out", default="", help=argparse.SUPPRESS)
    args = ap.parse_args()
    if args.role != "bench":
        return child(args)

    import tempfile

    from lbg_net.bus.config import SessionConfig
    from lbg_net.ops.launch import Launcher, open_hub

    launcher = None
    hub, endpoint = open_hub(SessionConfig())
    guidance = None
    modes = [0] + ([args.rt_priority] if args.rt_priority else [])
    rows, steps = [], []
    try:
        if args.load == "teleop":
            lines: list[str] = []
            launcher = Launcher(
                REPO / "configs" / "sim_teleop.yaml", on_line=lambda n, l: lines.append(l)
            )
            launcher.start()
            time.sleep(2.0)  # let it settle into driving
        print(
            f"1 kHz loops, {args.duration:.0f} s each, load: {args.load}, {os.cpu_count()} cores, "
            f"loadavg at start {os.getloadavg()[0]:.2f}",
            flush=True,
        )
        with tempfile.TemporaryDirectory() as tmp:
            for prio in modes:
                r = run_child("baseline", args, endpoint, prio, Path(tmp) / f"base{prio}.npz")
                rows.append(
                    (f"time.sleep baseline{' rt' if prio else ''}", r["late"], int(r["skipped"]))
                )
            guidance = subprocess.Popen(
                [sys.executable, __file__, "--role", "guidance", "--endpoint", endpoint]
            )
            time.sleep(1.0)
            for prio in modes:
                r = run_child("phantom", args, endpoint, prio, Path(tmp) / f"phantom{prio}.npz")
                rows.append(
                    (f"phantom service{' rt' if prio else ''}", r["late"], int(r["skipped"]))
                )
                steps.append((prio, r["step_s"], float(r["guided"])))
    finally:
        if guidance is not None:
            guidance.terminate()
            guidance.wait(5)
        if launcher is not None:
            launcher.stop()
        hub.close()
    print(f"loadavg at the end {os.getloadavg()[0]:.2f}")
    print(
        f"{'loop':<22}{'cycles':>9}{'late %':>9}{'p50 ms':>10}{'p99 ms':>10}{'max ms':>10}{'skipped':>9}"
    )
    for name, late, skipped in rows:
        print(describe(name, late, skipped))
    n_modes = len(modes)
    for i in range(n_modes):
        base, phantom = rows[i][1], rows[n_modes + i][1]
        p99_b, p99_p = np.percentile(base, 99), np.percentile(phantom, 99)
        ratio = p99_p / p99_b if p99_b > 0 else math.inf
        print(f"p99 lateness ratio phantom / baseline{' (rt)' if modes[i] else ''}: {ratio:.2f}")
    for prio, step_s, guided in steps:
        print(
            f"servo step{' (rt)' if prio else ''}: median {np.median(step_s) * 1e6:.0f} us, "
            f"p99 {np.percentile(step_s, 99) * 1e6:.0f} us; guidance force on in {100 * guided:.0f} % of cycles"
        )
    for name, late, skipped in rows[n_modes:]:
        frac = (np.count_nonzero(late > LATE_S) + skipped) / (late.size + skipped)
        print(
            f"target < 0.5 % late, {name}: {'met' if frac < 0.005 else 'NOT met'} ({100 * frac:.3f} %)"
        )
    return 0


if __name__ == "__main__":
    sys.exit(main())
