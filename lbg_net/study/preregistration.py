"""Pre-registration of a study's numbers (issue 24): every value of a study config, where
it comes from, and the rules that compute the ones the thesis does not give.

A study's numbers come from a few sources only (``docs/preregistration.md``):

* ``thesis``: quoted from the thesis (equation or section);
* ``device_constant``: a constant of the device or robot (the simulated wheel's inertia,
  its torque limit, the robot's radius, the Phantom's stable stiffness);
* ``physical_rule``: computed here by a named rule from named inputs (a damping ratio
  on a device inertia, the energy a device may inject at its torque limit);
* ``pretest_cohort``: fixed at run time from the pretest cohort (people disjoint from the
  study's subjects, asserted by the study) by a stated rule, e.g. S_min = the 50th
  percentile of the pretest novices' window scores;
* ``option``: a named option or modelling assumption with its source (a docs page),
  among them the values set by hand (the ones tuned after a run say so);
* ``design``: the size and seeds of the simulated study (how many people, which seeds).

:func:`entries` walks a study's typed config (every leaf, dotted key) and classifies
each by its study's table (:data:`TABLES`, first matching pattern wins); the rule values
are computed by the study module's ``preregistration_entries(config, file=...)`` (ch4:
the VIC tops and the tank; ch2/ch3: :func:`stylus_entries`) from the config and the
device constants only -- nothing here takes a record, a subject or an outcome. ``lbg-net experiment --out``
writes ``preregistration.json`` (:func:`write`) before the study's first trial; the
manifest carries its SHA-256; a second run into the same folder whose values or inputs
differ stops (:func:`check_unchanged`) naming the file and the key.
"""

from __future__ import annotations

import dataclasses
import fnmatch
import hashlib
import json
import math
import os
import tempfile
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Literal

from lbg_net.errors import ConfigError

FILE = "preregistration.json"
SCHEMA = "lbg.preregistration/1"
Kind = Literal["thesis", "device_constant", "physical_rule", "pretest_cohort", "option", "design"]
KINDS: tuple[str, ...] = ("thesis", "device_constant", "physical_rule", "pretest_cohort", "option", "design")
#: kinds whose value is computed by a rule in :data:`RULES` from the entry's inputs
COMPUTED = ("physical_rule",)


