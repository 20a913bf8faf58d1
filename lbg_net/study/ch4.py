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
* ``tank_arm`` (with ``passivity: none``, the thesis's renderer): the tank measured as
  its own arm: every guided mode again with the tank (``tank``), on the same tracks and
  noise (``tank_arm.txt``: tank minus no tank per metric; not in the ANOVA).
* ``thesis_comparison.md``: Table 7 beside ours, every effect the thesis states
  marked reproduced / not reproduced / reversed.
* ``damping_share.txt`` / ``.json``: the damping term's share of the guidance law's
  wheel torque per arm, Σ|B (θ̇ − θ̂̇)| / (Σ|K (θ − θ̂)| + Σ|B (θ̇ − θ̂̇)|) over the 50 Hz
  commands (before clamps and tank), beside the sizing rules' figures.
* Sizing (issue 24, :mod:`lbg_net.study.preregistration`): ``training.damping_max: rule``
  and ``training.stiffness_max: rule`` compute the VIC tops from the wheel (``sizing``);
  ``passivity: none`` renders the law as printed (the thesis has no tank); ``tank:
  device`` sizes the tank from the wheel's torque limit over ``sizing.tank_angle_rad``.
"""

from __future__ import annotations

import dataclasses
import json
import math
from typing import Literal
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from lbg_net.bus.config import existing_file
from lbg_net.control.passivity import WHEEL_TANK, Passivity, TankParams, tank_or_none
from lbg_net.control.teleop import TeleopMapping
from lbg_net.sim.world.obstacles import UltrasonicParams
from lbg_net.sim.world.robot import OdometryParams
from lbg_net.sim.world.wheel_pedal import SimWheelPedalParams
from lbg_net.errors import ConfigError
from lbg_net.study import preregistration as prereg
from lbg_net.study.preregistration import Entry
from lbg_net.guidance.inference import InferenceEngine, InferenceSpec, zero_gain
from lbg_net.guidance.wheel import WheelGuidance, WheelGuidanceConfig
from lbg_net.sim.operators.driver import DriverParams, subject
from lbg_net.sim.world.obstacles import World
from lbg_net.sim.world.tracks import TrackConfig, check_disjoint, generate_track
from lbg_net.study.ch4_recognition import RecognitionConfig, recognition_report
from lbg_net.study.ch4_thesis import thesis_comparison
from lbg_net.study.runner import StudyResult
from lbg_net.training.drive import (DriveTrainingConfig, check_pretest_cohort, collect_drives, load_inference_spec,
                                    train_from_drives, training_record)
from lbg_net.trials.drive import DriveSetup, DriveTrial, run_drive

MODES = {"NG": "none", "SG-VIC": "sg_vic", "MG-VIC": "mg_vic"}
CONTROL = "MG-VIC zero-gain"
TANK_ARM = " tank"  # label suffix of the tank arm
METRICS = ("obstacles_hit_pct", "collisions", "collided_pct", "time_s", "closeness_m", "guidance_torque_rms_nm")
#: identity and trial seed blocks of the study's people (training people use lbg_net.training.drive's)
PEOPLE, TRIALS = 50_000, 60_000


@dataclass(frozen=True)
class WheelSizing:
    """Inputs of the sizing rules that are not device constants (docs/preregistration.md).

    zeta : damping ratio of the guidance term on the wheel inertia at ``reference_lateral_m``
        and the top of both gain ranges (``training.damping_max: rule``)
    reference_lateral_m : d_ref, m, the lateral distance d sin φ the rules are sized at;
        None: the robot's radius (``tracks.robot_radius_m``: an obstacle surface that close
        to the heading line is touched by the body)
    tank_angle_rad : the angle over which a ``tank: device`` may inject the wheel's torque
        limit; None: the teleop's full-lock angle (max_angular_rad_s / steer_gain)
    """

    zeta: float = 0.7
    reference_lateral_m: float | None = None
    tank_angle_rad: float | None = None

    def __post_init__(self) -> None:
        if not (math.isfinite(self.zeta) and self.zeta > 0):
            raise ConfigError(f"must be finite and > 0 (got {self.zeta})", key="zeta")
        for name in ("reference_lateral_m", "tank_angle_rad"):
            v = getattr(self, name)
            if v is not None and not (math.isfinite(v) and v > 0):
                raise ConfigError(f"must be finite and > 0 or null (got {v})", key=name)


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
    guidance: WheelGuidanceConfig = WheelGuidanceConfig(pedal_gain_scale="rule")  # g_p pre-registered (resolve)
    skill_spread: float = 0.15                    # log-normal σ of the per-subject novice parameters
    compliance_sd: float = 0.3                    # σ of the per-subject compliance (yield > 0, resist < 0)
    negative_control: bool = False
    #: with ``passivity: none``: every guided mode again with the tank, as its own arm
    tank_arm: bool = False
    recognition: RecognitionConfig = RecognitionConfig()
    max_time_s: float = 90.0
    #: the robot's sensors: a PING))) on a pan servo (``model: oracle_fan``: the simulator's
    #: nearest-ray bearing) and dead-reckoned odometry (``model: oracle``: the true body)
    ultrasonic: UltrasonicParams = UltrasonicParams()
    odometry: OdometryParams = OdometryParams()
    #: inputs of the sizing rules (``training.damping_max: rule`` etc.; docs/preregistration.md)
    sizing: WheelSizing = WheelSizing()
    #: the wheel/pedal renderers' energy tank: ``tank`` (default, ``tank``'s size) or ``none``
    #: (the law as printed, as the thesis)
    passivity: Passivity = "tank"
    #: the tank's size: WHEEL_TANK (hand-sized, docs/passivity.md) or ``device``: each axis
    #: from its own device, strict (no refill): the wheel's torque limit over
    #: ``sizing.tank_angle_rad``, the pedal's torque limit over its travel (``pedal_tank``)
    tank: TankParams | Literal["device"] = WHEEL_TANK
    #: the pedal's own tank (None: ``tank``'s; ``tank: device`` sets it from the pedal)
    pedal_tank: TankParams | None = None

    def __post_init__(self) -> None:
        try:
            tank_or_none(self.passivity, WHEEL_TANK)
        except ValueError as exc:
            raise ConfigError(str(exc), key="passivity") from None
        if self.tank_arm and self.passivity != "none":
            raise ConfigError("the tank arm measures the tank beside the study's renderer without one: "
                              "use passivity: none", key="tank_arm")
        existing_file("world", self.world)
        existing_file("models", self.models)
        if self.subjects < 2:
            raise ValueError("subjects must be >= 2 for the statistics")
        if self.trials < 1:
            raise ValueError("trials must be >= 1")
        unknown = [m for m in self.modes if m not in MODES]
        if unknown or not self.modes:
            raise ValueError(f"modes must be some of {list(MODES)} (got {list(self.modes)})")
        if self.training.s_range == "pretest":
            people = {PEOPLE + self.seed * 1000 + s for s in range(self.subjects)}
            seeds = {trial_seed(self, t) for t in self.test_track_seeds()}
            check_pretest_cohort(self.training, {"the study's subjects/people": people,
                                                 "the study's trials/seeds": seeds}, key="training.seed")

    def tank_arms(self) -> list[str]:
        """The guided modes the tank arm repeats with the tank ([] without ``tank_arm``)."""
        return [m for m in self.modes if MODES[m] != "none"] if self.tank_arm else []

    def test_track_seeds(self) -> list[int]:
        arms = len(self.modes) + self.negative_control + len(self.tank_arms())
        per_subject = self.trials * (1 if self.paired_noise else arms)
        return list(range(self.track_seed, self.track_seed + self.subjects * per_subject))


Config = Ch4Config

#: the devices of the study (the setup's defaults: the constants the rules read)
WHEEL = SimWheelPedalParams()
MAPPING = TeleopMapping()
_WHEEL_SRC = "lbg_net/sim/world/wheel_pedal.py SimWheelPedalParams"


def sizing_entries(cfg: Ch4Config, *, file: str | None = None) -> list[Entry]:
    """The device constants the sizing rules read and every rule value (computed whether or
    not the config selects it, so a run records what the rule would give). Inputs come from
    the config and the device constants only; a missing one stops with file and key."""
    need = prereg.require_constant
    i_s = need(WHEEL.steer_inertia, file=_WHEEL_SRC, key="steer_inertia")
    tau = need(cfg.guidance.steer_torque_limit_nm, file=file, key="guidance.steer_torque_limit_nm")
    tau_dev = need(WHEEL.steer_torque_max_nm, file=_WHEEL_SRC, key="steer_torque_max_nm")
    g = need(cfg.guidance.steer_gain_scale, file=file, key="guidance.steer_gain_scale")
    d_ref = need(cfg.tracks.robot_radius_m if cfg.sizing.reference_lateral_m is None
                 else cfg.sizing.reference_lateral_m, file=file,
                 key="tracks.robot_radius_m" if cfg.sizing.reference_lateral_m is None
                 else "sizing.reference_lateral_m")
    lock_in = {"max_angular_rad_s": need(MAPPING.max_angular_rad_s, file="lbg_net/control/teleop.py TeleopMapping",
                                         key="max_angular_rad_s"),
               "steer_gain": need(MAPPING.steer_gain, file="lbg_net/control/teleop.py TeleopMapping",
                                  key="steer_gain")}
    lock = prereg.full_lock_rad(**lock_in)
    k_in = {"torque_limit_nm": tau, "reference_lateral_m": d_ref, "full_lock_rad": lock, "steer_gain_scale": g}
    k_rule = prereg.wheel_stiffness_max(**k_in)
    k_used = k_rule if cfg.training.stiffness_max == "rule" else cfg.training.stiffness_max
    b_in = {"zeta": cfg.sizing.zeta, "steer_inertia": i_s, "stiffness_max": k_used, "reference_lateral_m": d_ref,
            "steer_gain_scale": g}
    b_rule = prereg.wheel_damping_max(**b_in)
    angle = lock if cfg.sizing.tank_angle_rad is None else cfg.sizing.tank_angle_rad
    e_in = {"torque_max_nm": tau_dev, "angle_rad": angle}
    e_rule = prereg.device_tank_j(**e_in)
    pedal_in = {"torque_max_nm": need(WHEEL.pedal_torque_max_nm, file=_WHEEL_SRC, key="pedal_torque_max_nm"),
                "angle_rad": need(WHEEL.pedal_range_rad, file=_WHEEL_SRC, key="pedal_range_rad")}
    pedal_rule = prereg.device_tank_j(**pedal_in)
    b_used = b_rule if cfg.training.damping_max == "rule" else cfg.training.damping_max
    mapping_src = "lbg_net/control/teleop.py TeleopMapping"
    top_in = {"max_linear_m_s": need(MAPPING.max_linear_m_s, file=mapping_src, key="max_linear_m_s"),
              "pedal_gain": need(MAPPING.pedal_gain, file=mapping_src, key="pedal_gain")}
    top = prereg.top_speed_pedal_rad(**top_in)
    gp_in = {"torque_limit_nm": need(cfg.guidance.pedal_torque_limit_nm, file=file,
                                     key="guidance.pedal_torque_limit_nm"),
             "stiffness_max": k_used, "speed_max_m_s": top_in["max_linear_m_s"], "top_speed_pedal_rad": top}
    gp_rule = prereg.pedal_gain_scale(**gp_in)
    zeta_used = b_used / 2.0 / math.sqrt(k_used * i_s * d_ref / g)
    doc = "docs/preregistration.md"
    out = [
        Entry("device.wheel.steer_inertia", i_s, "device_constant", source=_WHEEL_SRC + " (I_s, kg·m²)"),
        Entry("device.wheel.steer_torque_max_nm", tau_dev, "device_constant", source=_WHEEL_SRC),
        Entry("device.wheel.pedal_torque_max_nm", pedal_in["torque_max_nm"], "device_constant", source=_WHEEL_SRC),
        Entry("device.wheel.pedal_range_rad", pedal_in["angle_rad"], "device_constant",
              source=_WHEEL_SRC + " (the pedal's travel)"),
        Entry("device.teleop.max_angular_rad_s", MAPPING.max_angular_rad_s, "device_constant",
              source="lbg_net/control/teleop.py TeleopMapping (DaNI's heading-rate limit)"),
        Entry("device.teleop.steer_gain", MAPPING.steer_gain, "option",
              rule="the teleop mapping's gain, the same in every arm (the rules read the angle it saturates at)",
              source="lbg_net/control/teleop.py TeleopMapping (teleop mapping gain)"),
        Entry("device.teleop.max_linear_m_s", MAPPING.max_linear_m_s, "device_constant",
              source="lbg_net/control/teleop.py TeleopMapping (DaNI's top speed)"),
        Entry("device.teleop.pedal_gain", MAPPING.pedal_gain, "option",
              rule="the teleop mapping's gain, the same in every arm (the rules read the angle it saturates at)",
              source="lbg_net/control/teleop.py TeleopMapping (teleop mapping gain)"),
        Entry("rule.top_speed_pedal_rad", top, "physical_rule", fn="top_speed_pedal_rad", inputs=top_in, source=doc,
              rule="the pedal angle at which the speed saturates: max_linear_m_s / pedal_gain"),
        Entry("rule.guidance.pedal_gain_scale", gp_rule, "physical_rule", fn="pedal_gain_scale", inputs=gp_in,
              source=doc, rule="g_p of eq. 36: at the top speed (cos φ = 1) a top-speed pedal error asks the "
                               "pedal guidance's torque limit at the K top: g_p = τ_p / (K v_max θ_top)"),
        Entry("rule.full_lock_rad", lock, "physical_rule", fn="full_lock_rad", inputs=lock_in, source=doc,
              rule="the steering angle at which the heading rate saturates: max_angular_rad_s / steer_gain"),
        Entry("rule.reference_lateral_m", d_ref, "device_constant", source=doc,
              rule="d_ref: the robot's radius (a surface that close to the heading line is hit)"
              if cfg.sizing.reference_lateral_m is None else "d_ref given by sizing.reference_lateral_m"),
        Entry("rule.training.stiffness_max", k_rule, "physical_rule", fn="wheel_stiffness_max", inputs=k_in,
              source=doc, rule="K_LbG top: at d sin φ = d_ref a full-lock set-point error asks the guidance's "
                               "torque limit: K = τ_max d_ref / (θ_lock g)"),
        Entry("rule.training.damping_max", b_rule, "physical_rule", fn="wheel_damping_max", inputs=b_in,
              source=doc, rule="B_LbG top: damping ratio ζ of the guidance term on I_s at d sin φ = d_ref and "
                               "the K top in use: B = 2 ζ sqrt(K I_s d_ref / g) (eq. 35, 37)"),
        Entry("rule.tank.max_j", e_rule, "physical_rule", fn="device_tank_j", inputs=e_in, source=doc,
              rule="device tank: the wheel's torque limit over the stated angle (full lock unless "
                   "sizing.tank_angle_rad), strict (no refill)"),
        Entry("rule.pedal_tank.max_j", pedal_rule, "physical_rule", fn="device_tank_j", inputs=pedal_in, source=doc,
              rule="device pedal tank: the pedal's torque limit over its whole travel, strict (no refill)"),
        Entry("derived.guidance_damping_ratio", zeta_used, "option", source=doc,
              rule="ζ of the B and K tops in use at d_ref: B / (2 sqrt(K I_s d_ref / g)) (a consequence, "
                   "not an input)"),
    ]
    if cfg.training.stiffness_max == "rule":
        out.append(Entry("training.stiffness_max", k_rule, "physical_rule", fn="wheel_stiffness_max",
                         inputs=k_in, source=doc, rule="training.stiffness_max: rule"))
    if cfg.training.damping_max == "rule":
        out.append(Entry("training.damping_max", b_rule, "physical_rule", fn="wheel_damping_max",
                         inputs=b_in, source=doc, rule="training.damping_max: rule"))
    if cfg.guidance.pedal_gain_scale == "rule":
        out.append(Entry("guidance.pedal_gain_scale", gp_rule, "physical_rule", fn="pedal_gain_scale", inputs=gp_in,
                         source=doc, rule="guidance.pedal_gain_scale: rule"))
    gp_used = gp_rule if cfg.guidance.pedal_gain_scale == "rule" else cfg.guidance.pedal_gain_scale
    out += ceiling_entries(cfg, k_used, b_used, gp_used, top_in["max_linear_m_s"])
    if cfg.tank == "device":
        out.append(Entry("tank", prereg.strict_tank(e_rule), "physical_rule", fn="device_tank_j", inputs=e_in,
                         source=doc, rule="tank: device"))
        out.append(Entry("pedal_tank", prereg.strict_tank(pedal_rule), "physical_rule", fn="device_tank_j",
                         inputs=pedal_in, source=doc, rule="tank: device (the pedal from its own limits)"))
    return out


def ceiling_entries(cfg: Ch4Config, k_top: float, b_top: float, pedal_gain_scale: float,
                    speed_max_m_s: float) -> list[Entry]:
    """What eq. 35-38 can ask of each axis at the K and B tops in use: the renderer's
    stiffness and damping ceilings (guidance.*_max) are safety clamps that must lie above
    them, so that no clamp decides a result (a test asserts it for the shipped studies)."""
    floor = cfg.guidance.obstacle.lateral_floor_m
    out = []
    for what, top in (("stiffness", k_top), ("damping", b_top)):
        s_in = {"gain_top": top, "steer_gain_scale": cfg.guidance.steer_gain_scale, "lateral_floor_m": floor}
        p_in = {"gain_top": top, "pedal_gain_scale": pedal_gain_scale, "speed_max_m_s": speed_max_m_s}
        out.append(Entry(f"rule.guidance.steer_{what}_ask", prereg.steer_gain_ask(**s_in), "physical_rule",
                         fn="steer_gain_ask", inputs=s_in, source="docs/preregistration.md",
                         rule=f"the largest wheel {what} eq. 35/37 asks: g top / lateral_floor; "
                              f"guidance.steer_{what}_max must not be below it"))
        out.append(Entry(f"rule.guidance.pedal_{what}_ask", prereg.pedal_gain_ask(**p_in), "physical_rule",
                         fn="pedal_gain_ask", inputs=p_in, source="docs/preregistration.md",
                         rule=f"the largest pedal {what} eq. 36/38 asks: g_p top v_max; "
                              f"guidance.pedal_{what}_max must not be below it"))
    return out


#: the runner's hook (lbg_net.study.runner.preregistration)
preregistration_entries = sizing_entries


def resolve(cfg: Ch4Config, *, file: str | None = None) -> Ch4Config:
    """``cfg`` with every ``rule`` / ``device`` replaced by the pre-registered value."""
    values = {e.key: e.value for e in sizing_entries(cfg, file=file)}
    training = dataclasses.replace(cfg.training, stiffness_max=values.get("training.stiffness_max",
                                                                          cfg.training.stiffness_max),
                                   damping_max=values.get("training.damping_max", cfg.training.damping_max))
    guidance = dataclasses.replace(cfg.guidance, pedal_gain_scale=values.get("guidance.pedal_gain_scale",
                                                                             cfg.guidance.pedal_gain_scale))
    cfg = dataclasses.replace(cfg, training=training, guidance=guidance)
    if cfg.tank != "device":
        return cfg
    return dataclasses.replace(cfg, tank=TankParams(**values["tank"]), pedal_tank=TankParams(**values["pedal_tank"]))


def preregistered_pedal_gain_scale() -> float:
    """Eq. 36's g_p as the default ch. 4 study resolves it (``rule``): what the demo's guided
    setups run (33.06 with the shipped devices)."""
    return float(resolve(Ch4Config()).guidance.pedal_gain_scale)


def preregistered_training(training: DriveTrainingConfig = DriveTrainingConfig()) -> DriveTrainingConfig:
    """``training`` with its ``rule`` gain tops resolved as the default ch. 4 study resolves them
    (its guidance limits, robot radius and damping ratio, the device constants): what
    ``lbg-net demo`` and ``lbg-net demonstrate ch4`` train with, so that no hand-set top
    remains outside a study."""
    return resolve(Ch4Config(training=training)).training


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
            "finished": tr.finished,
            # the learned gains K_LbG (N·m) and B_LbG (N·m·s) the inference gave, mean over the
            # 50 Hz commands (before ÷ d sin φ on the wheel); not in the ANOVA
            "mean_stiffness": float(np.mean(tr.data["stiffness"])) if len(tr.data["stiffness"]) else float("nan"),
            "mean_damping": float(np.mean(tr.data["damping"])) if len(tr.data["damping"]) else float("nan")}


def base_setup(cfg: Ch4Config) -> DriveSetup:
    """The drive setup: the fixed ``world``, or (random tracks) the first test track, replaced per trial."""
    if cfg.training.track == "fixed" and cfg.world is None:
        raise ConfigError("training on a fixed track needs the study's world (or track: random)",
                          key="training.track")
    world = World.load(cfg.world) if cfg.world else World(generate_track(cfg.tracks, cfg.track_seed, key="tracks"))
    if not isinstance(cfg.tank, TankParams):
        raise ConfigError("tank: device is resolved by the pre-registration (ch4.resolve)", key="tank")
    return DriveSetup(world, ultrasonic=cfg.ultrasonic, odometry=cfg.odometry, max_time_s=cfg.max_time_s,
                      passivity=cfg.passivity, tank=cfg.tank, pedal_tank=cfg.pedal_tank)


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
    cfg = resolve(cfg)
    base = base_setup(cfg)
    spec_path, record, drives = train_or_load(cfg, base, out_dir)
    _check_people_and_tracks(cfg, record)
    spec = load_inference_spec(spec_path)
    if not quiet:
        bic = Path(spec_path).with_name("bic.txt")
        print(bic.read_text() if bic.exists() else f"states (fixed): {record.get('n_states')}", flush=True)
    arms = [(label, MODES[label], spec, None) for label in cfg.modes]
    if cfg.negative_control:
        arms.append((CONTROL, "mg_vic", zero_gain(spec), None))
    arms += [(f"{label}{TANK_ARM}", MODES[label], spec, "tank") for label in cfg.tank_arms()]
    seeds = iter(cfg.test_track_seeds())
    records, shares = [], []
    for s in range(cfg.subjects):
        person = study_person(cfg, s)
        for k in range(cfg.trials):
            shared = next(seeds)
            for a, (label, mode, arm_spec, passivity) in enumerate(arms):
                track = shared if cfg.paired_noise else (shared if a == 0 else next(seeds))
                setup = trial_setup(cfg, base, track)
                if passivity is not None:
                    setup = dataclasses.replace(setup, passivity=passivity)
                seed = trial_seed(cfg, track)
                tr = drive_mode(setup, person, mode, arm_spec, cfg.guidance, seed)
                records.append(trial_record(s, label, k, tr, track_seed=None if cfg.world else track, seed=seed,
                                            compliance=round(person.compliance, 4)))
                shares.append((label, tr.damping_share()))
                if progress is not None:  # a bar instead of the line
                    progress(len(records), cfg.subjects * cfg.trials * len(arms), f"subject {s} {label}")
                elif not quiet:
                    print(f"subject {s:2d} trial {k} {label:<16} cones hit {tr.obstacles_hit}/{tr.obstacles} "
                          f"collisions {tr.collisions} time {tr.completion_time_s:6.2f} s "
                          f"closeness {tr.mean_closeness_m:.3f} m", flush=True)
    _write_extras(cfg, out_dir, spec, spec_path, base, drives, records, quiet)
    write_damping_share(cfg, out_dir, shares, quiet)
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


def tank_arm_report(records: list[dict], modes: list[str], tank: TankParams | None = None,
                    pedal_tank: TankParams | None = None) -> str:
    """Per guided mode and metric: the mean over paired trials of (with the tank − without);
    the first line names the tanks' sizes when given."""
    by = {(r["mode"], r["subject"], r["trial"]): r for r in records}
    size = lambda t: f"E(0) = E_max = {t.max_j:.4g} J, refill {t.refill_w:g} W"  # noqa: E731
    sizes = "" if tank is None else f" (wheel {size(tank)}; pedal {size(pedal_tank or tank)})"
    lines = [f"tank arm: each guided mode with the tank{sizes} minus the same mode without (passivity: none), "
             "same tracks and noise; mean over paired trials"]
    for mode in modes:
        pairs = [(by[(mode + TANK_ARM, s, k)], r) for (m, s, k), r in by.items()
                 if m == mode and (mode + TANK_ARM, s, k) in by]
        for metric in METRICS:
            d = [float(a[metric]) - float(b[metric]) for a, b in pairs]
            d = [x for x in d if math.isfinite(x)]
            mean = sum(d) / len(d) if d else float("nan")
            lines.append(f"  {mode:<8} {metric:<24} {mean:+.6g} ({len(d)} pairs)")
    return "\n".join(lines) + "\n"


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
    if cfg.tank_arm:
        text = tank_arm_report(records, cfg.tank_arms(), cfg.tank if isinstance(cfg.tank, TankParams) else None,
                               cfg.pedal_tank)
        (out_dir / "tank_arm.txt").write_text(text)
        texts.append(text)
    comparison = thesis_comparison([r for r in records if r["mode"] in cfg.modes], cfg.modes)
    (out_dir / "thesis_comparison.md").write_text(comparison)
    texts.append(comparison)
    if not quiet:
        print("\n".join(texts), flush=True)



