"""Chapter 4 study: simulated novices drive random slalom tracks with no guidance (NG),
SG-VIC and MG-VIC; collisions, completion time, average closeness to obstacles
(thesis Table 7), repeated-measures ANOVA and Bonferroni pairs (every subject
drives every mode).

* People: ``subjects`` novices, each with its own parameters drawn around the
  novice preset (:func:`lbg_net.sim.operators.driver.subject`); the experts who
  trained the models and the pretest novices who calibrated them are other people.
* Tracks: every subject drives ``trials`` random tracks per mode (thesis: "a
  random track"), seeds from ``track_seed``; they must not be training tracks
  (checked). ``world`` replaces them by one fixed world (an option).
* Common random numbers (``paired_noise``, default on): in every mode a subject's
  trial k uses the same track and the same noise streams, so mode differences are
  the guidance's, not the draw's. Off: each mode gets its own track and noise.
* Models: trained (thesis form, :mod:`lbg_net.training.drive`) into
  ``out_dir/models`` unless ``models`` names an ``inference.yaml`` (its
  ``training.json`` is read to check the tracks).
* Recognition (thesis: 85.2 %): expert vs novice, window by window (n = the
  inference window) through the run-time :class:`StreamingScorer` with the
  inference spec's start prior, leave-one-subject-out over the training people
  (``recognition.txt``).
* ``negative_control``: an extra arm, MG-VIC with both gain ranges set to zero;
  it must equal NG (``negative_control.txt``; not in the ANOVA).
* ``thesis_comparison.md``: Table 7 beside ours, every effect the thesis states
  marked reproduced / not reproduced / reversed.
"""

from __future__ import annotations

import dataclasses
import json
import math
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

from lbg_net.bus.config import existing_file
from lbg_net.sim.world.obstacles import UltrasonicParams
from lbg_net.sim.world.robot import OdometryParams
from lbg_net.errors import ConfigError
from lbg_net.guidance.inference import InferenceEngine, InferenceSpec
from lbg_net.guidance.wheel import WheelGuidance, WheelGuidanceConfig
from lbg_net.sim.operators.driver import DriverParams, subject
from lbg_net.sim.world.obstacles import World
from lbg_net.sim.world.tracks import TrackConfig, check_disjoint, generate_track
from lbg_net.study.ch4_recognition import RecognitionConfig, recognition_report
from lbg_net.study.ch4_thesis import thesis_comparison
from lbg_net.study.runner import StudyResult
from lbg_net.training.drive import (DriveTrainingConfig, collect_drives, load_inference_spec, train_from_drives,
                                    training_record)
from lbg_net.trials.drive import DriveSetup, DriveTrial, run_drive

MODES = {"NG": "none", "SG-VIC": "sg_vic", "MG-VIC": "mg_vic"}
CONTROL = "MG-VIC zero-gain"
METRICS = ("obstacles_hit_pct", "collisions", "collided_pct", "time_s", "closeness_m", "guidance_torque_rms_nm")
#: identity and trial seed blocks of the study's people (training people use lbg_net.training.drive's)
PEOPLE, TRIALS = 50_000, 60_000


@dataclass(frozen=True)
class Ch4Config:
    subjects: int = 20
    trials: int = 2                               # random tracks per subject and mode
    modes: tuple[str, ...] = tuple(MODES)
    seed: int = 0
    tracks: TrackConfig = TrackConfig()           # test tracks (and, with other seeds, training tracks)
    track_seed: int = 0                           # first test track seed
    world: Path | None = None                     # a fixed test world instead of random tracks
    paired_noise: bool = True
    models: Path | None = None                    # an inference.yaml; trained when absent
    training: DriveTrainingConfig = DriveTrainingConfig()
    guidance: WheelGuidanceConfig = WheelGuidanceConfig(pedal_gain_scale=10.0)
    skill_spread: float = 0.15                    # log-normal σ of the per-subject novice parameters
    compliance_sd: float = 0.3                    # σ of the per-subject compliance (yield > 0, resist < 0)
    negative_control: bool = False
    recognition: RecognitionConfig = RecognitionConfig()
    max_time_s: float = 90.0
    #: the robot's sensors: a PING))) on a pan servo (``model: oracle_fan``: the simulator's
    #: nearest-ray bearing) and dead-reckoned odometry (``model: oracle``: the true body)
    ultrasonic: UltrasonicParams = UltrasonicParams()
    odometry: OdometryParams = OdometryParams()

    def __post_init__(self) -> None:
        existing_file("world", self.world)
        existing_file("models", self.models)
        if self.subjects < 2:
            raise ValueError("subjects must be >= 2 for the statistics")
        if self.trials < 1:
            raise ValueError("trials must be >= 1")
        unknown = [m for m in self.modes if m not in MODES]
        if unknown or not self.modes:
            raise ValueError(f"modes must be some of {list(MODES)} (got {list(self.modes)})")

    def test_track_seeds(self) -> list[int]:
        per_subject = self.trials * (1 if self.paired_noise else len(self.modes) + self.negative_control)
        return list(range(self.track_seed, self.track_seed + self.subjects * per_subject))


