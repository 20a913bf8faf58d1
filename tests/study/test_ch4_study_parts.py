"""Parts of the chapter 4 study: the negative control (zero-gain guidance is no
guidance), the one effect physics makes robust (a guidance spring pulls the wheel
toward its set-point), recognition through the run-time scorer, the thesis
verdicts, and the train/test separation checks."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from lbg_net.errors import ConfigError
from lbg_net.models.hmm import GMMHMM
from lbg_net.sim.operators.driver import subject
from lbg_net.sim.world.obstacles import World
from lbg_net.sim.world.tracks import TrackConfig, generate_track
from lbg_net.study.ch4 import CONTROL, PEOPLE, Ch4Config, _check_people_and_tracks, drive_mode, \
    negative_control_report, zero_gain
from lbg_net.study.ch4_recognition import classify_windows
from lbg_net.study.ch4_thesis import thesis_comparison, verdict
from lbg_net.guidance.inference import InferenceEngine
from lbg_net.guidance.wheel import WheelGuidance, WheelGuidanceConfig
from lbg_net.training.drive import DriveTrainingConfig, load_inference_spec, train_drive_models
from lbg_net.study.ch4 import preregistered_training
from lbg_net.trials.drive import DriveSetup, run_drive

TINY = preregistered_training(DriveTrainingConfig(
    demonstrations=2, experts=2, calibration_runs=2, training_tracks=2, n_states=4, n_mix=1, n_iter=3,
    setpoint_check_starts=0))
GUIDANCE = WheelGuidanceConfig(pedal_gain_scale=10.0)
SHORT = TrackConfig(cones=2)  # test drives on two-cone tracks: half the time


@pytest.fixture(scope="module")
def trained(tmp_path_factory):
    setup = DriveSetup(World(generate_track(TrackConfig(), 0)), max_time_s=60)
    spec_path = train_drive_models(setup, tmp_path_factory.mktemp("models"), TINY)
    return setup, load_inference_spec(spec_path)


def test_zero_gain_guidance_is_no_guidance(trained):
    setup, spec = trained
    person = subject("novice", PEOPLE, 0.15, 0.3)
    track = setup.on(generate_track(SHORT, 1))
    none = drive_mode(track, person, "none", spec, GUIDANCE, seed=5)
    zero = drive_mode(track, person, "mg_vic", zero_gain(spec), GUIDANCE, seed=5)
    guided = drive_mode(track, person, "mg_vic", spec, GUIDANCE, seed=5)
    assert guided.guidance_torque_rms_nm() > 0.01            # the arm is live: real guidance acts ...
    assert zero.guidance_torque_rms_nm() == 0.0              # ... the zero-gain arm renders nothing ...
    for col in ("x", "y", "steer", "pedal"):                 # ... and drives exactly as without guidance
        assert np.array_equal(zero.data[col], none.data[col]), col
    assert (zero.collisions, zero.completion_time_s) == (none.collisions, none.completion_time_s)
    records = [{"subject": 0, "trial": 0, "mode": m, **{k: float(getattr(t, a)) for k, a in
                (("obstacles_hit_pct", "obstacles_hit_pct"), ("collisions", "collisions"),
                 ("time_s", "completion_time_s"), ("closeness_m", "mean_closeness_m"))},
                "collided_pct": 0.0, "guidance_torque_rms_nm": t.guidance_torque_rms_nm()}
               for m, t in (("NG", none), (CONTROL, zero))]
    text, worst = negative_control_report(records)
    assert worst == 0.0 and "max |difference| = 0" in text



def test_the_pedal_renders_through_its_own_tank(trained):
    """``pedal_tank`` is the pedal renderer's tank, ``tank`` the wheel's (None: one size for
    both). Identity and causality on one seeded drive: the same size given twice is the same
    drive bit for bit; an empty strict pedal tank changes the pedal's torque first, with the
    wheel's unchanged until then; an empty wheel tank changes the wheel's first."""
    from lbg_net.control.passivity import TankParams

    setup, spec = trained
    person = subject("novice", PEOPLE, 0.15, 0.3)
    big, empty = TankParams(initial_j=1e3, max_j=1e3), TankParams(initial_j=0.0, max_j=1e-9)
    track = dataclasses.replace(setup.on(generate_track(SHORT, 1)), passivity="tank", tank=big)

    def drive(**tanks):
        return drive_mode(dataclasses.replace(track, **tanks), person, "mg_vic", spec, GUIDANCE, seed=5).data

    shared = drive()
    assert all(np.array_equal(v, shared[k]) for k, v in drive(pedal_tank=big).items())

    def first_change(data, col):
        n = min(len(data[col]), len(shared[col]))  # a drive that changed may finish sooner
        changed = np.flatnonzero(data[col][:n] != shared[col][:n])
        return int(changed[0]) if changed.size else None

    pedal_empty = drive(pedal_tank=empty)
    n = first_change(pedal_empty, "pedal_torque")
    assert n is not None and np.array_equal(pedal_empty["steer_torque"][:n + 1], shared["steer_torque"][:n + 1])
    wheel_empty = drive(tank=empty, pedal_tank=big)
    n = first_change(wheel_empty, "steer_torque")
    assert n is not None and np.array_equal(wheel_empty["pedal_torque"][:n + 1], shared["pedal_torque"][:n + 1])

def test_a_guidance_spring_pulls_the_wheel_toward_its_set_point(trained):
    """Physics: a torque −K(θ − θ̂) on a spring-damper arm shrinks |θ − θ̂|. Both arms run the
    same engine (set-points recorded); only the guided one renders it, with stiff gains."""
    setup, spec = trained
    strong = dataclasses.replace(spec, stiffness=dataclasses.replace(
        spec.stiffness, modulation=dataclasses.replace(spec.stiffness.modulation, k_min=2.0, k_max=2.0)))
    gaps = {}
    for label, guidance in (("off", None), ("sg_vic", dataclasses.replace(GUIDANCE, mode="sg_vic"))):
        errors = []
        for k in range(2):
            person = dataclasses.replace(subject("novice", PEOPLE + k, 0.15, 0.0), seed=70 + k)
            tr = run_drive(setup.on(generate_track(SHORT, 1 + k)), person, engine=InferenceEngine(strong),
                           guidance=WheelGuidance(guidance) if guidance else None, seed=70 + k)
            d = tr.data
            ok = np.isfinite(d["steer_ref"]) & (d["echo_valid"] > 0)
            errors.append(np.sqrt(np.mean((d["steer"][ok] - d["steer_ref"][ok]) ** 2)))
        gaps[label] = np.mean(errors)
    assert gaps["sg_vic"] < 0.8 * gaps["off"], gaps


def test_window_classification_is_the_run_time_scorer_on_each_window():
    """classify_windows labels window t by argmax_j log P(O_{t-4..t} | λ_j) as the
    streaming scorer computes it; with the "model" start prior that is each model's
    own forward pass over the window (GMMHMM.score)."""
    rng = np.random.default_rng(0)
    a = np.cumsum(rng.normal(0.05, 0.1, (120, 2)), axis=0)
    b = np.cumsum(rng.normal(-0.05, 0.3, (120, 2)), axis=0)
    models = [GMMHMM(3, 1, n_iter=5, random_state=0).fit([a]), GMMHMM(3, 1, n_iter=5, random_state=0).fit([b])]
    test = np.vstack([a[:30], b[:30]])
    labels = classify_windows(models, [test], window=5, start_prior="model")[0]
    expected = [int(np.argmax([m.score(test[t - 4:t + 1]) for m in models])) for t in range(4, len(test))]
    assert labels.tolist() == expected
    occupancy = classify_windows(models, [test], window=5, start_prior="occupancy")[0]
    assert len(occupancy) == len(expected) and set(occupancy) <= {0, 1}


@pytest.mark.parametrize("claim, diff, p, expected", [
    ("lower", -3.0, 0.01, "reproduced"),
    ("lower", 3.0, 0.01, "reversed"),
    ("lower", -3.0, 0.20, "not reproduced (lower, n.s.)"),
    ("lower", 0.0, float("nan"), "not reproduced (no difference, n.s.)"),
    ("n.s.", 1.0, 0.50, "reproduced (n.s.)"),
    ("n.s.", -1.0, 0.001, "not reproduced (significantly lower here)"),
])
def test_verdicts(claim, diff, p, expected):
    assert verdict(claim, diff, p) == expected


def test_thesis_comparison_marks_every_stated_effect():
    rng = np.random.default_rng(1)
    records = []
    for s in range(12):
        for mode, hit, t in (("NG", 50, 60), ("SG-VIC", 50, 60), ("MG-VIC", 20, 80)):
            records.append({"subject": s, "mode": mode, "obstacles_hit_pct": hit + rng.normal(0, 3),
                            "time_s": t + rng.normal(0, 2), "closeness_m": 0.4 + rng.normal(0, 0.01)})
    text = thesis_comparison(records, ("NG", "SG-VIC", "MG-VIC"))
    assert "| NC (%): MG-VIC vs NG | lower |" in text and "| reproduced |" in text
    line = next(row for row in text.splitlines() if row.startswith("| TC (s): MG-VIC vs NG"))
    assert line.endswith("| reversed |")  # 20 s slower with MG-VIC here
    assert "NC (%) | thesis | 55.5 ± 3.24" in text


def test_test_tracks_and_people_must_not_be_the_training_ones():
    cfg = Ch4Config(subjects=3, trials=2, track_seed=0)
    assert cfg.test_track_seeds() == list(range(6))
    _check_people_and_tracks(cfg, {"track_seeds": [10_000, 10_001], "people": {"expert": [1000]}})
    with pytest.raises(ConfigError) as err:
        _check_people_and_tracks(cfg, {"track_seeds": [5, 10_000], "people": {}})
    assert err.value.key == "track_seed"
    with pytest.raises(ConfigError) as err:
        _check_people_and_tracks(cfg, {"track_seeds": [], "people": {"novice": [PEOPLE + 1]}})
    assert err.value.key == "seed"
    unpaired = Ch4Config(subjects=3, trials=2, paired_noise=False)
    assert len(unpaired.test_track_seeds()) == 3 * 2 * 3  # one track per mode


def test_pretrained_models_without_their_training_record_are_refused(trained, tmp_path):
    """A study given ``models`` must be able to check they were not trained on its test tracks."""
    import shutil

    from lbg_net.study.ch4 import run

    setup, spec = trained
    folder = tmp_path / "models"
    folder.mkdir()
    source = spec.stiffness.models[0].parent
    for f in source.iterdir():
        if f.name != "training.json":
            shutil.copy(f, folder / f.name)
    cfg = Ch4Config(subjects=2, trials=1, models=folder / "inference.yaml")
    with pytest.raises(ConfigError) as err:
        run(cfg, tmp_path / "out", quiet=True)
    assert err.value.key == "models" and "training.json" in str(err.value)
