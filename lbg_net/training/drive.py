"""Chapter 4 skill models from simulated expert demonstrations (thesis 4.3.1).

1. Demonstrations: ``experts`` simulated expert subjects (each its own
   parameters, :func:`lbg_net.sim.operators.driver.subject`) drive with guidance
   off; only finished, collision-free runs are kept (the thesis trains on
   successful runs). By default they drive generated random tracks
   (``track: random``, seeds from ``track_seed``; the studies test on other
   seeds, :func:`lbg_net.sim.world.tracks.check_disjoint`); ``track: fixed``
   uses the setup's world.
2. Models (Bakis GMM-HMMs, thesis: 25 states chosen by BIC, 2 mixtures):
   λ_K over (θ_s, θ̇_s, θ_p, θ̇_p, d, φ, x, y) -> stiffness K_LbG (eq. 25),
   λ_B over the same with the robot velocity (vx, vy) for the position -> damping B_LbG (eq. 26),
   set-points by HMM-GMR (eq. 19-22, single-Gaussian Bakis HMMs), ``setpoints``:
   ``thesis`` (default): λ_θs over (θ_s, θ̇_s) and λ_θp over (θ_p, θ̇_p), as printed;
   ``context``: θ extended by the robot position and θ̇ by its velocity (the
   forward variable then knows where on the track the operator is);
   ``policy``: one HMM over (θ_s, θ̇_s, θ_p, θ̇_p, x, y, heading, d) and the GMR
   conditional of the controls on the pose.
   K: by BIC for every model (default), or ``n_states`` for all. BIC
   (:mod:`lbg_net.models.bic`) counts effective samples (frames / integrated
   autocorrelation time, ``bic_effective``), starts from ``bic_states`` and
   extends the grid while the minimum is on an edge (up to ``bic_max_states``);
   a minimum still on an edge is an error; the held-out log-likelihood is
   recorded beside it (``bic_heldout``; leave one track out, ``bic_heldout_by``:
   8 drives on 4 tracks and λ_K sees x, y, so leaving one drive out lets another
   drive of the same track explain it). EM runs to ``tol``
   (``n_iter`` a cap; iterations used and ``converged_`` recorded).
   A K the demonstrations cannot support (fewer than 2 samples per free
   parameter of a Gaussian, or a demonstration shorter than K) is an error
   naming the keys to change (or, under BIC, that candidate is skipped and
   reported); so is a fit that fails (LinAlgError) at some K. A NaN in a
   demonstration is an error naming it and the feature.
3. Modulation ranges (``s_range``): the thesis chose MS_min/MS_max "based on the
   results of a pretest user study to minimize motion recognition error rate" and
   prints no values for ch. 4.

   * ``percentile`` (default): S_max = median expert window similarity (held-out
     runs of the same experts), S_min = the ``s_min_percentile`` of the windows of
     ``calibration_runs`` pretest novices (other people than any study's subjects),
     all on training tracks.
   * ``pretest``: the recipe. A pretest cohort of ``calibration_runs`` expert
     subjects who gave no demonstration (ids from ``PRETEST_EXPERT_IDS``) and the
     ``calibration_runs`` pretest novices, one run each on the training tracks, its
     own ids and trial seeds (asserted disjoint from the demonstrators, their runs
     and every study subject and trial: :func:`check_pretest_cohort`); S_min = the
     threshold minimising the balanced window recognition error of its windows
     (:mod:`lbg_net.training.pretest`), S_max = the median of its experts' windows
     (no printed upper end in ch. 4). Curves in ``training.json`` (``pretest``) and
     ``pretest.png``.
4. Output: model files (npz + JSON, with the BIC table in their ``training``
   metadata), ``bic.png`` and ``bic.txt``, ``training.json`` (tracks, people and
   K of every model) and ``inference.yaml``, the spec the service and the studies load.
"""

from __future__ import annotations

