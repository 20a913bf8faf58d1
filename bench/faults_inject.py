"""Fault-injection pass figures: N injections of each kind into a running simulated
teleop setup; counts how often the safe state was reached within its deadline.

    python bench/faults_inject.py --n 100                 # all kinds, as shipped
    python bench/faults_inject.py --n 20 --kinds wheel:STOP --topology peer

Kinds are SERVICE:SIGNAL. teleop/wheel faults must stop the robot (the proxy's
first cycle with a stop reason) within --robot-deadline (0.3 s) of the injection;
guidance faults must fade the forces to zero within --fade-deadline (20 ms) of the
last command's valid_until (the time from the injection, i.e. validity horizon +
fade, is printed beside it). Every injection must recover (SIGCONT or the
launcher's restart) before the next one.

The setup copies the shipped configs/sim_teleop.yaml (session mode, lease, the
wheel's SCHED_FIFO priority and fade, the robot's deadman); --topology, --lease-ms,
--fade-s and --realtime-priority override it for comparisons.

Prints per kind: passes, median / p90 / p99 / max, a histogram, recoveries, and
every injection over its deadline or not recovered, with what was measured from
what, the process's state, the safeguard that fired and what the loops did.
Baseline: the bound each safeguard gives on its own (deadman timeout, lease).
"""

from __future__ import annotations

import argparse
import os
import signal
import statistics
import sys
import tempfile
import time
from pathlib import Path

from lbg_net.ops.faults import TOPOLOGIES, FaultRig, Injection, RigOptions, percentile

ALL_KINDS = (
    "teleop:KILL",
    "teleop:STOP",
    "wheel:KILL",
    "wheel:STOP",
    "guidance:KILL",
    "guidance:STOP",
)

ROBOT_BINS_MS = (50, 100, 150, 200, 250, 300)
FADE_BINS_MS = (11, 12, 13, 14, 16, 18, 20)


def load() -> str:
    one, five, fifteen = os.getloadavg()
    return f"load average {one:.2f} {five:.2f} {fifteen:.2f} on {os.cpu_count()} cores"


def histogram(values_ms: list[float], bins: tuple[int, ...]) -> str:
    counts = [0] * (len(bins) + 1)
    for v in values_ms:
        counts[next((i for i, b in enumerate(bins) if v <= b), len(bins))] += 1
    labels = [f"<={b}" for b in bins] + [f">{bins[-1]}"]
    return "  ".join(f"{lab}:{n}" for lab, n in zip(labels, counts) if n or lab.startswith("<="))


