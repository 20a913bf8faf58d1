"""Can one inference process serve 100 rigs at 50 Hz with 4 models each, on one core?

Times one 20 ms period for N rigs (lambda_K, lambda_B and the two HMM-GMR
set-point models of chapter 4) three ways in the same run, period by period —
InferenceEngine.step rig by rig, and InferenceEngine.step_many for all rigs at once
(what the inference service runs; similarity and set-point models batched) with
the compiled model kernels (backend "numba", the default) and with the NumPy
reference steps (backend "numpy") — against the same loop that only builds the
per-rig input dicts (the baseline), and checks that all give the same outputs.
Then, after those periods, step_many runs the same periods again as the service runs
it after its start-up: with the heap frozen once (``Service.freeze_heap``: gc.freeze(),
so a full garbage collection walks only the objects made since).
Wall-clock and this thread's CPU time are both reported: on a shared machine the
wall clock also counts the time other processes hold the core. Target: p99 of
step_many < 10 ms (half the period). The inputs are a simulated novice's drive
(far from the expert models: most windows score in the -100s to -1000s, and most
scorer steps are renormalised).

    python bench/bench_inference_rigs.py [--models DIR] [--rigs 100] [--periods 300] [--cpu N]
    python bench/bench_inference_rigs.py --startup [--models DIR] [--runs 3]

``--cpu N`` pins this process to core N first (the "one core" of the target).
``--startup``: fresh processes that start what the inference service starts — import
the service, the model kernels (numba: compile, or load from the cache), build the
engine from the model files, a first step of every model — with an empty NUMBA_CACHE_DIR (cold),
then with that cache (warm, ``--runs`` times). A start is the time from the spawn to
the first step done (the process's exit, also printed, is not part of it). Without the
kernels (backend numpy) a start costs the same minus the kernels line. Target: warm
start < 2 s.
"""

from __future__ import annotations

import argparse
import gc
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from lbg_net.sim.operators.driver import preset
from lbg_net.guidance.inference import InferenceEngine
from lbg_net.trials.drive import DriveSetup, run_drive
from lbg_net.training.drive import DriveTrainingConfig, load_inference_spec, train_drive_models
from lbg_net.study.ch4 import preregistered_training

ROOT = Path(__file__).resolve().parents[1]


def use_backend(engine: InferenceEngine, backend: str) -> InferenceEngine:
    """Switch every scorer and HMM-GMR of the engine to ``backend``."""
    for ch in engine.gains.values():
        if ch._hmm is not None:
            ch._hmm.backend = backend
    for ch in engine.setpoints.values():
        ch.gmr.backend = backend
    return engine


def flat(out) -> tuple[float, ...]:
    sp = tuple(v for axis in sorted(out.setpoints) for v in out.setpoints[axis])
    return tuple(out.scores) + (out.stiffness, out.damping) + sp


FROZEN = "step_many, numba, heap frozen"


