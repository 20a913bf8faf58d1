"""Benchmark: start-up of a device service with the compiled servo, cold and warm cache.

    python bench/bench_servo_startup.py [--runs 3] [--cache-dir DIR]

Times ``lbg-net run <setup> phantom`` (simulated Phantom with its simulated operator,
1 kHz, StylusState at 500 Hz) from spawning the process to the first StylusState an
observer on loopback receives:

* compiled, cold: an empty ``NUMBA_CACHE_DIR`` (everything compiles);
* compiled, warm: the same cache dir again, ``--runs`` times;
* python: ``servo: python`` (no numba kernels at all), ``--runs`` times — the baseline.

Target: warm < 2 s. Prints each run and the medians, then where a warm compiled start
spends its extra time (in a fresh process: ``import numba``; numba's CPU target set-up
on the first kernel; loading the stylus loop from the cache).
"""

from __future__ import annotations

import argparse
import os
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from lbg_net.bus import messages as m
from lbg_net.bus.transport import Bus
from lbg_net.testing import listener_config

SETUP = """\
rig: bench
session: {{mode: peer, listen: ["tcp/127.0.0.1:0"], connect: ["{endpoint}"], multicast: false}}
services:
  phantom:
    kind: phantom
    driver: sim
    params:
      rate_hz: 1000
      publish_every: 2
      servo: {servo}
      operator: {{task: square, skill: novice, seed: 1, laps: 0}}
"""


def time_to_first_state(setup: Path, observer: Bus, cache_dir: Path, timeout_s: float = 300.0) -> float:
    states = observer.subscriber(m.STYLUS_STATE)
    n0 = states.count
    env = {**os.environ, "NUMBA_CACHE_DIR": str(cache_dir)}
    t0 = time.monotonic()
    proc = subprocess.Popen([sys.executable, "-m", "lbg_net.cli", "run", str(setup), "phantom"], env=env,
                            stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    try:
        while states.count == n0:
            if proc.poll() is not None:
                sys.exit(f"lbg-net run exited with {proc.returncode}: {proc.stderr.read()[-2000:]}")
            if time.monotonic() - t0 > timeout_s:
                sys.exit(f"no StylusState within {timeout_s} s")
            time.sleep(0.002)
        return time.monotonic() - t0
    finally:
        proc.terminate()
        proc.wait(15)


BREAKDOWN = """\
import time
t0 = time.perf_counter()
import numba
t1 = time.perf_counter()
from lbg_net.control.servo.block import new_block, seqlock_write
import numpy as np
b = new_block(2)
t2 = time.perf_counter()
seqlock_write(b, np.zeros(2))   # first cached kernel: numba's target set-up + one cache load
t3 = time.perf_counter()
from lbg_net.devices.phantom.sim import SimStylus
from lbg_net.control.servo.config import ServoConfig
d = SimStylus(); d.use_compiled_servo(ServoConfig()); d.open(); d.close()
t4 = time.perf_counter()
print(f"import numba {t1 - t0:.2f} s, first kernel (target set-up + cache load) {t3 - t2:.2f} s, "
      f"stylus servo open/close from the cache {t4 - t3:.2f} s")
"""


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--runs", type=int, default=3, help="warm and python runs (default 3)")
    ap.add_argument("--cache-dir", default="", help="numba cache dir to start empty (default: a temp dir)")
    args = ap.parse_args()
    cfg, endpoint = listener_config()
    observer = Bus.open(cfg, "bench")
    with tempfile.TemporaryDirectory() as tmp:
        cache = Path(args.cache_dir) if args.cache_dir else Path(tmp) / "numba-cache"
        shutil.rmtree(cache, ignore_errors=True)
        cache.mkdir(parents=True)
        setups = {}
        for servo in ("compiled", "python"):
            setups[servo] = Path(tmp) / f"phantom_{servo}.yaml"
            setups[servo].write_text(SETUP.format(endpoint=endpoint, servo=servo))
        print(f"{os.cpu_count()} cores, loadavg {os.getloadavg()[0]:.2f}; NUMBA_CACHE_DIR={cache}", flush=True)
        cold = time_to_first_state(setups["compiled"], observer, cache)
        print(f"compiled, cold cache: {cold:.2f} s ({sum(1 for _ in cache.rglob('*.nbc'))} cached objects written)",
              flush=True)
        rows = {"compiled, warm": [], "python": []}
        for _ in range(args.runs):
            rows["compiled, warm"].append(time_to_first_state(setups["compiled"], observer, cache))
            rows["python"].append(time_to_first_state(setups["python"], observer, cache))
            print(f"compiled, warm: {rows['compiled, warm'][-1]:.2f} s   python: {rows['python'][-1]:.2f} s", flush=True)
        env = {**os.environ, "NUMBA_CACHE_DIR": str(cache)}
        out = subprocess.run([sys.executable, "-c", BREAKDOWN], env=env, capture_output=True, text=True, timeout=300)
        breakdown = out.stdout.strip() or out.stderr[-500:]
    observer.close()
    warm, py = np.median(rows["compiled, warm"]), np.median(rows["python"])
    print(f"\nmedian time to first StylusState: compiled warm {warm:.2f} s, python {py:.2f} s "
          f"(ratio {warm / py:.2f}); cold {cold:.2f} s; loadavg {os.getloadavg()[0]:.2f}")
    print(f"warm compiled start, in-process: {breakdown}")
    print(f"target warm < 2 s: {'met' if warm < 2.0 else 'NOT met'}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
