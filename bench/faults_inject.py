"""Fault-injection pass figures: N injections of each kind into a running simulated
teleop setup; counts how often the safe state was reached within its deadline.

    python bench/faults_inject.py --n 100                 # all kinds
    python bench/faults_inject.py --n 20 --kinds wheel:STOP --lease-ms 500

Kinds are SERVICE:SIGNAL. teleop/wheel faults must stop the robot (zero commanded
wheel speed) within --robot-deadline (0.3 s); guidance faults must fade the forces
to zero within --fade-deadline (20 ms) of the last command's valid_until. Every
injection must recover (SIGCONT or the launcher's restart) before the next one.
Prints counts, median / p99 / max per kind, and the baseline: the same setup's
deadman timeout (the bound the proxy would hit with liveliness detection off).
"""

from __future__ import annotations

import argparse
import signal
import statistics
import sys
import tempfile
import time
from pathlib import Path

from lbg_net.faults import FaultRig, RigOptions, percentile

ALL_KINDS = (
    "teleop:KILL",
    "teleop:STOP",
    "wheel:KILL",
    "wheel:STOP",
    "guidance:KILL",
    "guidance:STOP",
)


def run(args) -> int:
    opts = RigOptions(lease_ms=args.lease_ms, fade_s=args.fade_s)
    kinds = args.kinds or ALL_KINDS
    results: dict[str, list] = {k: [] for k in kinds}
    with tempfile.TemporaryDirectory(prefix="lbg-faults-") as tmp, FaultRig(Path(tmp), opts) as rig:
        if rig.wait_ready(60) is None:
            print("setup never became ready:\n" + rig.log_tail(), file=sys.stderr)
            return 1
        for i in range(args.n):
            for kind in kinds:
                service, sig_name = kind.split(":")
                sig = signal.SIGKILL if sig_name == "KILL" else signal.SIGSTOP
                guidance = service == "guidance"
                if rig.wait_ready(30, force=True) is None:
                    print(f"[{kind} #{i}] not ready before injection", file=sys.stderr)
                time.sleep(args.settle_s)
                inj = rig.inject(service, sig)
                if guidance:
                    rig.measure_fade(inj)
                else:
                    rig.measure_robot_stop(inj)
                rig.recover(inj, force=guidance)
                results[kind].append(inj)
                if args.verbose:
                    print(inj, flush=True)
            if (i + 1) % 10 == 0:
                print(f"  {i + 1}/{args.n} rounds", flush=True)
    print(
        f"\nfault injection: N={args.n} per kind, lease {args.lease_ms} ms, deadman {opts.robot_timeout_s} s, "
        f"fade {opts.fade_s * 1e3:.0f} ms after valid_until"
    )
    print(
        f"{'kind':<15}{'deadline':>9}{'pass':>7}{'median':>9}{'p99':>9}{'max':>9}{'recovered':>11}"
        f"{'recovery p50':>14}{'wheels still p50':>18}"
    )
    ok = True
    for kind, injs in results.items():
        guidance = kind.startswith("guidance")
        deadline = args.fade_deadline if guidance else args.robot_deadline
        vals = [(x.fade_s if guidance else x.robot_stop_s) for x in injs]
        passed = sum(1 for v in vals if v is not None and v <= deadline and not any(injs[0].notes))
        rec = [x.recovered_s for x in injs if x.recovered_s is not None]
        still = [x.wheels_still_s for x in injs if x.wheels_still_s is not None]
        good = [v for v in vals if v is not None]
        ok &= passed == len(injs) and len(rec) == len(injs)
        print(
            f"{kind:<15}{deadline * 1e3:>7.0f}ms{passed:>4}/{len(injs):<3}"
            f"{statistics.median(good) * 1e3 if good else float('nan'):>7.1f}ms"
            f"{percentile(good, 99) * 1e3:>7.1f}ms{max(good) * 1e3 if good else float('nan'):>7.1f}ms"
            f"{len(rec):>7}/{len(injs):<3}{statistics.median(rec) if rec else float('nan'):>12.2f} s"
            f"{(statistics.median(still) * 1e3 if still else float('nan')):>15.0f}ms"
        )
    for kind, injs in results.items():
        deadline = args.fade_deadline if kind.startswith("guidance") else args.robot_deadline
        misses = [x for x in injs if (x.fade_s if kind.startswith("guidance") else x.robot_stop_s) is None
                  or (x.fade_s if kind.startswith("guidance") else x.robot_stop_s) > deadline]
        if misses:
            print(f"  {kind}: {len(misses)} over the deadline, {sum(x.machine_stalled for x in misses)} of them "
                  f"while the host starved the processes (gap in the loops / late last command)")
        if kind.startswith("guidance"):
            slow = [x for x in injs if x.fade_s is not None and x.fade_s > args.fade_deadline]
            for x in slow:
                print(
                    f"  {kind} over the deadline: {x.fade_s * 1e3:.1f} ms after valid_until, "
                    f"{(x.fade_from_expiry_s or 0) * 1e3:.1f} ms after the renderer's expiry (arrival + validity), "
                    f"longest servo-loop gap {(x.servo_gap_s or 0) * 1e3:.1f} ms, last command seen "
                    f"{(x.last_command_age_s or 0) * 1e3:.1f} ms before the injection"
                )
            exp = [x.fade_from_expiry_s for x in injs if x.fade_from_expiry_s is not None]
            if exp:
                print(
                    f"  {kind}: fade from the renderer's expiry: median {statistics.median(exp) * 1e3:.1f} ms, "
                    f"max {max(exp) * 1e3:.1f} ms"
                )
    print(
        f"baseline (no liveliness, deadman only): robot stops <= {opts.robot_timeout_s * 1e3:.0f} ms + 1 cycle "
        f"after the last drive command; wheel faults add teleop's 100 ms state timeout"
    )
    return 0 if ok else 1


def main() -> int:
    p = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    p.add_argument("--n", type=int, default=100)
    p.add_argument("--kinds", nargs="+", default=None, choices=ALL_KINDS)
    p.add_argument("--lease-ms", type=int, default=200)
    p.add_argument("--fade-s", type=float, default=0.015)
    p.add_argument("--robot-deadline", type=float, default=0.3)
    p.add_argument("--fade-deadline", type=float, default=0.020)
    p.add_argument("--settle-s", type=float, default=0.3)
    p.add_argument("--verbose", action="store_true")
    return run(p.parse_args())


if __name__ == "__main__":
    sys.exit(main())