@dataclass(frozen=True)
class Entry:
    """One pre-registered value: ``key`` (dotted config key, or ``device.*`` for a device
    constant a rule reads), its ``value``, its ``kind``, the ``rule`` in words, the rule
    function's name in :data:`RULES` (``fn``, computed kinds only), its ``inputs`` (name ->
    value) and its ``source`` (thesis equation or section, device file, docs page)."""

    key: str
    value: Any
    kind: Kind
    rule: str = ""
    source: str = ""
    fn: str = ""
    inputs: Mapping[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        if self.kind not in KINDS:
            raise ValueError(f"{self.key}: unknown kind {self.kind!r} (known: {', '.join(KINDS)})")
        if self.kind in COMPUTED and self.fn not in RULES:
            raise ValueError(f"{self.key}: a {self.kind} needs a rule function of RULES (got {self.fn!r})")

    def as_json(self) -> dict:
        return {"key": self.key, "value": _jsonable(self.value), "kind": self.kind, "rule": self.rule,
                "source": self.source, "fn": self.fn, "inputs": {k: _jsonable(v) for k, v in self.inputs.items()}}


# --------------------------------------------------------------------------- the rules
def wheel_damping_max(zeta: float, steer_inertia: float, stiffness_max: float, reference_lateral_m: float,
                      steer_gain_scale: float = 1.0) -> float:
    """B_LbG top (N·m·s) from a damping ratio on the wheel (eq. 35, 37).

    Eq. 35/37 render K_LbG and B_LbG on the wheel divided by the lateral distance d sin φ
    (times the study's ``steer_gain_scale`` g): K_w = g K/(d sin φ) (N·m/rad) and
    B_w = g B/(d sin φ) (N·m·s/rad). At d sin φ = d_ref and the top of both ranges, the
    guidance term alone on the wheel inertia I_s has damping ratio ζ when
    B_w = 2 ζ √(K_w I_s), i.e. B = 2 ζ √(K I_s d_ref / g)."""
    return 2.0 * zeta * math.sqrt(stiffness_max * steer_inertia * reference_lateral_m / steer_gain_scale)


def wheel_stiffness_max(torque_limit_nm: float, reference_lateral_m: float, full_lock_rad: float,
                        steer_gain_scale: float = 1.0) -> float:
    """K_LbG top (N·m) from the wheel's guidance torque limit (eq. 35): at d sin φ = d_ref a
    set-point error of the teleop's full-lock angle (the steering angle of the largest
    heading rate) asks exactly the torque limit: g K/d_ref · θ_lock = τ_max."""
    return torque_limit_nm * reference_lateral_m / (full_lock_rad * steer_gain_scale)


def full_lock_rad(max_angular_rad_s: float, steer_gain: float) -> float:
    """The teleop mapping's full-lock steering angle (rad): ω saturates at θ = ω_max / gain."""
    return max_angular_rad_s / steer_gain


def top_speed_pedal_rad(max_linear_m_s: float, pedal_gain: float) -> float:
    """The teleop mapping's top-speed pedal angle (rad): v saturates at θ_p = v_max / gain."""
    return max_linear_m_s / pedal_gain


def pedal_gain_scale(torque_limit_nm: float, stiffness_max: float, speed_max_m_s: float,
                     top_speed_pedal_rad: float) -> float:
    """g_p of eq. 36 (f_p = −g_p K ‖v‖ cos φ (θ_p − θ̂_p)): at the robot's top speed with the
    obstacle dead ahead (cos φ = 1) a pedal set-point error of the top-speed angle asks
    exactly the pedal guidance's torque limit at the K top: g_p K v_max θ_top = τ_p (the
    pedal's counterpart of :func:`wheel_stiffness_max`)."""
    return torque_limit_nm / (stiffness_max * speed_max_m_s * top_speed_pedal_rad)


def device_tank_j(torque_max_nm: float, angle_rad: float) -> float:
    """E_max (J) of a device-sized tank: the energy the device may inject at its torque
    limit over the stated angle (or force limit over a stated stroke)."""
    return torque_max_nm * angle_rad


def stylus_damping_max(zeta: float, mass_kg: float, stiffness_max_n_m: float, damping_limit_ns_m: float) -> float:
    """B top (N·s/m) of the stylus guidance: damping ratio ζ on the stylus's apparent mass
    at the largest stiffness used, B = 2 ζ √(K_max m), capped by the driver's damping
    limit (the stable range of the device)."""
    return min(2.0 * zeta * math.sqrt(stiffness_max_n_m * mass_kg), damping_limit_ns_m)


def stylus_tank_j(force_peak_n: float, stiffness_max_n_m: float) -> float:
    """E_max (J) of a device-sized stylus tank: the device's peak force over the stroke at
    which the top guidance stiffness asks it (x = F/K): E = F · F/K, the stylus analogue
    of the wheel's torque limit over the full-lock error that asks it."""
    return force_peak_n * force_peak_n / stiffness_max_n_m


def strict_tank(energy_j: float) -> dict[str, float]:
    """A device-sized tank's sizes as recorded: full at its rule's energy, no refill."""
    return {"initial_j": energy_j, "max_j": energy_j, "refill_fraction": 1.0, "refill_w": 0.0}


RULES: dict[str, Callable[..., float]] = {
    "wheel_damping_max": wheel_damping_max,
    "wheel_stiffness_max": wheel_stiffness_max,
    "full_lock_rad": full_lock_rad,
    "top_speed_pedal_rad": top_speed_pedal_rad,
    "pedal_gain_scale": pedal_gain_scale,
    "device_tank_j": device_tank_j,
    "stylus_damping_max": stylus_damping_max,
    "stylus_tank_j": stylus_tank_j,
}


def recompute(entry: Entry) -> float:
    """The rule of a computed ``entry`` evaluated again on its recorded inputs."""
    return RULES[entry.fn](**entry.inputs)


def require_constant(value: Any, *, file: str | None, key: str) -> float:
    """A rule's input: a finite number > 0, or a ConfigError naming the file and key
    (a rule with a missing device constant stops the run)."""
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value) or value <= 0:
        raise ConfigError(f"a pre-registration rule needs this constant as a finite number > 0 (got {value!r})",
                          file=file, key=key)
    return float(value)