Config = Ch4Config


def zero_gain(spec: InferenceSpec) -> InferenceSpec:
    """The same models and set-points with both gain ranges [0, 0]: guidance that renders nothing."""
    def zero(g):
        return None if g is None else dataclasses.replace(
            g, modulation=dataclasses.replace(g.modulation, k_min=0.0, k_max=0.0))
    return dataclasses.replace(spec, stiffness=zero(spec.stiffness), damping=zero(spec.damping))


def drive_mode(setup: DriveSetup, person, mode: str, spec: InferenceSpec | None, guidance: WheelGuidanceConfig,
               seed: int) -> DriveTrial:
    """One drive of ``person`` in guidance ``mode`` (``none``, ``sg_vic``, ``mg_vic``)."""
    if mode == "none":
        return run_drive(setup, dataclasses.replace(person, seed=seed), seed=seed)
    return run_drive(setup, dataclasses.replace(person, seed=seed), engine=InferenceEngine(spec),
                     guidance=WheelGuidance(dataclasses.replace(guidance, mode=mode)), seed=seed)


def trial_record(subject_id: int, mode: str, trial: int, tr: DriveTrial, **extra) -> dict:
    return {"subject": subject_id, "mode": mode, "trial": trial, **extra,
            "obstacles_hit_pct": tr.obstacles_hit_pct, "collisions": tr.collisions,
            "collided_pct": 100.0 * (tr.collisions > 0), "time_s": tr.completion_time_s,
            "closeness_m": tr.mean_closeness_m, "guidance_torque_rms_nm": tr.guidance_torque_rms_nm(),
            "finished": tr.finished}


def base_setup(cfg: Ch4Config) -> DriveSetup:
    """The drive setup: the fixed ``world``, or (random tracks) the first test track, replaced per trial."""
    if cfg.training.track == "fixed" and cfg.world is None:
        raise ConfigError("training on a fixed track needs the study's world (or track: random)",
                          key="training.track")
    world = World.load(cfg.world) if cfg.world else World(generate_track(cfg.tracks, cfg.track_seed, key="tracks"))
    return DriveSetup(world, ultrasonic=cfg.ultrasonic, odometry=cfg.odometry, max_time_s=cfg.max_time_s)


def training_config(cfg: Ch4Config) -> DriveTrainingConfig:
    """The study's training: its own config with the study's track generator (other seeds)."""
    return dataclasses.replace(cfg.training, tracks=cfg.tracks)


def study_person(cfg: Ch4Config, s: int) -> DriverParams:
    """Subject ``s`` of the study (0-based): a novice drawn from the study's seed."""
    return subject("novice", PEOPLE + cfg.seed * 1000 + s, cfg.skill_spread, cfg.compliance_sd)


def trial_setup(cfg: Ch4Config, base: DriveSetup, track: int) -> DriveSetup:
    """The drive setup of a trial on random track ``track`` (the fixed ``world`` if set)."""
    return base if cfg.world else base.on(generate_track(cfg.tracks, track, key="tracks"))


def trial_seed(cfg: Ch4Config, track: int) -> int:
    """The noise seed of a trial on ``track`` (with paired noise, shared by every mode)."""
    return TRIALS + cfg.seed * 100_000 + track


def train_or_load(cfg: Ch4Config, setup: DriveSetup, out_dir: Path):
    """(inference spec path, training record, training drives or None)."""
    if cfg.models is not None:
        return cfg.models, training_record(cfg.models), None
    drives = collect_drives(setup, training_config(cfg))
    spec_path = train_from_drives(drives, out_dir / "models", training_config(cfg), world=setup.world.spec.name)
    return spec_path, training_record(spec_path), drives


