"""Can one inference process serve 50 rigs at 50 Hz with 4 models each?

Times one 20 ms period for N rigs (lambda_K, lambda_B and the two HMM-GMR
set-point models of chapter 4, 25 states) two ways — InferenceEngine.step rig by
rig, and InferenceEngine.step_many for all rigs at once (what the inference service
runs; similarity and set-point models batched) — against the same loop that only builds the per-rig input dicts (the
baseline), and checks that both ways give the same outputs. The budget is 20 ms
per period. The inputs are a simulated novice's drive (far from the expert
models: most windows score in the -100s to -1000s).

    python bench/bench_inference_rigs.py [--models DIR] [--rigs 50] [--periods 200]
"""

from __future__ import annotations

import argparse
import tempfile
import time
from pathlib import Path

import numpy as np

from lbg_net.sim.operators.driver import preset
from lbg_net.guidance.inference import InferenceEngine
from lbg_net.trials.drive import DriveSetup, run_drive
from lbg_net.training.drive import DriveTrainingConfig, load_inference_spec, train_drive_models

ROOT = Path(__file__).resolve().parents[1]


def run(args) -> None:
    setup = DriveSetup.from_world_file(ROOT / "configs" / "worlds" / "slalom.yaml")
    if args.models:
        spec_path = Path(args.models) / "inference.yaml"
    else:
        spec_path = train_drive_models(setup, tempfile.mkdtemp(), DriveTrainingConfig(setpoints="thesis"))
    spec = load_inference_spec(spec_path)
    per_rig, batched = InferenceEngine(spec), InferenceEngine(spec)  # same models, separate rig state
    n_models = sum(len(c.names) for c in batched.gains.values()) + len(batched.setpoints)
    trial = run_drive(setup, preset("novice", 1), seed=1)
    frames = [trial.messages_at(k) for k in range(len(trial.data["t"]))]
    rigs = [f"rig{i}" for i in range(args.rigs)]
    base, loop, many = [], [], []
    worst = 0.0
    for p in range(args.periods):
        latest = {rig: frames[(p + 7 * i) % len(frames)] for i, rig in enumerate(rigs)}
        t0 = time.perf_counter()
        for rig in rigs:
            dict(latest[rig])
        base.append(time.perf_counter() - t0)
        t0 = time.perf_counter()
        outs = {rig: per_rig.step(rig, latest[rig]) for rig in rigs}
        loop.append(time.perf_counter() - t0)
        t0 = time.perf_counter()
        outs_many = batched.step_many(latest)
        many.append(time.perf_counter() - t0)
        for rig in rigs:  # the batched step must give the per-rig answer
            a, b = outs[rig], outs_many[rig]
            sp_a = tuple(v for axis in sorted(a.setpoints) for v in a.setpoints[axis])
            sp_b = tuple(v for axis in sorted(b.setpoints) for v in b.setpoints[axis])
            diff = np.subtract(a.scores + (a.stiffness, a.damping) + sp_a, b.scores + (b.stiffness, b.damping) + sp_b)
            worst = max(worst, float(np.nanmax(np.abs(diff))))
    base, loop, many = (np.array(v) * 1e3 for v in (base, loop, many))
    rescued = sum(c._hmm.log_space_steps for c in batched.gains.values() if c._hmm is not None)
    weighting = ", ".join(sorted({c.gmr.weights for c in batched.setpoints.values()}))
    print(f"{args.rigs} rigs x {n_models} models, {args.periods} periods of 20 ms")
    print(f"{'':<40}{'p50 ms':>9}{'p99 ms':>9}{'p99/20ms':>10}")
    for label, v in (("baseline (build inputs only)", base), ("InferenceEngine.step, rig by rig", loop),
                     ("InferenceEngine.step_many, all rigs", many)):
        print(f"{label:<40}{np.median(v):>9.3f}{np.percentile(v, 99):>9.3f}{np.percentile(v, 99) / 20:>10.2f}")
    print(f"step_many / step (p50): {np.median(many) / np.median(loop):.2f}; largest |difference| between "
          f"them (scores, gains, set-points): {worst:.1e}")
    print(f"rescued in log space: scorer {rescued} of {args.periods * args.rigs * 5 * 2} row-steps "
          f"(HMM-GMR: exact log-space filter, weights {weighting})")
    print(f"per rig: {np.median(many) / args.rigs * 1e3:.0f} us; share of the 20 ms period: "
          f"{np.median(many) / 20 * 100:.0f} % (p99 {np.percentile(many, 99) / 20 * 100:.0f} %) -> "
          f"{'keeps up' if np.percentile(many, 99) < 20 else 'falls behind'}")


if __name__ == "__main__":
    ap = argparse.ArgumentParser()
    ap.add_argument("--models", help="folder with inference.yaml (default: train quick models)")
    ap.add_argument("--rigs", type=int, default=50)
    ap.add_argument("--periods", type=int, default=200)
    run(ap.parse_args())