# --------------------------------------------------------------------------- classification
THESIS = "thesis"
#: (pattern over the dotted key, kind, source); first match wins. The thesis rows cite the
#: equation or section; the others name the option's docs page or the device file.
TABLES: dict[str, tuple[tuple[str, str, str], ...]] = {
    "ch2": (
        ("passivity", "option", "the thesis has no tank ('none'); 'tank': STYLUS_TANK, sized by hand after "
                                "results (docs/passivity.md)"),
        ("tank", "option", "STYLUS_TANK, sized by hand after results (docs/passivity.md), or 'device' (rule)"),
        ("tank.*", "option", "STYLUS_TANK, sized by hand after results (docs/passivity.md)"),
        ("constant_stiffness", THESIS, "ch. 2 CS-HG: K = 118 N/m, best of 44, 118, 166, 222 (EQUATIONS.md)"),
        ("damping", THESIS, "eq. 9/16: f = -K_V (x - x_d), a spring only"),
        ("modes", THESIS, "ch. 2.5: NHG, CS-HG, HMM-HG, HCRF-HG"),
        ("tasks", THESIS, "ch. 2.5.3: square (Low) and peg (Medium) tasks"),
        ("subjects", "design", "ch. 2.5: 18 subjects in the thesis; fewer in the CI-sized configs"),
        ("trials", "design", "trials per subject, task and mode"),
        ("seed", "design", "identity and noise seeds of the simulated people (any value; recorded)"),
        ("training.seed", "design", "seeds of the training people (disjoint from the study's, asserted)"),
        ("training.n_states", THESIS, "ch. 2: HMM 15 states"),
        ("training.n_mix", THESIS, "ch. 2: 2 mixtures"),
        ("training.hcrf_hidden", THESIS, "ch. 2: HCRF 15 hidden states"),
        ("training.hcrf_gestures", THESIS, "ch. 2: HCRF over 6 gestures"),
        ("training.hmm_gestures", THESIS, "ch. 2: the square task's 4 gestures"),
        ("training.window", THESIS, "eq. 7: O = the last n = 5 observations"),
        ("training.filter_window", THESIS, "ch. 2, 3: 3-point moving average of the gain"),
        ("training.k_min", THESIS, "eq. 10: K in [0, 222] N/m"),
        ("training.k_max", THESIS, "eq. 10: K in [0, 222] N/m; Phantom stable below 1015 N/m"),
        ("training.thesis_s_min", THESIS, "eq. 10: GS in [-400, 0]"),
        ("training.thesis_s_max", THESIS, "eq. 10: GS in [-400, 0]"),
        ("training.calibration", "option", "docs/chapter2.md: 'thesis' uses the printed GS range; 'pretest' the "
                                           "thesis's recipe (GS_min = the balanced window-recognition-error "
                                           "threshold of the pretest cohort, lbg_net/training/pretest.py)"),
        ("training.s_min_percentile", "pretest_cohort",
         "docs/chapter2.md: with calibration 'percentile', GS_min = this percentile of the pretest novices' scores"),
        ("training.pretest_experts", "pretest_cohort",
         "docs/chapter2.md: the pretest cohort's experts (calibration 'pretest'; other people, asserted)"),
        ("training.pretest_novices", "pretest_cohort", "docs/chapter2.md: the pretest cohort's size (other people)"),
        ("training.heldout_users", "pretest_cohort", "docs/chapter2.md: held-out experts calibrating GS_max"),
        ("training.target_gain", THESIS, "ch. 2 CS-HG's 118 N/m: the HCRF range's target (docs/chapter2.md)"),
        ("training.*", "option", "docs/chapter2.md, docs/models.md: training size and fitting options"),
        ("*", "option", "docs/chapter2.md: simulated operator and task options"),
    ),
    "ch3": (
        ("expert_hidden", THESIS, "ch. 3: expert HCRF 9 hidden states"),
        ("resident_hidden", THESIS, "ch. 3: resident HCRF 12 hidden states"),
        ("window", THESIS, "eq. 15: the last n = 5 observations"),
        ("smoothing", THESIS, "ch. 3: 3-point moving average of the gain"),
        ("ms_min", THESIS, "eq. 17: MS in [-2500, 0]"),
        ("ms_max", THESIS, "eq. 17: MS in [-2500, 0]"),
        ("k_min", THESIS, "eq. 17: K in [0, 250] N/m"),
        ("k_max", THESIS, "eq. 17: K in [0, 250] N/m"),
        ("sigma2", "option", "eq. 13's sigma^2 (the thesis gives no value): docs/chapter3.md"),
        ("ms_calibration_percentile", "pretest_cohort",
         "docs/chapter3.md: the 'calibrated' MS_min = this percentile of the R-NG residents' scores"),
        ("ms_range", "option", "docs/chapter3.md: 'thesis' the printed range; 'pretest' the thesis's recipe "
                               "(MS_min = the balanced window-recognition-error threshold of the pretest cohort)"),
        ("pretest_experts", "pretest_cohort", "docs/chapter3.md: the pretest cohort's experts (ms_range 'pretest')"),
        ("pretest_residents", "pretest_cohort", "docs/chapter3.md: the pretest cohort's residents (ms_range 'pretest')"),
        ("pretest_seed", "design", "the pretest cohort's entropy (disjoint from every arm, asserted)"),
        ("experts", "design", "ch. 3: 5 experts"),
        ("residents_lbg", "design", "ch. 3: 7 residents with LbG"),
        ("residents_ng", "design", "ch. 3: 7 residents without guidance"),
        ("trials", "design", "trials per person"),
        ("seed", "design", "identity and noise seeds (any value; recorded)"),
        ("*", "option", "docs/chapter3.md, docs/drilling.md: task, material and model options"),
    ),
    "ch4": (
        ("modes", THESIS, "ch. 4 Table 7: NG, SG-VIC, MG-VIC"),
        ("training.n_mix", THESIS, "ch. 4.3.1: 2 mixtures"),
        ("training.bic_*", THESIS, "ch. 4.3.1: states by BIC (the grid and its extension: docs/chapter4.md)"),
        ("training.n_states", THESIS, "ch. 4.3.1: states by BIC (None)"),
        ("training.filter_window", THESIS, "ch. 4: 5-point moving average of the gains"),
        ("training.setpoints", THESIS, "eq. 19-22: lambda_theta_s, lambda_theta_p over (theta, theta_dot)"),
        ("training.setpoint_model", THESIS, "ch. 4.3.1: HMM-GMR trained with SEDS"),
        ("training.gmr_weights", THESIS, "eq. 20: h_i the normalised forward variable"),
        ("training.s_min_percentile", "pretest_cohort",
         "S_min = this percentile of the pretest novices' window scores (training.calibration_runs "
         "novices, other people: docs/chapter4.md)"),
        ("training.calibration_runs", "pretest_cohort",
         "the pretest cohort: novices for S_min, held-out expert runs for S_max (median), disjoint people; "
         "with s_range 'pretest' also as many experts who gave no demonstration"),
        ("training.s_range", "option", "docs/chapter4.md: 'percentile'; 'pretest' the thesis's recipe (S_min = "
                                       "the balanced window-recognition-error threshold of the pretest cohort)"),
        ("training.stiffness_max", "option", "K_LbG top, set by hand (rule: training.stiffness_max: rule)"),
        ("training.damping_max", "option",
         "B_LbG top, set by hand and cut 0.05 -> 0.01 after seeing results (rule: training.damping_max: rule)"),
        ("training.seed", "design", "identity seeds of the training people (disjoint from the study's, asserted)"),
        ("training.track_seed", "design", "first training track (disjoint from the test tracks, asserted)"),
        ("training.tracks.*", "option", "the study's track generator (replaced by tracks.*)"),
        ("training.*", "option", "docs/chapter4.md: training size and EM options"),
        ("subjects", "design", "ch. 4: the thesis's subject count; fewer in the CI-sized configs"),
        ("trials", "design", "thesis: 'a random track' per mode; tracks per subject and mode"),
        ("seed", "design", "identity and noise seeds of the study's people (any value; recorded)"),
        ("track_seed", "design", "first test track"),
        ("tracks.robot_radius_m", "device_constant", "DaNI robot's body radius (lbg_net/sim/world/tracks.py)"),
        ("tracks.*", "option", "docs/chapter4.md: random slalom generator (thesis: 'a random track')"),
        ("guidance.mode", "design", "set per arm by the study"),
        ("guidance.steer.*", "design", "constant mode only; unused by NG/SG-VIC/MG-VIC"),
        ("guidance.pedal.*", "design", "constant mode only; unused by NG/SG-VIC/MG-VIC"),
        ("guidance.steer_torque_limit_nm", "device_constant",
         "the guidance's wheel torque ceiling, below the wheel's 3 N·m (lbg_net/guidance/wheel.py)"),
        ("guidance.pedal_gain_scale", "option", "a number given by hand (rule: guidance.pedal_gain_scale: rule)"),
        ("guidance.pedal_torque_limit_nm", "device_constant",
         "the guidance's pedal torque ceiling, below the pedal's 2 N·m (lbg_net/guidance/wheel.py)"),
        ("guidance.*", "option", "docs/chapter4.md: gain scales, clamps and the obstacle floor of eq. 35-38"),
        ("odometry.*", "option", "docs/chapter4.md, Sensors: dead-reckoned wheel odometry and its error "
                                 "model (rolling-radius error, slip: assumptions)"),
        ("ultrasonic.*", "device_constant", "PING))) datasheet and pan servo (docs/chapter4.md, Sensors)"),
        ("sizing.zeta", "option", "the damping ratio the VIC tops are sized for (a well-damped second-order "
                                  "response, zeta = 0.7; docs/preregistration.md)"),
        ("sizing.reference_lateral_m", "device_constant",
         "null: d_ref = tracks.robot_radius_m (docs/preregistration.md)"),
        ("sizing.tank_angle_rad", "device_constant",
         "null: the teleop's full-lock angle (rule.full_lock_rad; docs/preregistration.md)"),
        ("passivity", "option", "the thesis has no tank ('none'); 'tank' the project's default (docs/passivity.md)"),
        ("tank_arm", "option", "the tank measured as its own arm beside passivity: none (docs/preregistration.md)"),
        ("tank", "option", "WHEEL_TANK, sized by hand after results (docs/passivity.md), or 'device' (rule)"),
        ("tank.*", "option", "WHEEL_TANK, sized by hand after results (docs/passivity.md)"),
        ("pedal_tank", "option", "null: the pedal shares tank's size; tank: device sizes it from the pedal "
                                 "(rule.pedal_tank.max_j)"),
        ("pedal_tank.*", "option", "a pedal tank given by hand"),
        ("*", "option", "docs/chapter4.md: simulated people and world options"),
    ),
}


