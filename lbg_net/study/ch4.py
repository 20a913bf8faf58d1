"""Chapter 4 study: simulated novices drive the slalom with no guidance (NG),
SG-VIC and MG-VIC; collisions, completion time, average closeness to obstacles
(thesis Table 7). Repeated measures: every subject drives in every mode.

Subjects are novice operators whose skill parameters are drawn per subject
(seeded) around the novice preset. The models come from expert demonstrations
(:mod:`lbg_net.training.drive`), trained into ``out_dir/models`` unless
``models`` names an existing ``inference.yaml``.
"""

from __future__ import annotations

import dataclasses
import logging
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from lbg_net.bus.config import existing_file
from lbg_net.sim.operators.driver import preset
from lbg_net.study.runner import StudyResult
from lbg_net.guidance.wheel import WheelGuidance, WheelGuidanceConfig
from lbg_net.guidance.inference import InferenceEngine
from lbg_net.trials.drive import DriveSetup, run_drive
from lbg_net.training.drive import DriveTrainingConfig, load_inference_spec, train_drive_models

log = logging.getLogger("lbg_net.study.ch4")

MODES = {"NG": "none", "SG-VIC": "sg_vic", "MG-VIC": "mg_vic"}
METRICS = ("collisions", "collided", "time_s", "closeness_m")


@dataclass(frozen=True)
class Ch4Config:
    world: Path
    subjects: int = 12
    seed: int = 0
    models: Path | None = None                   # an inference.yaml; trained when absent
    training: DriveTrainingConfig = DriveTrainingConfig()
    guidance: WheelGuidanceConfig = WheelGuidanceConfig()
    skill_spread: float = 0.15                   # relative σ of the per-subject novice parameters
    max_time_s: float = 90.0

    def __post_init__(self) -> None:
        existing_file("world", self.world)
        existing_file("models", self.models)
        if self.subjects < 2:
            raise ValueError("subjects must be >= 2 for the statistics")


Config = Ch4Config


def subject_operator(cfg: Ch4Config, subject: int):
    rng = np.random.default_rng(cfg.seed * 7919 + subject)
    base = preset("novice", seed=cfg.seed * 1000 + subject)

    def jitter(x: float) -> float:
        return float(x * np.exp(cfg.skill_spread * rng.standard_normal()))

    return dataclasses.replace(base, reaction_delay_s=jitter(base.reaction_delay_s),
                               wander_rad=jitter(base.wander_rad), lookahead_m=jitter(base.lookahead_m),
                               hand_stiffness=jitter(base.hand_stiffness))


def run(cfg: Ch4Config, out_dir: Path, quiet: bool = False) -> StudyResult:
    setup = DriveSetup.from_world_file(cfg.world, max_time_s=cfg.max_time_s)
    spec_path = cfg.models or train_drive_models(setup, Path(out_dir) / "models", cfg.training)
    spec = load_inference_spec(spec_path)
    records = []
    for subject in range(cfg.subjects):
        op = subject_operator(cfg, subject)
        for label, mode in MODES.items():
            engine = InferenceEngine(spec) if mode != "none" else None
            law = WheelGuidance(dataclasses.replace(cfg.guidance, mode=mode)) if mode != "none" else None
            tr = run_drive(setup, op, engine=engine, guidance=law, seed=cfg.seed * 1000 + subject)
            rec = {"subject": subject, "mode": label, "collisions": tr.collisions,
                   "collided": float(tr.collisions > 0), "time_s": tr.completion_time_s,
                   "closeness_m": tr.mean_closeness_m, "finished": tr.finished}
            records.append(rec)
            if not quiet:
                print(f"subject {subject:2d} {label:<7} collisions {tr.collisions} time {tr.completion_time_s:6.2f} s "
                      f"closeness {tr.mean_closeness_m:.3f} m", flush=True)
    return StudyResult(records, METRICS, modes=tuple(MODES), design="repeated", posthoc="bonferroni",
                       title="Chapter 4 (simulated): NG vs SG-VIC vs MG-VIC")
