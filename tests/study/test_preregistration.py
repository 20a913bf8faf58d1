"""Pre-registration (issue 24): every value of every shipped study config has a source,
every rule recomputes from its recorded inputs, no rule reads the study's people or
outcomes, `lbg-net experiment --out` writes preregistration.json before the first trial
(its hash in the manifest), and a changed pre-registration stops the run naming the file
and key with nothing written. The registered test study below is this module itself."""

from __future__ import annotations

import dataclasses
import hashlib
import inspect
import json
import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pytest
import yaml

from lbg_net.errors import ConfigError
from lbg_net.study import ch2, ch3, ch4, preregistration as prereg, runner
from lbg_net.study.runner import StudyResult, load_study, read_manifest, run_study
from lbg_net.trials.drive import COLUMNS, DriveTrial

ROOT = Path(__file__).resolve().parents[2]
STUDY_CONFIGS = sorted((ROOT / "configs" / "experiments").glob("*.yaml"))
#: words a rule input may not be named by: the study's people and what they did
OUTCOME_WORDS = ("subject", "record", "trial", "outcome", "collision", "hit", "time_s", "closeness", "score")


def _study(path: Path) -> tuple[str, object]:
    module, cfg = load_study(path)
    return yaml.safe_load(path.read_text())["study"], cfg


def _entries(study: str, cfg, file: str | None = None) -> list[prereg.Entry]:
    return runner.preregistration({"ch2": ch2, "ch3": ch3, "ch4": ch4}[study], study, cfg, file)


@pytest.mark.parametrize("path", STUDY_CONFIGS, ids=[p.stem for p in STUDY_CONFIGS])
def test_every_value_of_every_study_config_has_a_source(path):
    study, cfg = _study(path)
    items = _entries(study, cfg, str(path))
    keys = [e.key for e in items]
    assert len(keys) == len(set(keys))
    assert set(prereg.flatten(cfg)) <= set(keys)  # every leaf of the typed config
    unclassified = [e.key for e in items if e.source == "unclassified" or not e.source]
    assert not unclassified, f"{path.name}: no source for {unclassified}"
    for e in items:
        assert e.kind in prereg.KINDS
        if e.kind == "thesis":  # thesis rows cite the equation or the section
            assert "eq." in e.source or "ch." in e.source, e
    assert {e.kind for e in items} >= {"thesis", "design", "option", "pretest_cohort", "physical_rule"}


#: the kinds whose value a rule fixed (a device constant names its device file as its source)
RULED = ("option", "design", "simulation", "pretest_cohort", "physical_rule")


@pytest.mark.parametrize("path", STUDY_CONFIGS, ids=[p.stem for p in STUDY_CONFIGS])
def test_every_value_the_thesis_does_not_give_states_its_rule(path):
    study, cfg = _study(path)
    items = _entries(study, cfg, str(path))
    missing = [e.key for e in items if e.kind in RULED and not e.rule]
    assert not missing, f"{path.name}: no rule for {missing}"
    assert not [e.key for e in items if "unclassified" in e.rule], path.name
    assert all(e.source for e in items if e.kind == "device_constant")
    # the simulated people are a kind of their own, never an option of the method
    people = {"ch2": "skill_low", "ch3": "noise_std", "ch4": "skill_spread"}[study]
    assert next(e for e in items if e.key == people).kind == "simulation"


def test_a_key_no_table_row_names_is_reported_unclassified():
    """A new config key without its row gets the catch-all's "unclassified" rule, which
    the test above refuses for a shipped config."""
    for study in prereg.TABLES:
        kind, source, rule = prereg.classify(study, "a_key_nobody_wrote")
        assert kind == "option" and "unclassified" in rule, study


@pytest.mark.parametrize("path", [p for p in STUDY_CONFIGS if yaml.safe_load(p.read_text())["study"] == "ch4"],
                         ids=lambda p: p.stem)