def flatten(config: Any) -> dict[str, Any]:
    """Every leaf of a config dataclass (or of a mapping, e.g. a protocol condition's
    ``params``) by dotted key (empty dataclasses/mappings and None are leaves)."""
    out: dict[str, Any] = {}

    def walk(value: Any, where: str) -> None:
        if dataclasses.is_dataclass(value) and not isinstance(value, type):
            for f in dataclasses.fields(value):
                walk(getattr(value, f.name), f"{where}.{f.name}" if where else f.name)
        elif isinstance(value, Mapping) and value:
            for key, item in value.items():
                walk(item, f"{where}.{key}" if where else str(key))
        else:
            out[where] = value

    walk(config, "")
    return out


def classify(study: str, key: str) -> tuple[str, str] | None:
    """(kind, source) of ``key`` in ``study``'s table; None when no row matches."""
    for pattern, kind, source in TABLES.get(study, ()):
        if fnmatch.fnmatchcase(key, pattern):
            return kind, source
    return None


def entries(study: str, config: Any, *, file: str | None = None, rules: Sequence[Entry] = ()) -> list[Entry]:
    """Every value of ``config`` with its kind and source, then ``rules``: the device
    constants and rule values of the study (its module's ``preregistration_entries``; a
    rule entry whose key is a config key replaces that key's entry). Unclassified keys get
    kind ``option`` with source ``unclassified`` (a test asserts none remain in the shipped
    studies)."""
    by_key = {e.key: e for e in rules}
    out = []
    for key, value in flatten(config).items():
        if key in by_key:
            out.append(by_key.pop(key))
            continue
        kind, source = classify(study, key) or ("option", "unclassified")
        out.append(Entry(key, value, kind, source=source))  # type: ignore[arg-type]
    return out + list(by_key.values())