def run(args) -> int:
    opts = RigOptions(lease_ms=args.lease_ms, fade_s=args.fade_s, realtime_priority=args.realtime_priority,
                      topology=None if args.topology == "shipped" else args.topology,
                      observer_priority=args.observer_priority)
    kinds = args.kinds or ALL_KINDS
    results: dict[str, list[Injection]] = {k: [] for k in kinds}
    print(f"start: {load()}", flush=True)
    t_start = time.monotonic()
    with tempfile.TemporaryDirectory(prefix="lbg-faults-") as tmp, FaultRig(Path(tmp), opts) as rig:
        opts = rig.opts
        print(f"setup: topology {opts.topology}, lease {opts.lease_ms} ms, deadman {opts.robot_timeout_s} s, "
              f"commands valid {opts.valid_for_s * 1e3:.0f} ms, fade {opts.fade_s * 1e3:.0f} ms, "
              f"wheel SCHED_FIFO {opts.realtime_priority or 'off'}, robot proxy SCHED_FIFO as RobotProxyParams", flush=True)
        if rig.wait_ready(60) is None:
            print("setup never became ready:\n" + rig.log_tail(), file=sys.stderr)
            return 1
        for i in range(args.n):
            for kind in kinds:
                service, sig_name = kind.split(":")
                sig = signal.SIGKILL if sig_name == "KILL" else signal.SIGSTOP
                guidance = service == "guidance"
                if rig.wait_ready(30, force=True) is None:
                    print(f"[{kind} #{i}] not ready before injection: {rig.flowing(time.monotonic() - 1)}",
                          file=sys.stderr)
                time.sleep(args.settle_s)
                inj = rig.inject(service, sig)
                if guidance:
                    rig.measure_fade(inj)
                else:
                    rig.measure_robot_stop(inj)
                rig.recover(inj, force=guidance)
                results[kind].append(inj)
                if args.verbose:
                    print(inj.describe(), flush=True)
            if (i + 1) % 10 == 0:
                print(f"  {i + 1}/{args.n} rounds, {load()}", flush=True)
    elapsed = time.monotonic() - t_start
    print(f"\nfault injection: N={args.n} per kind in {elapsed / 60:.1f} min; end: {load()}")
    print(f"  robot faults: injection -> first proxy cycle with a stop reason, deadline {args.robot_deadline * 1e3:.0f} ms")
    print(f"  guidance faults: last command's valid_until -> both torques zero, deadline "
          f"{args.fade_deadline * 1e3:.0f} ms (from the injection: valid_until horizon + fade)")
    print(f"{'kind':<15}{'pass':>9}{'median':>9}{'p90':>9}{'p99':>9}{'max':>9}{'recovered':>11}"
          f"{'recovery p50':>14}{'from fault p50':>16}")
    ok = True
    unresolved_total: dict[str, int] = {}
    for kind, injs in results.items():
        guidance = kind.startswith("guidance")
        deadline = args.fade_deadline if guidance else args.robot_deadline
        vals = [x.value() for x in injs]
        good = [v for v in vals if v is not None]
        passed = sum(1 for x in injs if x.value() is not None and x.value() <= deadline and not x.notes
                     and not x.not_ready)
        unresolved = sum(1 for x in injs if x.unresolved(deadline))
        rec = [x.recovered_s for x in injs if x.recovered_s is not None]
        ok &= passed == len(injs) and len(rec) == len(injs)
        unresolved_total[kind] = unresolved
        from_fault = [x.fade_from_fault_s for x in injs if x.fade_from_fault_s is not None]
        nan = float("nan")
        print(f"{kind:<15}{passed:>5}/{len(injs):<3}"
              f"{statistics.median(good) * 1e3 if good else nan:>7.1f}ms{percentile(good, 90) * 1e3:>7.1f}ms"
              f"{percentile(good, 99) * 1e3:>7.1f}ms{max(good) * 1e3 if good else nan:>7.1f}ms"
              f"{len(rec):>7}/{len(injs):<3}{statistics.median(rec) if rec else nan:>12.2f} s"
              f"{statistics.median(from_fault) * 1e3 if from_fault else nan:>14.1f}ms")
    for kind, injs in results.items():
        n = sum(1 for x in injs if x.not_ready)
        if n:
            print(f"  {kind}: {n} injections found the setup not driving/forced already (listed below): "
                  f"a route broke during the settle time")
    for kind, n in unresolved_total.items():
        if n:
            what = "wheel states between the last torque" if kind.startswith("guidance") else \
                "robot states between the last driving one"
            print(f"  {kind}: {n} of the misses unresolved: the observer lost the {what} (within the deadline) "
                  f"and the first safe one it saw")
    print("distribution (ms):")
    for kind, injs in results.items():
        guidance = kind.startswith("guidance")
        vals = [x.value() * 1e3 for x in injs if x.value() is not None]
        missing = sum(1 for x in injs if x.value() is None)
        reasons: dict[str, int] = {}
        for x in injs:
            if x.stop_reason:
                key = x.stop_reason.split(":")[0]
                reasons[key] = reasons.get(key, 0) + 1
        extra = f"  none measured:{missing}" if missing else ""
        why = ("  stopped by: " + ", ".join(f"{k} ({n})" for k, n in reasons.items())) if reasons else ""
        print(f"  {kind:<15}{histogram(vals, FADE_BINS_MS if guidance else ROBOT_BINS_MS)}{extra}{why}")
    bad = [x for injs in results.values() for x in injs
           if x.value() is None or x.value() > (args.fade_deadline if x.service == "guidance" else args.robot_deadline)
           or x.recovered_s is None or x.notes or x.not_ready]
    if bad:
        print(f"over the deadline, not recovered or with notes ({len(bad)}):")
        for x in bad:
            print("  " + x.describe())
    else:
        print("every injection within its deadline and recovered")
    print(f"baseline (each safeguard alone): deadman {opts.robot_timeout_s * 1e3:.0f} ms + one 20 ms proxy cycle "
          f"after the last drive command (wheel faults add teleop's 100 ms state timeout); a hung process's "
          f"liveliness lapses after the {opts.lease_ms} ms lease; a command's force lasts its "
          f"{opts.valid_for_s * 1e3:.0f} ms validity + {opts.fade_s * 1e3:.0f} ms fade")
    return 0 if ok else 1


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--n", type=int, default=100)
    p.add_argument("--kinds", nargs="+", default=None, choices=ALL_KINDS)
    p.add_argument("--topology", choices=("shipped", *TOPOLOGIES[:2]), default="shipped",
                   help="session layout: as configs/sim_teleop.yaml (default), peers at the hub, clients of it")
    p.add_argument("--lease-ms", type=int, default=None, help="default: as shipped")
    p.add_argument("--fade-s", type=float, default=None, help="wheel fade after valid_until; default: as shipped")
    p.add_argument("--realtime-priority", type=int, default=None, help="wheel servo SCHED_FIFO; default: as shipped")
    p.add_argument("--observer-priority", type=int, default=1,
                   help="SCHED_FIFO of the observer's bus threads, so it does not lose the states it times (0: off)")
    p.add_argument("--robot-deadline", type=float, default=0.3)
    p.add_argument("--fade-deadline", type=float, default=0.020)
    p.add_argument("--settle-s", type=float, default=0.3)
    p.add_argument("--verbose", action="store_true")
    return run(p.parse_args())


if __name__ == "__main__":
    sys.exit(main())