def test_no_guidance_ceiling_binds_in_a_shipped_ch4_study(path):
    """The renderer's stiffness and damping ceilings (guidance.*_max, safety clamps set
    by hand) lie above everything eq. 35-38 can ask at the K and B tops in use, so no
    clamp decides a result; the asks are rules recomputed from their inputs."""
    _, cfg = _study(path)
    asks = {e.key: e for e in _entries("ch4", cfg, str(path)) if e.key.endswith("_ask")}
    assert len(asks) == 4
    for key, e in asks.items():
        axis_what = key.removeprefix("rule.guidance.").removesuffix("_ask")  # e.g. steer_stiffness
        ceiling = getattr(cfg.guidance, f"{axis_what}_max")
        assert 0 < e.value <= ceiling, (path.name, key, e.value, ceiling)
        assert math.isclose(prereg.recompute(e), e.value)
    # the ask follows the law: halving the floor of d sin(phi) doubles the wheel's
    halved = dataclasses.replace(cfg, guidance=dataclasses.replace(
        cfg.guidance, obstacle=dataclasses.replace(cfg.guidance.obstacle,
                                                   lateral_floor_m=cfg.guidance.obstacle.lateral_floor_m / 2)))
    again = {e.key: e.value for e in _entries("ch4", halved, str(path)) if e.key.endswith("_ask")}
    assert math.isclose(again["rule.guidance.steer_stiffness_ask"], 2 * asks["rule.guidance.steer_stiffness_ask"].value)
    assert again["rule.guidance.pedal_stiffness_ask"] == asks["rule.guidance.pedal_stiffness_ask"].value


@pytest.mark.parametrize("path", STUDY_CONFIGS, ids=[p.stem for p in STUDY_CONFIGS])
def test_every_rule_recomputes_from_its_inputs_and_reads_no_subject_or_outcome(path):
    study, cfg = _study(path)
    computed = [e for e in _entries(study, cfg, str(path)) if e.kind in prereg.COMPUTED]
    assert computed
    for e in computed:
        value = e.value["max_j"] if isinstance(e.value, dict) else e.value
        assert math.isclose(prereg.recompute(e), value, rel_tol=1e-12), e.key
        assert not [k for k in e.inputs if any(w in k for w in OUTCOME_WORDS)], e
    # the rule functions take device constants and named parameters only
    for fn in prereg.RULES.values():
        assert not [p for p in inspect.signature(fn).parameters if any(w in p for w in OUTCOME_WORDS)]


def test_rules_do_not_change_with_the_study_people_seeds_or_size():
    _, cfg = _study(ROOT / "configs" / "experiments" / "ch4_small.yaml")
    other = dataclasses.replace(cfg, subjects=cfg.subjects + 7, trials=cfg.trials + 1, seed=cfg.seed + 5,
                                track_seed=cfg.track_seed + 99, skill_spread=0.4, compliance_sd=0.9)
    rules = lambda c: {e.key: (e.value, dict(e.inputs)) for e in ch4.sizing_entries(c)}  # noqa: E731
    assert rules(cfg) == rules(other)


def test_wheel_damping_rule_gives_the_damping_ratio_on_the_wheel():
    # independent of the rule's algebra: the eigenvalues of I θ'' + B_w θ' + K_w θ = 0 with
    # eq. 35/37's K_w = g K / d_ref and B_w = g B / d_ref give ζ = -Re(λ) / |λ|
    for zeta, inertia, k, d_ref, g in ((0.7, 0.04, 0.8, 0.18, 1.0), (0.3, 0.05, 2.0, 0.3, 2.5)):
        b = prereg.wheel_damping_max(zeta, inertia, k, d_ref, g)
        k_w, b_w = g * k / d_ref, g * b / d_ref
        lam = np.linalg.eigvals(np.array([[0.0, 1.0], [-k_w / inertia, -b_w / inertia]]))[0]
        assert math.isclose(-lam.real / abs(lam), zeta, rel_tol=1e-9)
    # the committed default B_LbG = 0.01 N·m·s is ζ = 0.066 at d sin φ = 0.18 m (0.051 at 0.3 m)
    assert math.isclose(0.01 / (2 * math.sqrt(0.8 * 0.04 * 0.18)), 0.0659, abs_tol=1e-4)
    assert math.isclose(prereg.wheel_damping_max(0.7, 0.04, 0.8, 0.18), 0.106253, rel_tol=1e-5)