def stylus_entries(tank: str | None = None, *, with_tank: bool = False) -> list[Entry]:
    """The Phantom's constants, the stylus damping rule (its value for reference: the
    thesis's stylus guidance is a spring, eq. 9/16, so the ch. 2/3 studies render none) and,
    ``with_tank`` (a study with a tank option: ch. 2), the device tank rule (the study's
    ``tank`` entry too when ``tank == "device"``)."""
    from lbg_net.control.passivity import STYLUS_TANK
    from lbg_net.sim.world.stylus import SimStylusParams

    p = SimStylusParams()
    src = "lbg_net/sim/world/stylus.py SimStylusParams"
    inputs = {"zeta": 0.7, "mass_kg": p.mass_kg[0], "stiffness_max_n_m": p.stiffness_max_n_m,
              "damping_limit_ns_m": p.damping_max_ns_m}
    tank_in = {"force_peak_n": p.force_peak_n, "stiffness_max_n_m": p.stiffness_max_n_m}
    return [
        Entry("device.stylus.mass_kg", p.mass_kg[0], "device_constant", source=src + " (apparent mass, per axis)"),
        Entry("device.stylus.stiffness_max_n_m", p.stiffness_max_n_m, "thesis",
              source="ch. 2: 0-222 N/m used (Phantom 1.0 passive below 1015 N/m)"),
        Entry("device.stylus.damping_max_ns_m", p.damping_max_ns_m, "device_constant", source=src + " (driver limit)"),
        Entry("device.stylus.force_peak_n", p.force_peak_n, "device_constant", source="Phantom Omni nominal 3.3 N"),
        Entry("rule.stylus.damping_max_ns_m", stylus_damping_max(**inputs), "physical_rule", fn="stylus_damping_max",
              rule="B_max = min(2 zeta sqrt(K_max m), driver limit), zeta = 0.7 (not rendered: eq. 9/16 is a spring)",
              source="docs/preregistration.md", inputs=inputs),
        Entry("device.stylus.tank_j", STYLUS_TANK.max_j, "option",
              source="STYLUS_TANK (50 mJ, 0.05 W refill), sized by hand after results (docs/passivity.md); "
                     "the thesis has no tank (ch2 passivity: none; the ch3 drill does not expose it)"),
    ] + ([Entry("rule.stylus.tank_j", stylus_tank_j(**tank_in), "physical_rule", fn="stylus_tank_j",
                inputs=tank_in, source="docs/preregistration.md",
                rule="device stylus tank: the peak force over the stroke at which K_max asks it, F^2 / K_max, "
                     "strict (no refill)")] if with_tank else []) + (
        [Entry("tank", strict_tank(stylus_tank_j(**tank_in)), "physical_rule", fn="stylus_tank_j", inputs=tank_in,
               source="docs/preregistration.md", rule="tank: device")] if tank == "device" else [])


