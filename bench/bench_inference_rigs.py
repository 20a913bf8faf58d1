"""Can one inference process serve 50 rigs at 50 Hz with 4 models each?

Times InferenceEngine.step for N rigs per 20 ms period (lambda_K, lambda_B and the
two HMM-GMR set-point models of chapter 4, 25 states), against the same loop that
only builds the per-rig input dicts (the baseline). The budget is 20 ms per period.

    python bench/bench_inference_rigs.py [--models DIR] [--rigs 50] [--periods 200]
"""

from __future__ import annotations

import argparse
import tempfile
import time
from pathlib import Path

import numpy as np

from lbg_net.devices.operators.driver import preset
from lbg_net.inference import InferenceEngine
from lbg_net.sim.drive import DriveSetup, run_drive
from lbg_net.training.drive import DriveTrainingConfig, load_inference_spec, train_drive_models

ROOT = Path(__file__).resolve().parents[1]


def run(args) -> None:
    setup = DriveSetup.from_world_file(ROOT / "configs" / "worlds" / "slalom.yaml")
    if args.models:
        spec_path = Path(args.models) / "inference.yaml"
    else:
        spec_path = train_drive_models(setup, tempfile.mkdtemp(), DriveTrainingConfig(setpoints="thesis"))
    engine = InferenceEngine(load_inference_spec(spec_path))
    n_models = sum(len(c.names) for c in engine.gains.values()) + len(engine.setpoints)
    trial = run_drive(setup, preset("novice", 1), seed=1)
    frames = [trial.messages_at(k) for k in range(len(trial.data["t"]))]
    rigs = [f"rig{i}" for i in range(args.rigs)]
    base, ours = [], []
    for p in range(args.periods):
        t0 = time.perf_counter()
        for i, rig in enumerate(rigs):
            dict(frames[(p + 7 * i) % len(frames)])
        base.append(time.perf_counter() - t0)
        t0 = time.perf_counter()
        for i, rig in enumerate(rigs):
            engine.step(rig, frames[(p + 7 * i) % len(frames)])
        ours.append(time.perf_counter() - t0)
    base, ours = np.array(base) * 1e3, np.array(ours) * 1e3
    print(f"{args.rigs} rigs x {n_models} models, {args.periods} periods of 20 ms")
    print(f"{'':<34}{'p50 ms':>9}{'p99 ms':>9}")
    print(f"{'baseline (build inputs only)':<34}{np.median(base):>9.3f}{np.percentile(base, 99):>9.3f}")
    print(f"{'InferenceEngine.step, all rigs':<34}{np.median(ours):>9.3f}{np.percentile(ours, 99):>9.3f}")
    print(f"per rig: {np.median(ours) / args.rigs * 1e3:.0f} us; share of the 20 ms period: "
          f"{np.median(ours) / 20 * 100:.0f} % (p99 {np.percentile(ours, 99) / 20 * 100:.0f} %) -> "
          f"{'keeps up' if np.percentile(ours, 99) < 20 else 'falls behind'}")


if __name__ == "__main__":
    ap = argparse.ArgumentParser()
    ap.add_argument("--models", help="folder with inference.yaml (default: train quick models)")
    ap.add_argument("--rigs", type=int, default=50)
    ap.add_argument("--periods", type=int, default=200)
    run(ap.parse_args())