def test_stiffness_tank_and_stylus_rules_by_hand():
    # at d_ref a full-lock error asks exactly the torque limit: g K / d_ref · θ_lock = τ
    k = prereg.wheel_stiffness_max(2.0, 0.18, 1.5, 1.0)
    assert math.isclose(k / 0.18 * 1.5, 2.0) and math.isclose(k, 0.24)
    assert prereg.full_lock_rad(1.8, 1.2) == pytest.approx(1.5)
    assert prereg.device_tank_j(3.0, 1.5) == pytest.approx(4.5)
    # 2 · 0.7 · sqrt(222 N/m · 0.08 kg) = 5.90 N·s/m, above the driver's 2 N·s/m limit
    assert prereg.stylus_damping_max(0.7, 0.08, 222.0, 2.0) == 2.0
    assert prereg.stylus_damping_max(0.7, 0.08, 222.0, 10.0) == pytest.approx(5.8999, rel=1e-4)
    # the pedal: at 0.55 m/s a top-speed error (0.55 / 1.6 rad) asks the 1.5 N·m limit at K = 0.24
    theta = prereg.top_speed_pedal_rad(0.55, 1.6)
    g = prereg.pedal_gain_scale(1.5, 0.24, 0.55, theta)
    assert math.isclose(g * 0.24 * 0.55 * 1.0 * theta, 1.5) and g == pytest.approx(33.0579, rel=1e-5)
    # the stylus tank: 3.3 N over the stroke at which 222 N/m asks it (14.9 mm)
    assert prereg.stylus_tank_j(3.3, 222.0) == pytest.approx(3.3 * (3.3 / 222.0))


def test_the_ch2_tank_arm_runs_the_device_sized_tank(tmp_path):
    _, cfg = _study(ROOT / "configs" / "experiments" / "ch2.yaml")
    assert cfg.tank == "device" and cfg.tank_arm and cfg.passivity == "none"
    values = {e.key: e for e in _entries("ch2", cfg)}
    assert values["tank"].kind == "physical_rule" and values["tank"].fn == "stylus_tank_j"
    tank = ch2.stylus_tank(cfg)
    assert tank.max_j == tank.initial_j == pytest.approx(3.3 ** 2 / 222.0) and tank.refill_w == 0.0  # strict
    # the hand-sized STYLUS_TANK stays an option, recorded as one
    hand = dataclasses.replace(cfg, tank=ch2.STYLUS_TANK)
    assert ch2.stylus_tank(hand) == ch2.STYLUS_TANK
    assert {e.key: e for e in _entries("ch2", hand)}["tank.max_j"].kind == "option"
    body = yaml.safe_load((ROOT / "configs" / "experiments" / "ch2_small.yaml").read_text())
    bad = tmp_path / "ch2_bad_tank.yaml"
    bad.write_text(yaml.safe_dump({**body, "tank": "huge"}))
    with pytest.raises(ConfigError, match=r"ch2_bad_tank.yaml: tank"):
        load_study(bad)


def _ch4(tmp_path, **extra) -> tuple[Path, object]:
    body = yaml.safe_load((ROOT / "configs" / "experiments" / "ch4_small.yaml").read_text())
    for k, v in extra.items():
        if isinstance(v, dict):
            body[k] = {**body.get(k, {}), **v}
        else:
            body[k] = v
    path = tmp_path / "ch4_test.yaml"
    path.write_text(yaml.safe_dump(body))
    return path, load_study(path)[1]