def damping_share_report(cfg: Ch4Config, shares: list[tuple[str, float]]) -> tuple[str, dict]:
    """Per arm: the mean damping share of the guidance law's wheel torque over the trials that
    rendered any (see the module doc), with the B and K tops and the damping ratio at d_ref."""
    values = {e.key: e.value for e in sizing_entries(cfg)}
    summary: dict = {"damping_max": cfg.training.damping_max, "stiffness_max": cfg.training.stiffness_max,
                     "damping_ratio_at_d_ref": values["derived.guidance_damping_ratio"],
                     "reference_lateral_m": values["rule.reference_lateral_m"],
                     "passivity": cfg.passivity, "arms": {}}
    lines = ["damping share of the guidance law's wheel torque: sum|B(rate - rate_ref)| / "
             "(sum|K(angle - ref)| + sum|B(rate - rate_ref)|) over the 50 Hz commands",
             f"  B_LbG top {cfg.training.damping_max:.6g} N·m·s, K_LbG top {cfg.training.stiffness_max:.6g} N·m, "
             f"damping ratio at d sin φ = {values['rule.reference_lateral_m']:.3g} m: "
             f"{values['derived.guidance_damping_ratio']:.3f}"]
    for label in dict.fromkeys(label for label, _ in shares):
        xs = [x for arm, x in shares if arm == label and math.isfinite(x)]
        mean = sum(xs) / len(xs) if xs else float("nan")
        summary["arms"][label] = {"mean": mean, "trials": len(xs), "max": max(xs, default=float("nan"))}
        lines.append(f"  {label:<18} mean {mean:.4f}  max {max(xs, default=float('nan')):.4f}  "
                     f"({len(xs)} trials with guidance)")
    return "\n".join(lines) + "\n", summary


def write_damping_share(cfg: Ch4Config, out_dir: Path, shares: list[tuple[str, float]], quiet: bool) -> None:
    text, summary = damping_share_report(cfg, shares)
    (out_dir / "damping_share.txt").write_text(text)
    (out_dir / "damping_share.json").write_text(json.dumps(prereg._jsonable(summary), indent=2) + "\n")
    if not quiet:
        print(text, flush=True)