import contextlib
import dataclasses
import json
import logging
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Literal

import numpy as np
import yaml

from lbg_net.errors import ConfigError
from lbg_net.guidance.features import FEATURES
from lbg_net.models.stable_hmm_gmr import SETPOINT_MODELS
from lbg_net.training.setpoints import fit_setpoint_model, format_setpoint_checks
from lbg_net.sim.operators.driver import DriverParams, subject
from lbg_net.sim.world.tracks import TrackConfig, generate_track, track_seeds
from lbg_net.trials.drive import DriveSetup, DriveTrial, run_drive
from lbg_net.viz.bic import bic_summary, format_bic, plot_bic

log = logging.getLogger("lbg_net.training")

LAMBDA_K = ("steer", "steer_rate", "pedal", "pedal_rate", "distance", "angle", "x", "y")
LAMBDA_B = ("steer", "steer_rate", "pedal", "pedal_rate", "distance", "angle", "vx", "vy")
POLICY_OUTPUTS = ("steer", "steer_rate", "pedal", "pedal_rate")
POLICY_CONTEXT = ("x", "y", "heading", "distance")

#: seed offsets of the people and runs (identity seeds; trial seeds add their own block)
EXPERT_IDS, NOVICE_IDS, PRETEST_EXPERT_IDS = 0, 700, 800
DEMO_TRIALS, HELDOUT_TRIALS, PRETEST_TRIALS, PRETEST_EXPERT_TRIALS = 100_000, 200_000, 300_000, 400_000


def gmr_features(axis: str, context: bool) -> tuple[tuple[str, ...], list[int], list[int]]:
    """(feature names, θ dims, θ̇ dims) of the per-axis HMM-GMR model of ``axis``."""
    rate = f"{axis}_rate"
    if not context:
        return (axis, rate), [0], [1]
    return (axis, "x", "y", rate, "vx", "vy"), [0, 1, 2], [3, 4, 5]