def test_rule_options_resolve_to_the_preregistered_values(tmp_path):
    path, cfg = _ch4(tmp_path, training={"damping_max": "rule", "stiffness_max": "rule"}, tank="device",
                     sizing={"zeta": 0.5})
    values = {e.key: e for e in _entries("ch4", cfg, str(path))}
    assert values["training.damping_max"].kind == "physical_rule"
    resolved = ch4.resolve(cfg)
    assert resolved.training.stiffness_max == pytest.approx(0.24)
    assert resolved.training.damping_max == pytest.approx(2 * 0.5 * math.sqrt(0.24 * 0.04 * 0.18))
    assert values["derived.guidance_damping_ratio"].value == pytest.approx(0.5)
    assert resolved.tank == ch4.TankParams(initial_j=4.5, max_j=4.5, refill_fraction=1.0, refill_w=0.0)
    assert ch4.base_setup(resolved).tank.max_j == 4.5
    # the pedal from its own device: 2 N·m over its 0.35 rad travel, not the wheel's 4.5 J
    assert resolved.pedal_tank == ch4.TankParams(initial_j=0.7, max_j=0.7, refill_fraction=1.0, refill_w=0.0)
    assert ch4.base_setup(resolved).pedal_tank == resolved.pedal_tank
    assert values["rule.pedal_tank.max_j"].value == pytest.approx(
        ch4.WHEEL.pedal_torque_max_nm * ch4.WHEEL.pedal_range_rad)
    # the shipped config pre-registers both rules (zeta 0.7) and the thesis's renderer with
    # the tank as its own arm (issue 24)
    _, shipped = _ch4(tmp_path)
    resolved = ch4.resolve(shipped)
    assert resolved.training.stiffness_max == pytest.approx(0.24)
    assert resolved.training.damping_max == pytest.approx(2 * 0.7 * math.sqrt(0.24 * 0.04 * 0.18))
    assert shipped.passivity == "none" and shipped.tank_arm and ch4.base_setup(resolved).passivity == "none"
    assert shipped.tank == "device" and resolved.tank.max_j == 4.5 and resolved.pedal_tank.max_j == 0.7
    assert shipped.guidance.pedal_gain_scale == "rule"
    assert resolved.guidance.pedal_gain_scale == pytest.approx(
        resolved.guidance.pedal_torque_limit_nm / (0.24 * ch4.MAPPING.max_linear_m_s ** 2 / ch4.MAPPING.pedal_gain))
    with pytest.raises(ConfigError, match="pedal_gain_scale: 'rule' is resolved by a study's pre-registration"):
        ch4.WheelGuidance(shipped.guidance)  # a running guidance never sees an unresolved rule
    _, hand = _ch4(tmp_path, guidance={"pedal_gain_scale": 10.0})
    assert ch4.resolve(hand).guidance.pedal_gain_scale == 10.0  # a number given stays (an option)
    _, on = _ch4(tmp_path, passivity="tank", tank_arm=False)
    assert ch4.base_setup(ch4.resolve(on)).passivity == "tank"


def test_bad_sizing_inputs_name_the_file_and_key(tmp_path):
    with pytest.raises(ConfigError, match=r"ch4_test.yaml: sizing.zeta: must be finite and > 0"):
        _ch4(tmp_path, sizing={"zeta": 0.0})
    with pytest.raises(ConfigError, match=r"ch4_test.yaml: passivity"):
        _ch4(tmp_path, passivity="off")
    path, cfg = _ch4(tmp_path, guidance={"steer_torque_limit_nm": 0.0}, training={"stiffness_max": "rule"})
    with pytest.raises(ConfigError, match=r"ch4_test.yaml: guidance.steer_torque_limit_nm: a pre-registration "
                                          r"rule needs this constant"):
        _entries("ch4", cfg, str(path))
    with pytest.raises(ConfigError, match="lbg-net experiment.* needs a number"):
        from lbg_net.training.drive import DriveTrainingConfig, TrainingDrives, train_from_drives
        train_from_drives(TrainingDrives([], [], [], []), tmp_path / "m", DriveTrainingConfig(damping_max="rule"))
    assert not (tmp_path / "m").exists()  # refused before anything was written