# --------------------------------------------------------------------------- the file
def document(study: str, items: list[Entry], config_file: str) -> dict:
    body = {"schema": SCHEMA, "study": study, "config_file": config_file,
            "entries": [e.as_json() for e in items]}
    body["hash"] = content_hash(body)
    return body


def content_hash(body: Mapping) -> str:
    """SHA-256 of the entries (canonical JSON: sorted keys, no spaces)."""
    canon = json.dumps({"study": body["study"], "entries": body["entries"]}, sort_keys=True, separators=(",", ":"))
    return hashlib.sha256(canon.encode()).hexdigest()


def check_unchanged(path: Path, body: Mapping) -> None:
    """An existing pre-registration must hold the same values and inputs: otherwise a
    ConfigError naming the file and the first key that changed (a changed value is a
    deviation: a new results folder and a line in docs/results/<name>/deviations.md)."""
    if not path.is_file():
        return
    try:
        old = json.loads(path.read_text())
        before = {e["key"]: e for e in old["entries"]}
    except (ValueError, KeyError, TypeError) as exc:
        raise ConfigError(f"not a pre-registration ({exc}); move it away or use another --out",
                          file=str(path)) from None
    now = {e["key"]: e for e in body["entries"]}
    for key in [*now, *(k for k in before if k not in now)]:  # the config's keys first, then the rules'
        a, b = before.get(key), now.get(key)
        if a is None or b is None:
            raise ConfigError(f"{'added' if a is None else 'removed'} since the pre-registration was written; "
                              "a changed study is a new run: use another --out and list the change in "
                              "docs/results/<name>/deviations.md", file=str(path), key=key)
        for part in ("value", "kind", "inputs", "fn"):
            if a.get(part) != b.get(part):
                raise ConfigError(f"{part} changed since the pre-registration was written ({a.get(part)!r} -> "
                                  f"{b.get(part)!r}); a changed study is a new run: use another --out and list "
                                  "the change in docs/results/<name>/deviations.md", file=str(path), key=key)


def write(path: Path, body: Mapping) -> str:
    """Write ``body`` to ``path`` atomically (a temp file in the folder, then rename);
    returns the file's SHA-256."""
    data = (json.dumps(body, indent=2) + "\n").encode()
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=".prereg-", dir=path.parent)
    try:
        with os.fdopen(fd, "wb") as f:
            f.write(data)
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
    return hashlib.sha256(data).hexdigest()


def _jsonable(value: Any) -> Any:
    if isinstance(value, Mapping):
        return {str(k): _jsonable(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_jsonable(v) for v in value]
    if isinstance(value, float) and not math.isfinite(value):
        return str(value)
    if isinstance(value, (str, int, float, bool)) or value is None:
        return value
    return str(value)