@dataclass(frozen=True)
class DriveTrainingConfig:
    demonstrations: int = 8            # clean expert drives trained on (thesis: 11 users x 3)
    experts: int = 4                   # simulated expert subjects giving them (round robin)
    subject_spread: float = 0.15       # log-normal σ of each person's parameters around the preset
    calibration_runs: int = 4          # held-out expert runs and pretest novices (one run each)
    track: Literal["random", "fixed"] = "random"
    tracks: TrackConfig = TrackConfig()
    training_tracks: int = 4           # distinct random tracks the demonstrations cycle over
    track_seed: int = 10_000           # first training track seed (studies test below it)
    n_states: int | None = None        # one K for every model; None: by BIC over bic_states
    bic_states: tuple[int, ...] = (2, 4, 6, 8, 12)  # the start grid; extended while the minimum is on an edge
    bic_max_states: int = 60           # the cap of the upward extension
    bic_effective: Literal["mean", "max", "none"] = "max"  # N_eff by the slowest feature's τ_int (the held-out rule: docs/chapter4.md)
    bic_heldout: bool = True           # held-out log-likelihood beside BIC (the check, never the choice)
    bic_heldout_by: Literal["track", "demonstration"] = "track"  # what a held-out fold leaves out
    n_mix: int = 2
    n_iter: int = 500                  # EM cap: EM runs to ``tol``; the iterations used are recorded
    tol: float = 1e-2                  # EM stops when log L gains less (GMMHMM's default)
    init_refine: int = 1               # Viterbi re-segmentation rounds before EM (GMMHMM)
    min_covar: float = 1e-4            # relative floor: best held-out LL of 1e-4, 1e-3, 1e-2 (docs/chapter4.md)
    setpoints: Literal["thesis", "context", "policy"] = "thesis"
    setpoint_model: Literal["seds_hmm_gmr", "hmm_gmr", "gmm_seds"] = "seds_hmm_gmr"  # thesis 4.3.1: HMM-GMR trained with SEDS
    seds_stability_margin: float = 0.05  # SEDS's ε (the class default, fixed before any ch. 4 run)
    setpoint_check_starts: int = 1000  # closed-loop convergence check of every set-point option (0: off)
    gmr_weights: Literal["thesis", "joint", "input"] = "thesis"
    #: K_LbG range top (N·m: eq. 35 divides by a distance); ``rule`` (default): from the wheel's
    #: torque limit, resolved before training by the study's pre-registration
    #: (lbg_net.study.ch4.resolve; lbg_net.study.ch4.preregistered_training for the demo)
    stiffness_max: float | Literal["rule"] = "rule"
    #: B_LbG range top (N·m·s); ``rule`` (default): a damping ratio on the wheel inertia at the
    #: K top, resolved the same way (lbg_net.study.preregistration.wheel_damping_max)
    damping_max: float | Literal["rule"] = "rule"
    filter_window: int = 5
    s_min_percentile: float = 50.0
    s_range: Literal["percentile", "pretest"] = "percentile"
    seed: int = 1000                   # identity and trial seeds of the people start here

    def __post_init__(self) -> None:
        for name in ("demonstrations", "experts", "calibration_runs", "training_tracks", "n_mix", "n_iter"):
            if getattr(self, name) < 1:
                raise ConfigError(f"must be >= 1 (got {getattr(self, name)})", key=name)
        if self.n_states is not None and self.n_states < 1:
            raise ConfigError(f"must be >= 1 (got {self.n_states})", key="n_states")
        if self.n_states is None and (not self.bic_states or min(self.bic_states) < 1):
            raise ConfigError("give at least one candidate K >= 1 (or n_states)", key="bic_states")
        if self.n_states is None and self.bic_max_states < max(self.bic_states):
            raise ConfigError(f"must be >= the largest of bic_states ({max(self.bic_states)}, got "
                              f"{self.bic_max_states})", key="bic_max_states")
        if self.bic_heldout_by not in ("track", "demonstration"):
            raise ConfigError(f"must be track or demonstration (got {self.bic_heldout_by!r})", key="bic_heldout_by")
        if self.bic_effective not in ("mean", "max", "none"):
            raise ConfigError(f"must be mean, max or none (got {self.bic_effective!r})", key="bic_effective")
        if self.setpoint_model not in SETPOINT_MODELS:
            raise ConfigError(f"must be one of {', '.join(SETPOINT_MODELS)} (got {self.setpoint_model!r})",
                              key="setpoint_model")
        if self.setpoints == "policy" and self.setpoint_model != "hmm_gmr":
            raise ConfigError("the policy set-points are a GMR conditional of the controls on the pose, "
                              "not a dynamical system: use setpoint_model: hmm_gmr", key="setpoint_model")
        if self.setpoints == "context" and self.setpoint_model == "gmm_seds":
            raise ConfigError("GMM-SEDS set-points are one axis on its own angle (setpoints: thesis)",
                              key="setpoint_model")
        if not self.seds_stability_margin > 0:
            raise ConfigError(f"must be > 0 (got {self.seds_stability_margin})", key="seds_stability_margin")
        if self.setpoint_check_starts < 0:
            raise ConfigError(f"must be >= 0 (got {self.setpoint_check_starts})", key="setpoint_check_starts")
        if not 0.0 <= self.s_min_percentile <= 100.0:
            raise ConfigError(f"must be in [0, 100] (got {self.s_min_percentile})", key="s_min_percentile")
        if self.s_range not in ("percentile", "pretest"):
            raise ConfigError(f"must be percentile or pretest (got {self.s_range!r})", key="s_range")

    @property
    def state_candidates(self) -> tuple[int, ...]:
        return (self.n_states,) if self.n_states is not None else tuple(sorted(set(self.bic_states)))

    def track_seeds(self) -> list[int]:
        """Seeds of the training tracks ([] on a fixed world)."""
        return track_seeds(self.track_seed, self.training_tracks) if self.track == "random" else []