def test_training_outside_a_study_takes_the_default_studys_rules_not_a_hand_set_top():
    """The demo and `lbg-net demonstrate ch4` train with ``preregistered_training``: the gain
    tops the default ch. 4 study's rules give (recomputed here from the device constants),
    never a number typed into the training config."""
    from lbg_net.training.drive import DriveTrainingConfig

    assert DriveTrainingConfig().stiffness_max == "rule" and DriveTrainingConfig().damping_max == "rule"
    got = ch4.preregistered_training(DriveTrainingConfig(demonstrations=3))
    rules = {e.key: e for e in ch4.sizing_entries(ch4.Ch4Config())}
    k, b = rules["rule.training.stiffness_max"], rules["rule.training.damping_max"]
    assert got.stiffness_max == pytest.approx(prereg.RULES[k.fn](**k.inputs))
    assert got.damping_max == pytest.approx(prereg.RULES[b.fn](**b.inputs))
    assert got.demonstrations == 3  # everything else is the caller's
    # the wheel's own constants, by hand: K = tau d_ref / theta_lock, B = 2 zeta sqrt(K I_s d_ref)
    wheel, cfg = ch4.WHEEL, ch4.Ch4Config()
    lock = ch4.MAPPING.max_angular_rad_s / ch4.MAPPING.steer_gain
    d_ref = cfg.tracks.robot_radius_m
    k_hand = cfg.guidance.steer_torque_limit_nm * d_ref / (lock * cfg.guidance.steer_gain_scale)
    assert got.stiffness_max == pytest.approx(k_hand)
    assert got.damping_max == pytest.approx(
        2 * cfg.sizing.zeta * math.sqrt(k_hand * wheel.steer_inertia * d_ref / cfg.guidance.steer_gain_scale))
    # the demo's guided setups run the same study's g_p
    from lbg_net.ops.demo import guided_setup
    assert ch4.preregistered_pedal_gain_scale() == pytest.approx(ch4.resolve(ch4.Ch4Config()).guidance.pedal_gain_scale)
    import tempfile
    with tempfile.TemporaryDirectory() as work:
        setup = yaml.safe_load(guided_setup(Path(work), Path(work) / "inference.yaml", "mg_vic").read_text())
    assert setup["services"]["guidance"]["params"]["wheel"]["pedal_gain_scale"] == \
        pytest.approx(ch4.preregistered_pedal_gain_scale())
    # a number given stays the caller's (an option, recorded as such by a study)
    assert ch4.preregistered_training(DriveTrainingConfig(stiffness_max=0.5)).stiffness_max == 0.5

def test_the_tank_arm_needs_the_thesis_renderer(tmp_path):
    with pytest.raises(ConfigError, match=r"ch4_test.yaml: tank_arm: .*use passivity: none"):
        _ch4(tmp_path, passivity="tank", tank_arm=True)
    _, cfg = _ch4(tmp_path, tank_arm=True, passivity="none", paired_noise=False)
    assert cfg.tank_arms() == ["SG-VIC", "MG-VIC"]
    # unpaired: every arm its own track (3 modes + zero-gain control + 2 tank arms)
    assert len(cfg.test_track_seeds()) == cfg.subjects * cfg.trials * 6
    records = [{"mode": m, "subject": 0, "trial": 0, **{k: v for k in ch4.METRICS}}
               for m, v in (("SG-VIC", 1.0), ("SG-VIC tank", 1.5), ("MG-VIC", 2.0), ("MG-VIC tank", 2.0))]
    text = ch4.tank_arm_report(records, ["SG-VIC", "MG-VIC"])
    assert "SG-VIC   time_s                   +0.5 (1 pairs)" in text
    assert "MG-VIC   time_s                   +0 (1 pairs)" in text
    resolved = ch4.resolve(load_study(ROOT / "configs" / "experiments" / "ch4_small.yaml")[1])
    text = ch4.tank_arm_report(records, ["SG-VIC"], resolved.tank, resolved.pedal_tank)
    assert "(wheel E(0) = E_max = 4.5 J, refill 0 W; pedal E(0) = E_max = 0.7 J, refill 0 W)" in text


def test_damping_share_of_the_law_torque():
    data = {c: np.zeros(4) for c in COLUMNS}
    tr = DriveTrial(data, True, 1.0, 0, 1.0)
    assert math.isnan(tr.damping_share())  # no guidance
    data["steer_law_k"] = np.array([0.3, -0.3, 0.0, 0.2])
    data["steer_law_b"] = np.array([-0.1, 0.1, 0.0, 0.0])
    assert tr.damping_share() == pytest.approx(0.2 / 1.0)
    text, summary = ch4.damping_share_report(ch4.resolve(ch4.Ch4Config()), [("SG-VIC", 0.0), ("MG-VIC", 0.25),
                                                                            ("MG-VIC", 0.75), ("NG", math.nan)])
    assert summary["arms"]["MG-VIC"]["mean"] == pytest.approx(0.5) and summary["arms"]["NG"]["trials"] == 0
    # the default tops are the rules': the guidance damping ratio at d_ref is the rule's ζ
    assert summary["damping_ratio_at_d_ref"] == pytest.approx(ch4.Ch4Config().sizing.zeta) and "MG-VIC" in text
    from lbg_net.training.drive import DriveTrainingConfig
    hand = ch4.Ch4Config(training=DriveTrainingConfig(stiffness_max=0.8, damping_max=0.01))
    _, summary = ch4.damping_share_report(ch4.resolve(hand), [("MG-VIC", 0.25)])
    assert summary["damping_ratio_at_d_ref"] == pytest.approx(0.0659, abs=1e-4)  # the old hand-set tops


