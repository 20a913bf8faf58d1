"""Chapter 4 skill models from simulated expert demonstrations.

1. Demonstrations: the expert operator drives the track in the lock-step
   simulation with guidance off; only finished, collision-free runs are kept
   (the thesis trains on successful runs).
2. Models (Bakis GMM-HMMs, thesis ch. 4: 25 states, 2 mixtures):
   λ_K over (θ_s, θ̇_s, θ_p, θ̇_p, d, φ, x, y) -> stiffness K_LbG (eq. 25),
   λ_B over the same with the robot velocity (vx, vy) for the position -> damping B_LbG (eq. 26),
   set-points by HMM-GMR (eq. 19-22) on single-Gaussian Bakis HMMs, in one of
   three forms (``setpoints``):
   ``thesis``: λ_θs, λ_θp over (θ, θ̇) of each axis, as printed;
   ``context`` (default): the same with θ extended by the robot position and θ̇
   by its velocity, so the forward variable knows where on the track the
   operator is (θ̂ is then the expert's steering at this place, not at this
   time); ``policy``: one HMM over (θ_s, θ̇_s, θ_p, θ̇_p, x, y, heading, d) and the
   GMR conditional of the controls on the pose. ``policy`` extrapolates badly for
   a novice far from the demonstrations and made guidance worse in our runs;
   ``context`` did best (docs/chapter4.md). The demonstrations wander a little
   (``demo_wander_rad``) so they cover more than one line through the track.
3. Modulation ranges: S_max = median expert window similarity, S_min = the
   ``s_min_percentile`` of unguided novice windows (both on runs not used for
   training): windows less expert-like than a typical novice's get the full gain.
4. Output: model files (npz + JSON) and ``inference.yaml``, the inference
   spec the service and the studies load.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass
from pathlib import Path
from typing import Literal

import numpy as np
import yaml

from lbg_net.sim.operators.driver import preset
from lbg_net.guidance.features import FEATURES
from lbg_net.trials.drive import DriveSetup, DriveTrial, run_drive

log = logging.getLogger("lbg_net.training")

LAMBDA_K = ("steer", "steer_rate", "pedal", "pedal_rate", "distance", "angle", "x", "y")
LAMBDA_B = ("steer", "steer_rate", "pedal", "pedal_rate", "distance", "angle", "vx", "vy")


POLICY_OUTPUTS = ("steer", "steer_rate", "pedal", "pedal_rate")
POLICY_CONTEXT = ("x", "y", "heading", "distance")


def gmr_features(axis: str, context: bool) -> tuple[tuple[str, ...], list[int], list[int]]:
    """(feature names, θ dims, θ̇ dims) of the per-axis HMM-GMR model of ``axis``."""
    rate = f"{axis}_rate"
    if not context:
        return (axis, rate), [0], [1]
    return (axis, "x", "y", rate, "vx", "vy"), [0, 1, 2], [3, 4, 5]


@dataclass(frozen=True)
class DriveTrainingConfig:
    demonstrations: int = 6
    calibration_runs: int = 4
    n_states: int = 25
    n_mix: int = 2
    n_iter: int = 15
    min_covar: float = 1e-4
    setpoints: Literal["policy", "context", "thesis"] = "context"
    stiffness_max: float = 0.8     # K_LbG range top (N·m: eq. 35 divides by a distance)
    damping_max: float = 0.01      # B_LbG range top (N·m·s)
    filter_window: int = 5
    s_min_percentile: float = 50.0
    demo_wander_rad: float = 0.12  # expert steering wander in the demos: they then show recoveries
    seed: int = 1000               # demonstration seeds start here (studies use small seeds)


def record_demonstrations(setup: DriveSetup, n: int, seed: int, skill: str = "expert",
                          clean_only: bool = True, wander_rad: float | None = None) -> list[DriveTrial]:
    trials, s = [], seed
    changes = {} if wander_rad is None else {"wander_rad": wander_rad}
    while len(trials) < n and s < seed + 10 * n:
        tr = run_drive(setup, preset(skill, s, **changes), seed=s)
        s += 1
        if not clean_only or (tr.finished and tr.collisions == 0):
            trials.append(tr)
    if len(trials) < n:
        raise RuntimeError(f"only {len(trials)} of {n} clean {skill} runs in {s - seed} tries")
    return trials


def _fit_hmm(trials, names, cfg: DriveTrainingConfig, n_mix: int, label: str):
    from lbg_net.models.hmm import GMMHMM

    X = [t.features(names) for t in trials]
    model = GMMHMM(n_components=cfg.n_states, n_mix=n_mix, topology="bakis", n_iter=cfg.n_iter,
                   min_covar=cfg.min_covar, random_state=cfg.seed,
                   callback=lambda it, ll: log.info("%s: iteration %d log-likelihood %.1f", label, it, ll))
    model.fit(np.vstack(X), [len(x) for x in X])
    return model


def _window_scores(model_path: Path, trials: list[DriveTrial], window: int) -> np.ndarray:
    from lbg_net.models.modelfile import load_model
    from lbg_net.models.streaming import StreamingScorer

    mf = load_model(model_path)
    scorer = StreamingScorer([mf.model], window=window)
    out = []
    for k, t in enumerate(trials):
        X = t.features(mf.feature_names)
        out += [scorer.push(k, x)[0] for x in X[window:]]
    out = np.array(out)
    return out[np.isfinite(out)]


def train_drive_models(setup: DriveSetup, out_dir: str | Path, cfg: DriveTrainingConfig = DriveTrainingConfig(),
                       window: int = 5) -> Path:
    """Record, train, calibrate; write model files and ``inference.yaml`` into ``out_dir``."""
    from lbg_net.models.hmm_gmr import HMMGMR
    from lbg_net.models.modelfile import save_model

    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    demos = record_demonstrations(setup, cfg.demonstrations, cfg.seed, wander_rad=cfg.demo_wander_rad)
    log.info("recorded %d clean expert demonstrations", len(demos))
    summary = {"demonstrations": len(demos), "samples": int(sum(len(d.data["t"]) for d in demos)),
               "source": "lbg_net.trials.drive expert operator", "world": setup.world.spec.name}
    units = lambda names: [FEATURES[n][1] for n in names]  # noqa: E731
    paths = {}
    for label, names in (("lambda_K", LAMBDA_K), ("lambda_B", LAMBDA_B)):
        model = _fit_hmm(demos, names, cfg, cfg.n_mix, label)
        paths[label] = save_model(out / f"{label}.npz", model, names, units(names), summary)
    if cfg.setpoints == "policy":
        names = POLICY_OUTPUTS + POLICY_CONTEXT
        hmm = _fit_hmm(demos, names, cfg, 1, "lambda_theta")
        gmr = HMMGMR(hmm, list(range(4)), list(range(4, 8)))
        paths["policy"] = save_model(out / "lambda_theta.npz", gmr, names, units(names), summary)
        setpoints = {"policy": paths["policy"].name}
    else:
        for axis in ("steer", "pedal"):
            names, pd, vd = gmr_features(axis, cfg.setpoints == "context")
            hmm = _fit_hmm(demos, names, cfg, 1, f"lambda_theta_{axis}")
            paths[axis] = save_model(out / f"lambda_theta_{axis}.npz", HMMGMR(hmm, pd, vd), names, units(names),
                                     summary)
        setpoints = {"steer": paths["steer"].name, "pedal": paths["pedal"].name}
    experts = record_demonstrations(setup, cfg.calibration_runs, cfg.seed + 500)
    novices = record_demonstrations(setup, cfg.calibration_runs, cfg.seed + 700, skill="novice", clean_only=False)
    spec = {"window": window, "rate_hz": 50.0}
    for gain, label, top in (("stiffness", "lambda_K", cfg.stiffness_max), ("damping", "lambda_B", cfg.damping_max)):
        s_max = float(np.median(_window_scores(paths[label], experts, window)))
        s_min = float(np.percentile(_window_scores(paths[label], novices, window), cfg.s_min_percentile))
        if not s_min < s_max:
            s_min = s_max - 1.0
        log.info("%s: similarity range [%.1f, %.1f] -> gain [0, %g]", label, s_min, s_max, top)
        spec[gain] = {"models": [paths[label].name], "filter_window": cfg.filter_window,
                      "modulation": {"s_min": s_min, "s_max": s_max, "k_min": 0.0, "k_max": top}}
    spec["setpoints"] = setpoints
    target = out / "inference.yaml"
    target.write_text("# written by lbg_net.training.drive; paths are relative to this file\n"
                      + yaml.safe_dump(spec, sort_keys=False))
    return target


def load_inference_spec(path: str | Path):
    """The :class:`~lbg_net.guidance.inference.InferenceSpec` of an ``inference.yaml``."""
    from lbg_net.bus.config import build, load_yaml
    from lbg_net.guidance.inference import InferenceSpec

    return build(InferenceSpec, load_yaml(path), file=str(path))