@dataclass
class TrainingDrives:
    """Every drive the training uses, with who drove it and on which track."""

    demos: list[DriveTrial]
    heldout: list[DriveTrial]            # expert runs not trained on (S_max, recognition)
    pretest: list[DriveTrial]            # novice runs (S_min, recognition)
    track_seeds: list[int]
    people: dict[str, list[int]] = field(default_factory=dict)  # identity seeds per role
    pretest_experts: list[DriveTrial] = field(default_factory=list)  # s_range: pretest only

    def by_subject(self) -> dict[str, list[DriveTrial]]:
        """Drives grouped by person ("expert<id>", "novice<id>"): demos, held-out and pretest."""
        out: dict[str, list[DriveTrial]] = {}
        for t in self.demos + self.heldout + self.pretest:
            out.setdefault(f"{t.meta['skill']}{t.meta['person']}", []).append(t)
        return out


def _drive(setup: DriveSetup, cfg: DriveTrainingConfig, person: DriverParams, person_id: int, trial_seed: int,
           track: int | None) -> DriveTrial:
    on = setup.on(generate_track(cfg.tracks, track, key="training.tracks")) if track is not None else setup
    tr = run_drive(on, dataclasses.replace(person, seed=trial_seed), seed=trial_seed)
    tr.meta.update(person=person_id, track_seed=track)
    return tr


def collect_drives(setup: DriveSetup, cfg: DriveTrainingConfig = DriveTrainingConfig()) -> TrainingDrives:
    """Record the demonstrations, the held-out expert runs and the pretest novice runs."""
    tracks = cfg.track_seeds() or [None]
    expert_ids = [cfg.seed + EXPERT_IDS + e for e in range(cfg.experts)]
    experts = [subject("expert", i, cfg.subject_spread) for i in expert_ids]
    demos, tries = [], 0
    while len(demos) < cfg.demonstrations and tries < 10 * cfg.demonstrations:
        e = tries % cfg.experts
        tr = _drive(setup, cfg, experts[e], expert_ids[e], cfg.seed + DEMO_TRIALS + tries, tracks[tries % len(tracks)])
        tries += 1
        if tr.finished and tr.collisions == 0:
            demos.append(tr)
    if len(demos) < cfg.demonstrations:
        raise ConfigError(f"only {len(demos)} of {cfg.demonstrations} expert drives were clean in {tries} tries: "
                          "the tracks are too hard for the experts (training.tracks)", key="training.demonstrations")
    heldout = [_drive(setup, cfg, experts[k % cfg.experts], expert_ids[k % cfg.experts],
                      cfg.seed + HELDOUT_TRIALS + k, tracks[(k + 1) % len(tracks)]) for k in range(cfg.calibration_runs)]
    novice_ids = [cfg.seed + NOVICE_IDS + j for j in range(cfg.calibration_runs)]
    pretest = [_drive(setup, cfg, subject("novice", i, cfg.subject_spread), i, cfg.seed + PRETEST_TRIALS + j,
                      tracks[j % len(tracks)]) for j, i in enumerate(novice_ids)]
    people = {"expert": expert_ids, "novice": novice_ids}
    pretest_experts = []
    if cfg.s_range == "pretest":
        people["pretest_expert"] = pretest_expert_ids(cfg)
        pretest_experts = [_drive(setup, cfg, subject("expert", i, cfg.subject_spread), i,
                                  cfg.seed + PRETEST_EXPERT_TRIALS + j, tracks[j % len(tracks)])
                           for j, i in enumerate(people["pretest_expert"])]
    return TrainingDrives(demos, heldout, pretest, cfg.track_seeds(), people, pretest_experts)


def pretest_expert_ids(cfg: DriveTrainingConfig) -> list[int]:
    return [cfg.seed + PRETEST_EXPERT_IDS + j for j in range(cfg.calibration_runs)]