# --------------------------------------------------------------------------- the runner, with this module as a study
@dataclass(frozen=True)
class Config:
    subjects: int = 4
    seed: int = 0
    gain: float = 1.0


SEEN: list[bool] = []


def run(config: Config, out_dir: Path, quiet: bool = False) -> StudyResult:
    SEEN.append((Path(out_dir) / prereg.FILE).is_file())  # written before the first trial
    rng = np.random.default_rng(config.seed)
    records = [{"subject": s, "mode": m, "time_s": float(rng.normal(10.0 * config.gain, 1.0))}
               for s in range(config.subjects) for m in ("NG", "SG-VIC")]
    return StudyResult(records, ("time_s",), modes=("NG", "SG-VIC"), title="prereg test")


@pytest.fixture
def study(monkeypatch):
    monkeypatch.setattr(runner.STUDIES, "_entries", {**runner.STUDIES._entries, "prereg_test": __name__})
    SEEN.clear()


def _write(tmp_path, **body) -> Path:
    path = tmp_path / "prereg_test.yaml"
    path.write_text(yaml.safe_dump({"study": "prereg_test", **body}))
    return path


def test_experiment_writes_the_preregistration_before_the_first_trial(tmp_path, study):
    out = tmp_path / "run"
    run_study(_write(tmp_path, seed=3), out, quiet=True)
    assert SEEN == [True]
    raw = (out / prereg.FILE).read_bytes()
    body = json.loads(raw)
    assert body["hash"] == prereg.content_hash(body)
    assert {e["key"] for e in body["entries"]} == {"subjects", "seed", "gain"}
    m = read_manifest(out)["preregistration"]
    assert m == {"file": prereg.FILE, "sha256": hashlib.sha256(raw).hexdigest(), "hash": body["hash"]}
    assert not list(out.glob(".prereg-*"))  # the atomic write left no temp file
    run_study(_write(tmp_path, seed=3), out, quiet=True)  # the same study again: fine
    assert (out / prereg.FILE).read_bytes() == raw


def test_a_changed_preregistration_stops_the_run_with_nothing_written(tmp_path, study):
    out = tmp_path / "run"
    run_study(_write(tmp_path, seed=3), out, quiet=True)
    before = {p.name: p.read_bytes() for p in out.iterdir()}
    with pytest.raises(ConfigError, match=r"run/preregistration.json: gain: value changed since the "
                                          r"pre-registration was written \(1.0 -> 2.5\)"):
        run_study(_write(tmp_path, seed=3, gain=2.5), out, quiet=True)
    assert {p.name: p.read_bytes() for p in out.iterdir()} == before
    assert SEEN == [True]  # no trial of the changed study ran


def test_a_changed_rule_input_names_the_rule(tmp_path):
    path, cfg = _ch4(tmp_path, training={"damping_max": "rule", "stiffness_max": 0.8})
    file = tmp_path / prereg.FILE
    prereg.write(file, prereg.document("ch4", _entries("ch4", cfg, str(path)), str(path)))
    _, changed = _ch4(tmp_path, training={"damping_max": "rule", "stiffness_max": 0.8}, sizing={"zeta": 0.9})
    with pytest.raises(ConfigError, match=r"preregistration.json: training.damping_max: value changed "
                                          r".*\(0.1062\d* -> 0.1366\d*\)"):
        prereg.check_unchanged(file, prereg.document("ch4", _entries("ch4", changed), str(path)))
    # a rule whose inputs changed but not its value still stops (the record is of the inputs too)
    body = json.loads(file.read_text())
    for e in body["entries"]:
        if e["key"] == "rule.tank.max_j":
            e["inputs"] = {"torque_max_nm": 1.5, "angle_rad": 3.0}  # the same 4.5 J
    file.write_text(json.dumps(body))
    with pytest.raises(ConfigError, match=r"rule.tank.max_j: inputs changed"):
        prereg.check_unchanged(file, prereg.document("ch4", _entries("ch4", cfg), str(path)))