def _check_people_and_tracks(cfg: Ch4Config, record: dict) -> None:
    if cfg.world is None:
        check_disjoint(record.get("track_seeds", []), cfg.test_track_seeds(), key="track_seed")
    people = [i for ids in record.get("people", {}).values() for i in ids]
    check_disjoint(people, [PEOPLE + cfg.seed * 1000 + s for s in range(cfg.subjects)], key="seed")


def run(cfg: Ch4Config, out_dir: Path, quiet: bool = False,
        progress: Callable[[int, int, str], None] | None = None) -> StudyResult:
    """``progress(done, total, note)`` after each trial (a command's progress bar)."""
    out_dir = Path(out_dir)
    base = base_setup(cfg)
    spec_path, record, drives = train_or_load(cfg, base, out_dir)
    _check_people_and_tracks(cfg, record)
    spec = load_inference_spec(spec_path)
    if not quiet:
        bic = Path(spec_path).with_name("bic.txt")
        print(bic.read_text() if bic.exists() else f"states (fixed): {record.get('n_states')}", flush=True)
    arms = [(label, MODES[label], spec) for label in cfg.modes]
    if cfg.negative_control:
        arms.append((CONTROL, "mg_vic", zero_gain(spec)))
    seeds = iter(cfg.test_track_seeds())
    records = []
    for s in range(cfg.subjects):
        person = study_person(cfg, s)
        for k in range(cfg.trials):
            shared = next(seeds)
            for a, (label, mode, arm_spec) in enumerate(arms):
                track = shared if cfg.paired_noise else (shared if a == 0 else next(seeds))
                setup = trial_setup(cfg, base, track)
                seed = trial_seed(cfg, track)
                tr = drive_mode(setup, person, mode, arm_spec, cfg.guidance, seed)
                records.append(trial_record(s, label, k, tr, track_seed=None if cfg.world else track, seed=seed,
                                            compliance=round(person.compliance, 4)))
                if progress is not None:  # a bar instead of the line
                    progress(len(records), cfg.subjects * cfg.trials * len(arms), f"subject {s} {label}")
                elif not quiet:
                    print(f"subject {s:2d} trial {k} {label:<16} cones hit {tr.obstacles_hit}/{tr.obstacles} "
                          f"collisions {tr.collisions} time {tr.completion_time_s:6.2f} s "
                          f"closeness {tr.mean_closeness_m:.3f} m", flush=True)
    _write_extras(cfg, out_dir, spec, spec_path, base, drives, records, quiet)
    return StudyResult(records, METRICS, modes=tuple(cfg.modes), design="repeated", posthoc="bonferroni",
                       title="Chapter 4 (simulated): NG vs SG-VIC vs MG-VIC on random tracks")


def negative_control_report(records: list[dict]) -> tuple[str, float]:
    """Largest |zero-gain − NG| per metric over paired trials, and the largest overall."""
    ng = {(r["subject"], r["trial"]): r for r in records if r["mode"] == "NG"}
    worst: dict[str, float] = {}
    for r in records:
        ref = ng.get((r["subject"], r["trial"])) if r["mode"] == CONTROL else None
        if ref is None:
            continue
        for m in METRICS:
            a, b = float(r[m]), float(ref[m])
            d = 0.0 if (math.isnan(a) and math.isnan(b)) else abs(a - b)
            worst[m] = max(worst.get(m, 0.0), d)
    lines = [f"negative control: {CONTROL} (MG-VIC, gain ranges [0, 0]) vs NG on the same tracks and noise",
             *(f"  {m:<24} max |difference| = {v:.6g}" for m, v in worst.items())]
    return "\n".join(lines) + "\n", max(worst.values(), default=float("nan"))


def _write_extras(cfg, out_dir, spec, spec_path, base, drives, records, quiet) -> None:
    texts = []
    if cfg.recognition.enabled:
        if drives is None:  # pretrained models: the same (seeded) training drives again
            drives = collect_drives(base, training_config(cfg))
        text, summary = recognition_report(drives, spec, spec_path, cfg.recognition, training_config(cfg))
        (out_dir / "recognition.txt").write_text(text)
        (out_dir / "recognition.json").write_text(json.dumps(summary, indent=2) + "\n")
        texts.append(text)
    if cfg.negative_control:
        text, _ = negative_control_report(records)
        (out_dir / "negative_control.txt").write_text(text)
        texts.append(text)
    comparison = thesis_comparison([r for r in records if r["mode"] in cfg.modes], cfg.modes)
    (out_dir / "thesis_comparison.md").write_text(comparison)
    texts.append(comparison)
    if not quiet:
        print("\n".join(texts), flush=True)