def run(args) -> None:
    if args.cpu is not None:
        os.sched_setaffinity(0, {args.cpu})
    setup = DriveSetup.from_world_file(ROOT / "configs" / "worlds" / "slalom.yaml")
    if args.models:
        spec_path = Path(args.models) / "inference.yaml"
    else:
        spec_path = train_drive_models(setup, tempfile.mkdtemp(), preregistered_training(DriveTrainingConfig(setpoints="thesis")))
    spec = load_inference_spec(spec_path)
    # same models, separate rig state
    engines = {"InferenceEngine.step, rig by rig": InferenceEngine(spec),
               "step_many, all rigs, numba": InferenceEngine(spec),
               "step_many, all rigs, numpy": use_backend(InferenceEngine(spec), "numpy")}
    served_engine = InferenceEngine(spec)
    per_rig = engines["InferenceEngine.step, rig by rig"]
    n_models = sum(len(c.names) for c in per_rig.gains.values()) + len(per_rig.setpoints)
    trial = run_drive(setup, preset("novice", 1), seed=1)
    frames = [trial.messages_at(k) for k in range(len(trial.data["t"]))]
    rigs = [f"rig{i}" for i in range(args.rigs)]
    calls = {"baseline (build inputs only)": lambda latest: {rig: dict(latest[rig]) for rig in rigs}}
    calls["InferenceEngine.step, rig by rig"] = lambda latest: {rig: per_rig.step(rig, latest[rig]) for rig in rigs}
    for label in ("step_many, all rigs, numba", "step_many, all rigs, numpy"):
        calls[label] = engines[label].step_many
    wall = {k: [] for k in calls}
    cpu = {k: [] for k in calls}
    worst = dict.fromkeys(list(calls)[2:], 0.0)
    for p in range(args.periods):
        latest = {rig: frames[(p + 7 * i) % len(frames)] for i, rig in enumerate(rigs)}
        outs = {}
        for label, f in calls.items():
            c0, t0 = time.thread_time(), time.perf_counter()
            outs[label] = f(latest)
            wall[label].append(time.perf_counter() - t0)
            cpu[label].append(time.thread_time() - c0)
        ref = outs["InferenceEngine.step, rig by rig"]
        for label in worst:  # every batched step must give the per-rig answer
            for rig in rigs:
                diff = np.subtract(flat(ref[rig]), flat(outs[label][rig]))
                worst[label] = max(worst[label], float(np.nanmax(np.abs(diff))))
    # then as the service runs after its start-up: the heap frozen once (Service.freeze_heap)
    gc.collect()
    gc.freeze()
    for p in range(args.periods):
        latest = {rig: frames[(p + 7 * i) % len(frames)] for i, rig in enumerate(rigs)}
        c0, t0 = time.thread_time(), time.perf_counter()
        got = served_engine.step_many(latest)
        wall.setdefault(FROZEN, []).append(time.perf_counter() - t0)
        cpu.setdefault(FROZEN, []).append(time.thread_time() - c0)
    gc.unfreeze()
    last = outs["step_many, all rigs, numba"]   # the same periods from a fresh state: the same last outputs
    worst[FROZEN] = max(float(np.nanmax(np.abs(np.subtract(flat(got[r]), flat(last[r]))))) for r in rigs)
    print(f"{args.rigs} rigs x {n_models} models, {args.periods} periods of 20 ms; "
          f"{'pinned to core ' + str(args.cpu) if args.cpu is not None else 'not pinned'}; "
          f"loadavg {os.getloadavg()[0]:.1f} on {os.cpu_count()} cores")
    print(f"{'':<36}{'wall p50':>10}{'p99 ms':>8}{'CPU p50':>10}{'p99 ms':>8}  vs step, rig by rig")
    for label in wall:
        w, c = np.array(wall[label]) * 1e3, np.array(cpu[label]) * 1e3
        d = f"  max |diff| {worst[label]:.1e}" if label in worst else ""
        print(f"{label:<36}{np.median(w):>10.3f}{np.percentile(w, 99):>8.3f}{np.median(c):>10.3f}"
              f"{np.percentile(c, 99):>8.3f}{d}")
    numba, numpy_ = (np.array(wall[f"step_many, all rigs, {b}"]) * 1e3 for b in ("numba", "numpy"))
    numba_cpu = np.array(cpu["step_many, all rigs, numba"]) * 1e3
    served = np.array(wall[FROZEN]) * 1e3
    scorer = engines["step_many, all rigs, numba"].gains["stiffness"]._hmm
    weighting = ", ".join(sorted({c.gmr.weights for c in per_rig.setpoints.values()}))
    print(f"numpy / numba step_many (wall p50): {np.median(numpy_) / np.median(numba):.2f} x; "
          f"per rig (numba): {np.median(numba) / args.rigs * 1e3:.0f} µs")
    print(f"lambda_K scorer (numba): {scorer.shifted_steps} of {args.periods * args.rigs} pushes renormalised, "
          f"{scorer.log_space_steps} rows recomputed in log space; HMM-GMR weights {weighting}")
    print(f"step_many (numba) p99: wall {np.percentile(numba, 99):.2f} ms, CPU {np.percentile(numba_cpu, 99):.2f} ms "
          f"-> {'meets' if np.percentile(numba, 99) < 10 else 'misses'} the 10 ms target on the wall clock, "
          f"{'meets' if np.percentile(numba_cpu, 99) < 10 else 'misses'} it in CPU time")
    print(f"step_many (numba) with the heap frozen, as the service runs it: p99 wall {np.percentile(served, 99):.2f} ms "
          f"-> {'meets' if np.percentile(served, 99) < 10 else 'misses'} the 10 ms target")