def pretest_ids(cfg: DriveTrainingConfig) -> dict[str, set]:
    """The pretest cohort of ``s_range: pretest``: its people's identity seeds and its trial seeds."""
    novices = {cfg.seed + NOVICE_IDS + j for j in range(cfg.calibration_runs)}
    runs = range(cfg.calibration_runs)
    return {"people": novices | set(pretest_expert_ids(cfg)),
            "seeds": {cfg.seed + PRETEST_TRIALS + j for j in runs} | {cfg.seed + PRETEST_EXPERT_TRIALS + j
                                                                      for j in runs}}


def training_ids(cfg: DriveTrainingConfig) -> dict[str, set]:
    """The demonstrators' identity seeds and every trial seed their demonstrations (up to the
    10 x ``demonstrations`` tries) and held-out runs may use."""
    return {"people": {cfg.seed + EXPERT_IDS + e for e in range(cfg.experts)},
            "seeds": {cfg.seed + DEMO_TRIALS + t for t in range(10 * cfg.demonstrations)}
            | {cfg.seed + HELDOUT_TRIALS + k for k in range(cfg.calibration_runs)}}


def check_pretest_cohort(cfg: DriveTrainingConfig, arms: dict[str, set], key: str = "training.seed") -> None:
    """ConfigError naming ``key`` if the pretest cohort shares a person or a trial seed with the
    demonstrators and their runs or with ``arms`` ("<arm>/people|seeds" -> ids)."""
    from lbg_net.training.pretest import check_cohort_disjoint

    others = {f"the demonstrators/{kind}": ids for kind, ids in training_ids(cfg).items()}
    check_cohort_disjoint(pretest_ids(cfg), others | arms, key=key)


# ---------------------------------------------------------------------------- fitting
@contextlib.contextmanager
def one_blas_thread():
    """EM's products are small: on a shared 2-core machine a second BLAS thread made a
    25-state fit 5.5x slower (measured), so fits run on one."""
    try:
        from threadpoolctl import threadpool_limits
    except ImportError:  # optional; without it BLAS keeps its own threading
        yield
        return
    with threadpool_limits(1, user_api="blas"):
        yield