def test_the_simulated_protocol_executor_preregisters_its_experiment(tmp_path):
    from lbg_net.study.protocol.schema import load_protocol
    from lbg_net.study.protocol.simulated import SimulatedDrive

    path = ROOT / "configs" / "studies" / "ch4_small.yaml"
    protocol = load_protocol(path, warn=False)
    SimulatedDrive(protocol, str(path), tmp_path, log=lambda _: None)
    body = json.loads((tmp_path / prereg.FILE).read_text())
    values = {e["key"]: e["value"] for e in body["entries"]}
    assert values["subjects"] == protocol.subjects and body["hash"] == prereg.content_hash(body)
    assert "rule.training.damping_max" in values
    SimulatedDrive(protocol, str(path), tmp_path, log=lambda _: None)  # a resumed session: the same
    changed = dataclasses.replace(protocol, seed=protocol.seed + 1)
    with pytest.raises(ConfigError, match=r"preregistration.json: seed: value changed"):
        SimulatedDrive(changed, str(path), tmp_path, log=lambda _: None)


PROTOCOLS = sorted((ROOT / "configs" / "studies").glob("*.yaml"))


@pytest.mark.parametrize("path", PROTOCOLS, ids=[p.stem for p in PROTOCOLS])
def test_every_shipped_protocol_preregisters_its_conditions_and_session(path, tmp_path):
    """A protocol's own numbers (each condition's mode and params, rest, practice, trial
    end) are in its preregistration.json beside the experiment's, each with a source; a
    condition's params are classified as the experiment key they override."""
    from lbg_net.study.protocol.schema import load_protocol
    from lbg_net.study.protocol.simulated import simulated_executor

    protocol = load_protocol(path, warn=False)
    simulated_executor(protocol, str(path), tmp_path, log=lambda _: None)
    body = json.loads((tmp_path / prereg.FILE).read_text())
    by_key = {e["key"]: e for e in body["entries"]}
    assert [e["source"] for e in body["entries"] if e["source"] in ("", "unclassified")] == []
    assert [e["key"] for e in body["entries"] if e["kind"] in RULED and not e["rule"]] == []
    for c in protocol.conditions:
        assert by_key[f"conditions.{c.name}.guidance"]["value"] == c.guidance
        for key in c.params:
            assert f"conditions.{c.name}.{key}" in by_key, (path.name, c.name, key)
    assert by_key["protocol.end.time_limit_s"]["value"] == protocol.end.time_limit_s
    assert by_key["protocol.rest.seconds"]["value"] == protocol.rest.seconds
    if path.stem == "ch2":  # CS-HG's 118 N/m is the thesis's constant
        assert by_key["conditions.CS-HG.constant_stiffness"] == {**by_key["conditions.CS-HG.constant_stiffness"],
                                                                  "value": 118.0, "kind": "thesis"}


def test_ch2_passivity_option_reaches_the_stylus_renderer(tmp_path):
    from lbg_net.control.passivity import TankParams
    from lbg_net.trials.stylus import TrialSetup

    body = yaml.safe_load((ROOT / "configs" / "experiments" / "ch2_small.yaml").read_text())
    bad = tmp_path / "ch2_bad.yaml"
    bad.write_text(yaml.safe_dump({**body, "passivity": "off"}))
    with pytest.raises(ConfigError, match=r"ch2_bad.yaml: passivity: must be one of \['tank', 'none'\]"):
        load_study(bad)
    cfg = dataclasses.replace(load_study(ROOT / "configs" / "experiments" / "ch2_small.yaml")[1], max_time_s=20.0)
    task = ch2.route_for(cfg, "square", 0)

    def trial(setup):
        record, _ = ch2.run_trial(cfg, None, setup, task, "square", 0, "s01", 0, 0.2,
                                  ch2.subject_skill(cfg, 0.2, "s01"), 0, "CS-HG")
        return {k: record[k] for k in ("time_s", "path_length_m", "rmse_mm")}

    none = trial(TrialSetup(max_time_s=20.0, passivity="none"))
    starved = trial(TrialSetup(max_time_s=20.0, tank=TankParams(initial_j=1e-6, max_j=1e-6)))
    assert none != starved  # the option decides whether the tank renders: a starved tank changes the trial
    assert trial(TrialSetup(max_time_s=20.0, passivity="none",
                            tank=TankParams(initial_j=1e-6, max_j=1e-6))) == none  # none ignores the size