STARTUP = """
import json, sys, time
t0 = time.perf_counter()
import lbg_net.services.inference  # noqa: F401  (what the service process imports)
from lbg_net.guidance.inference import InferenceEngine
from lbg_net.training.drive import load_inference_spec
t1 = time.perf_counter()
import lbg_net.models.kernels  # noqa: F401  (numba, and both kernels compiled or loaded)
t2 = time.perf_counter()
engine = InferenceEngine(load_inference_spec(sys.argv[1]))
t3 = time.perf_counter()
import numpy as np
X = np.zeros((1, len(engine.feature_names)))  # one sample through every model (no compilation left)
for ch in [*engine.gains.values(), *engine.setpoints.values()]:
    ch.step_many(["rig"], X[:, engine._index[id(ch)]])
t4 = time.perf_counter()
print(json.dumps({"imports": t1 - t0, "kernels": t2 - t1, "engine": t3 - t2, "first step": t4 - t3,
                  "ready_at": time.time()}))
"""


def startup(spec_path: Path, runs: int) -> None:
    with tempfile.TemporaryDirectory() as cache:
        env = {**os.environ, "NUMBA_CACHE_DIR": cache}

        def once() -> dict:
            t0, spawned = time.perf_counter(), time.time()
            out = subprocess.run([sys.executable, "-c", STARTUP, str(spec_path)], env=env,
                                 capture_output=True, text=True, timeout=900)
            if out.returncode:
                sys.exit(out.stderr[-2000:])
            got = json.loads(out.stdout)
            # ready: spawn to the first step done (what a start costs); process: to its exit
            ready = got.pop("ready_at") - spawned
            return {**got, "ready": ready, "process": time.perf_counter() - t0}

        rows = {"cold (empty cache)": [once()]}
        rows["warm"] = [once() for _ in range(runs)]
    print(f"inference service start-up, fresh processes; loadavg {os.getloadavg()[0]:.1f} on {os.cpu_count()} cores")
    for label, got in rows.items():
        med = {k: np.median([r[k] for r in got]) for k in got[0]}
        print(f"{label:20s} " + "  ".join(f"{k} {v:5.2f} s" for k, v in med.items()) + f"  (median of {len(got)})")
    warm = rows["warm"]
    total = np.median([r["ready"] for r in warm])
    kernels = np.median([r["kernels"] for r in warm])
    print(f"warm start (spawn to the first step done) {total:.2f} s, of which the kernels {kernels:.2f} s "
          f"(without them: {total - kernels:.2f} s) -> {'meets' if total < 2 else 'misses'} the 2 s target; "
          f"the process, exit included, {np.median([r['process'] for r in warm]):.2f} s")


if __name__ == "__main__":
    ap = argparse.ArgumentParser()
    ap.add_argument("--models", help="folder with inference.yaml (default: train quick models)")
    ap.add_argument("--rigs", type=int, default=100)
    ap.add_argument("--periods", type=int, default=300)
    ap.add_argument("--cpu", type=int, help="pin this process to this core")
    ap.add_argument("--startup", action="store_true", help="time the start-up instead (fresh processes)")
    ap.add_argument("--runs", type=int, default=3, help="warm start-ups (--startup)")
    args = ap.parse_args()
    if args.startup:
        if args.models:
            spec = Path(args.models) / "inference.yaml"
        else:
            setup = DriveSetup.from_world_file(ROOT / "configs" / "worlds" / "slalom.yaml")
            spec = train_drive_models(setup, tempfile.mkdtemp(), preregistered_training(DriveTrainingConfig(setpoints="thesis")))
        startup(spec, args.runs)
    else:
        run(args)