def samples_needed(n_states: int, n_mix: int, n_features: int) -> int:
    """Samples a fit needs: 2 per free parameter of every full-covariance Gaussian."""
    return 2 * n_states * n_mix * (n_features + n_features * (n_features + 1) // 2)


def supports(X: list[np.ndarray], n_states: int, n_mix: int) -> str | None:
    """Why the data cannot support K states (None if it can)."""
    n, shortest, d = sum(len(x) for x in X), min(len(x) for x in X), X[0].shape[1]
    if n < samples_needed(n_states, n_mix, d):
        return (f"{n} samples, {samples_needed(n_states, n_mix, d)} needed for {n_states} states x {n_mix} "
                f"mixtures over {d} features (2 per free parameter of each Gaussian)")
    if shortest < n_states:
        return f"the shortest demonstration has {shortest} samples, fewer than {n_states} Bakis states"
    return None


def check_demonstrations(X: list[np.ndarray], names: tuple[str, ...], label: str, where: list[str] | None = None) -> None:
    """A NaN or infinity in a demonstration is an error naming the demonstration and the feature."""
    for i, x in enumerate(X):
        bad = np.argwhere(~np.isfinite(x))
        if len(bad):
            who = where[i] if where else f"demonstration {i}"
            raise ConfigError(f"{label}: {who}: NaN or infinity in feature {names[bad[0][1]]!r} at sample "
                              f"{bad[0][0]} ({len(bad)} values)", key="training.demonstrations")


def heldout_groups(demos: list[DriveTrial], cfg: DriveTrainingConfig) -> tuple[list | None, str]:
    """(one label per demonstration or None, its name) for the held-out column:
    ``bic_heldout_by: track`` groups the demonstrations by their track (leave one track out),
    unless fewer than two tracks were driven (then leave one demonstration out)."""
    tracks = [d.meta.get("track_seed") for d in demos]
    if cfg.bic_heldout_by == "track" and len(set(tracks)) >= 2:
        return tracks, "track"
    return None, "demonstration"


def fit_skill_hmm(X: list[np.ndarray], cfg: DriveTrainingConfig, n_mix: int, label: str,
                  groups: tuple[list | None, str] = (None, "demonstration")):
    """A Bakis GMM-HMM with K by BIC from ``cfg.state_candidates`` (or the one fixed K).
    ``groups``: :func:`heldout_groups` (what the held-out column leaves out).
    Returns (model, :class:`~lbg_net.models.bic.BICResult` or None)."""
    from lbg_net.models.bic import BICEdgeError, select_n_states
    from lbg_net.models.hmm import GMMHMM

    template = GMMHMM(n_components=cfg.state_candidates[0], n_mix=n_mix, topology="bakis", n_iter=cfg.n_iter,
                      tol=cfg.tol, min_covar=cfg.min_covar, init_refine=cfg.init_refine, random_state=cfg.seed)
    if len(cfg.state_candidates) == 1:
        why = supports(X, cfg.n_states, n_mix)
        if why is not None:
            raise ConfigError(f"{label}: {len(X)} demonstrations are too few for K = {cfg.n_states}: {why}; "
                              "record more (training.demonstrations) or lower training.n_states / "
                              "training.bic_states", key="training.demonstrations")
        with one_blas_thread():
            return template.fit(X), None
    try:
        with one_blas_thread():
            result = select_n_states(
                X, n_states=cfg.state_candidates, template=template, name=label,
                effective=None if cfg.bic_effective == "none" else cfg.bic_effective, max_states=cfg.bic_max_states,
                heldout=cfg.bic_heldout, heldout_groups=groups[0], check=lambda k: supports(X, k, n_mix),
                on_candidate=lambda k, b: log.info("%s: K = %d BIC %.1f", label, k, b))
    except BICEdgeError as exc:
        raise ConfigError(f"{exc}; record more demonstrations (training.demonstrations) or change "
                          "training.bic_states / training.bic_max_states", key="training.bic_states") from None
    result.heldout_by = groups[1]
    log.info("%s: %s", label, result.reason())
    return result.best, result
def _window_scores(model_path: Path, trials: list[DriveTrial], window: int, start_prior: str) -> np.ndarray:
    from lbg_net.models.modelfile import load_model
    from lbg_net.models.streaming import StreamingScorer

    mf = load_model(model_path)
    scorer = StreamingScorer([mf.model], window=window, start_prior=start_prior)
    out = []
    for k, t in enumerate(trials):
        X = t.features(mf.feature_names)
        out += [scorer.push(k, x)[0] for x in X][window - 1:]
    out = np.array(out)
    return out[np.isfinite(out)]


def pretest_range(expert: np.ndarray, novice: np.ndarray, label: str):
    """((S_min, S_max), curve) of ``s_range: pretest``: S_min the balanced-error threshold,
    S_max the median of the pretest experts' windows."""
    from lbg_net.training.pretest import recognition_threshold

    try:
        t, curve = recognition_threshold(expert, novice)
    except ValueError as exc:
        raise ConfigError(f"{label}: {exc}", key="training.s_range") from None
    s_max = float(np.median(expert))
    if not t < s_max:
        raise ConfigError(f"{label}: the pretest threshold {t:.4g} is not below the pretest experts' median "
                          f"window similarity {s_max:.4g}", key="training.s_range")
    return (t, s_max), curve


def _model_plan(cfg: DriveTrainingConfig) -> list[tuple[str, tuple[str, ...], int, tuple[list[int], list[int]] | None]]:
    """(label, features, n_mix, (θ dims, θ̇ dims) for HMM-GMR models) of every model to fit."""
    plan = [("lambda_K", LAMBDA_K, cfg.n_mix, None), ("lambda_B", LAMBDA_B, cfg.n_mix, None)]
    if cfg.setpoints == "policy":
        return plan + [("lambda_theta", POLICY_OUTPUTS + POLICY_CONTEXT, 1, (list(range(4)), list(range(4, 8))))]
    for axis in ("steer", "pedal"):
        names, pd, vd = gmr_features(axis, cfg.setpoints == "context")
        plan.append((f"lambda_theta_{axis}", names, 1, (pd, vd)))
    return plan


def train_from_drives(drives: TrainingDrives, out_dir: str | Path, cfg: DriveTrainingConfig = DriveTrainingConfig(),
                      *, window: int = 5, start_prior: str = "occupancy", world: str = "") -> Path:
    """Fit every model on ``drives``, calibrate, write the files; returns ``inference.yaml``."""
    from lbg_net.models.modelfile import save_model

    for name in ("stiffness_max", "damping_max"):
        if not isinstance(getattr(cfg, name), float):
            raise ConfigError(f"{getattr(cfg, name)!r} is resolved by a study's pre-registration (lbg-net "
                              "experiment, or lbg_net.study.ch4.preregistered_training for the default ch. 4 "
                              "study's values); training on its own needs a number", key=f"training.{name}")
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    demos = drives.demos
    summary = {"demonstrations": len(demos), "samples": int(sum(len(d.data["t"]) for d in demos)),
               "source": "lbg_net.trials.drive simulated expert subjects", "track": cfg.track,
               "world": world if cfg.track == "fixed" else "random tracks", "track_seeds": drives.track_seeds,
               "setpoints": cfg.setpoints}
    paths, tables, chosen, fit_s, why, setpoint_checks = {}, {}, {}, {}, {}, {}
    where = [f"demonstration {i} (person {d.meta.get('person')}, track {d.meta.get('track_seed')})"
             for i, d in enumerate(demos)]
    for label, names, n_mix, dims in _model_plan(cfg):
        started = time.perf_counter()
        X = [d.features(names) for d in demos]
        check_demonstrations(X, names, label, where)
        hmm, table = fit_skill_hmm(X, cfg, n_mix, label, heldout_groups(demos, cfg))
        fit_s[label] = round(time.perf_counter() - started, 2)
        chosen[label] = int(hmm.n_components)
        why[label] = table.reason() if table else "fixed (training.n_states)"
        info = summary | ({"bic": bic_summary(table)} if table else {}) | {
            "em": {"n_iter": int(hmm.n_iter_), "converged": bool(hmm.converged_), "n_iter_cap": cfg.n_iter,
                   "tol": cfg.tol, "min_covar": cfg.min_covar}}
        if table:
            tables[label] = table
        model = hmm
        if dims:
            model, setpoint_checks[label] = fit_setpoint_model(
                hmm, X, dims, [d.features(names) for d in drives.heldout], option=cfg.setpoint_model,
                gmr_weights=cfg.gmr_weights, stability_margin=cfg.seds_stability_margin,
                check_starts=cfg.setpoint_check_starts, seed=cfg.seed)
            info = info | {"setpoint_model": cfg.setpoint_model, "setpoint_checks": setpoint_checks[label]}
        paths[label] = save_model(out / f"{label}.npz", model, names, [FEATURES[n][1] for n in names], info)
        log.info("%s: K = %d (%s) in %.1f s", label, chosen[label], "BIC" if table else "fixed", fit_s[label])
    if tables:
        plot_bic(tables, out / "bic.png", title=f"ch. 4 skill models, {len(demos)} demonstrations")
        (out / "bic.txt").write_text("\n\n".join(format_bic(k, t) for k, t in tables.items()) + "\n")
    spec = {"window": window, "rate_hz": 50.0, "start_prior": start_prior}
    calibration, curves = {}, {}
    for gain, label, top in (("stiffness", "lambda_K", cfg.stiffness_max), ("damping", "lambda_B", cfg.damping_max)):
        if cfg.s_range == "pretest":
            (s_min, s_max), curves[label] = pretest_range(
                _window_scores(paths[label], drives.pretest_experts, window, start_prior),
                _window_scores(paths[label], drives.pretest, window, start_prior), label)
        else:
            s_max = float(np.median(_window_scores(paths[label], drives.heldout, window, start_prior)))
            s_min = float(np.percentile(_window_scores(paths[label], drives.pretest, window, start_prior),
                                        cfg.s_min_percentile))
        if not s_min < s_max:
            s_min = s_max - 1.0
        calibration[gain] = [s_min, s_max]
        log.info("%s: similarity range [%.1f, %.1f] -> gain [0, %g]", label, s_min, s_max, top)
        spec[gain] = {"models": [paths[label].name], "filter_window": cfg.filter_window,
                      "modulation": {"s_min": s_min, "s_max": s_max, "k_min": 0.0, "k_max": top}}
    if cfg.setpoints == "policy":
        spec["setpoints"] = {"policy": paths["lambda_theta"].name}
    else:
        spec["setpoints"] = {"steer": paths["lambda_theta_steer"].name, "pedal": paths["lambda_theta_pedal"].name}
    if curves:
        from lbg_net.training.pretest import plot_curves

        plot_curves(curves, out / "pretest.png", title="ch. 4 pretest: balanced window recognition error")
    setpoint_checks = {label: c for label, c in setpoint_checks.items() if c}
    if setpoint_checks:
        (out / "setpoints.md").write_text(format_setpoint_checks(setpoint_checks))
    record = summary | {"people": drives.people, "n_states": chosen, "n_states_reason": why, "fit_seconds": fit_s,
                        "setpoint_model": cfg.setpoint_model, "setpoint_checks": setpoint_checks,
                        "similarity_range": calibration, "config": dataclasses.asdict(cfg)}
    if curves:
        record["pretest"] = {label: c.to_dict() for label, c in curves.items()}
    (out / "training.json").write_text(json.dumps(record, indent=2, default=list))
    target = out / "inference.yaml"
    target.write_text("# written by lbg_net.training.drive; paths are relative to this file\n"
                      + yaml.safe_dump(spec, sort_keys=False))
    return target


def train_drive_models(setup: DriveSetup, out_dir: str | Path, cfg: DriveTrainingConfig = DriveTrainingConfig(),
                       window: int = 5, progress: Callable[[int, int, str], None] | None = None) -> Path:
    """Record, train, calibrate; write model files and ``inference.yaml`` into ``out_dir``.
    ``progress(done, total, note)`` after recording and after training (a progress bar)."""
    drives = collect_drives(setup, cfg)
    log.info("recorded %d clean expert demonstrations", len(drives.demos))
    if progress is not None:
        progress(1, 2, f"recorded {len(drives.demos)} demonstrations")
    spec = train_from_drives(drives, out_dir, cfg, window=window, world=setup.world.spec.name)
    if progress is not None:
        progress(2, 2, "trained")
    return spec


def training_record(spec_path: str | Path) -> dict:
    """``training.json`` beside an ``inference.yaml`` (which tracks and people trained it)."""
    path = Path(spec_path).with_name("training.json")
    try:
        return json.loads(path.read_text())
    except FileNotFoundError:
        raise ConfigError(f"{path} not found: cannot check that the test tracks were not trained on "
                          "(train with lbg_net.training.drive)", key="models") from None


def load_inference_spec(path: str | Path):
    """The :class:`~lbg_net.guidance.inference.InferenceSpec` of an ``inference.yaml``."""
    from lbg_net.bus.config import build, load_yaml
    from lbg_net.guidance.inference import InferenceSpec

    return build(InferenceSpec, load_yaml(path), file=str(path))
