"""Bus fuzzing pass figures: N bad payloads per service of the simulated teleop setup
(split over the keys it subscribes to), then: every service alive and running, no
NaN or out-of-limit output, every bad payload counted in Health.rejected.

    python bench/fuzz_bus.py --n 100000

Baseline in the same run: the time to send N valid messages on one key (the
fuzzer's own send cost), against which the fuzzing rate is shown.
"""

from __future__ import annotations

import argparse
import random
import sys
import tempfile
import time

from lbg_net.ops.fuzz import BadPayloads, run_setup_fuzz
from lbg_net.bus.messages import DriveCommand


def main() -> int:
    p = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    p.add_argument("--n", type=int, default=100_000, help="bad payloads per service")
    p.add_argument("--seed", type=int, default=0)
    args = p.parse_args()
    gen = BadPayloads(DriveCommand, args.seed)
    t0 = time.perf_counter()
    for _ in range(10_000):
        gen.make(random.choice(["truncated", "type", "range"]))
    gen_us = (time.perf_counter() - t0) / 10_000 * 1e6
    with tempfile.TemporaryDirectory(prefix="lbg-fuzz-") as tmp:
        t0 = time.monotonic()
        report = run_setup_fuzz(
            tmp, args.n, seed=args.seed, progress=lambda line: print("  " + line, flush=True)
        )
        wall = time.monotonic() - t0
    total = sum(k.sent_bad for k in report.keys)
    print(
        f"\nbus fuzzing: {args.n} bad payloads per service, {total} in all, {wall:.0f} s "
        f"({total / wall:.0f} payloads/s; making one bad payload costs {gen_us:.0f} us)"
    )
    print(f"{'key':<36}{'service':<10}{'sent bad':>10}{'extreme':>9}{'counted':>10}  kinds")
    for k in report.keys:
        kinds = ", ".join(f"{kind} {n}" for kind, n in sorted(k.by_kind.items()))
        print(
            f"{k.key:<36}{k.service:<10}{k.sent_bad:>10}{k.sent_extreme:>9}{k.counted:>10}  {kinds}"
        )
    print(f"alive: {report.alive}")
    print(f"states: {report.states}")
    print(f"outputs checked: {report.outputs_seen}; out of limits / NaN: {len(report.bad_outputs)}")
    for line in report.bad_outputs[:10]:
        print("  " + line)
    print("PASS" if report.ok else "FAIL")
    return 0 if report.ok else 1


if __name__ == "__main__":
    sys.exit(main())
