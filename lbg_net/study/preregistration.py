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
* ``design``: the study's arms, size, seeds and task (how many people, which seeds, the
  tracks), the same for every arm;
* ``simulation``: the simulated people, robot, material and world (what a rig's people
  and world supply; the method never reads them), the same in every arm.

Every entry but a thesis one states its ``rule``: what fixed the value and why it cannot
decide a verdict (:mod:`lbg_net.study.preregistration_tables`; a test asserts none is
empty in the shipped studies).

:func:`entries` walks a study's typed config (every leaf, dotted key) and classifies
each by its study's table (:data:`~lbg_net.study.preregistration_tables.TABLES`, first
matching pattern wins); the rule values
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
from lbg_net.study.preregistration_tables import TABLES, UNCLASSIFIED

FILE = "preregistration.json"
SCHEMA = "lbg.preregistration/1"
Kind = Literal["thesis", "device_constant", "physical_rule", "pretest_cohort", "option", "design", "simulation"]
KINDS: tuple[str, ...] = ("thesis", "device_constant", "physical_rule", "pretest_cohort", "option", "design",
                          "simulation")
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


def steer_gain_ask(gain_top: float, steer_gain_scale: float, lateral_floor_m: float) -> float:
    """The largest wheel stiffness (N·m/rad) or damping (N·m·s/rad) eq. 35/37 can ask:
    g · top / (d sin φ) at the floor of d sin φ."""
    return steer_gain_scale * gain_top / lateral_floor_m


def pedal_gain_ask(gain_top: float, pedal_gain_scale: float, speed_max_m_s: float) -> float:
    """The largest pedal stiffness or damping eq. 36/38 can ask: g_p · top · |v| cos φ at
    the robot's top speed with the obstacle dead ahead."""
    return pedal_gain_scale * gain_top * speed_max_m_s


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
    "steer_gain_ask": steer_gain_ask,
    "pedal_gain_ask": pedal_gain_ask,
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


def classify(study: str, key: str) -> tuple[str, str, str]:
    """(kind, source, rule) of ``key`` in ``study``'s table (first matching row); a key no
    row matches is an ``option`` with source "unclassified" (refused for shipped studies)."""
    for row in TABLES.get(study, ()):
        if fnmatch.fnmatchcase(key, row.pattern):
            return row.kind, row.source, row.rule
    return "option", "unclassified", UNCLASSIFIED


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
        kind, source, rule = classify(study, key)
        out.append(Entry(key, value, kind, rule=rule, source=source))  # type: ignore[arg-type]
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
              rule="used by passivity: tank only; the thesis's renderer has none",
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
