"""Chapter 4 training: the thesis form by default (HMM-GMR λ_θs on (θ_s, θ̇_s), λ_θp on
(θ_p, θ̇_p); λ_K, λ_B on the features of EQUATIONS.md), states by BIC recorded in the
model files, demonstrations on training tracks only, and a clear error when the
demonstrations cannot support K."""

from __future__ import annotations

import dataclasses
import json

import numpy as np
import pytest

from lbg_net.errors import ConfigError
from lbg_net.models.hmm_gmr import HMMGMR
from lbg_net.models.modelfile import load_model
from lbg_net.models.seds import SEDS
from lbg_net.sim.world.obstacles import UltrasonicParams, World
from lbg_net.sim.world.tracks import TrackConfig, generate_track
from lbg_net.training.drive import (LAMBDA_B, LAMBDA_K, DriveTrainingConfig, collect_drives, fit_skill_hmm,
                                    heldout_groups, load_inference_spec, samples_needed, supports, train_from_drives)
from lbg_net.study.ch4 import preregistered_training
from lbg_net.sim.world.robot import OdometryParams
from lbg_net.trials.drive import DriveSetup

TINY = preregistered_training(DriveTrainingConfig(
    demonstrations=2, experts=2, calibration_runs=2, training_tracks=2, n_states=4, n_mix=1, n_iter=3,
    setpoint_check_starts=50))


@pytest.fixture(scope="module")
def drives():
    setup = DriveSetup(World(generate_track(TrackConfig(), 0)), max_time_s=60)
    return collect_drives(setup, TINY)


@pytest.fixture(scope="module")
def oracle_drives():
    """The same drives with the simulator's oracle sensors (the nearest ray's bearing, the
    true body as odometry).
    The two BIC-mechanics tests below need a curve with an interior minimum on two tiny
    drives; with the swept sonar's bearing (a triangle wave in the angle feature) the
    minimum of these drives moves to K = 1, the grid's edge (measured), which tests nothing
    of the selection's interior."""
    setup = DriveSetup(World(generate_track(TrackConfig(), 0)), max_time_s=60,
                       ultrasonic=UltrasonicParams(model="oracle_fan"), odometry=OdometryParams(model="oracle"))
    return collect_drives(setup, TINY)


def test_defaults_are_the_thesis_form():
    cfg = DriveTrainingConfig()
    assert cfg.setpoints == "thesis" and cfg.gmr_weights == "thesis" and cfg.track == "random"
    assert cfg.n_states is None and cfg.n_mix == 2
    # K by effective-sample BIC on an extending grid, EM to its tolerance, the class's covariance floor
    assert cfg.bic_effective == "max" and cfg.bic_heldout and cfg.bic_max_states >= 25
    assert cfg.n_iter >= 300 and cfg.min_covar == 1e-4  # measured: docs/chapter4.md
    assert cfg.bic_heldout_by == "track"  # the check column leaves one training track out
    assert cfg.stiffness_max == cfg.damping_max == "rule"  # the gain tops by the pre-registered rules


def test_heldout_groups_are_the_tracks_unless_one_track(drives):
    groups, by = heldout_groups(drives.demos, TINY)
    assert by == "track" and groups == [d.meta["track_seed"] for d in drives.demos] and len(set(groups)) == 2
    assert heldout_groups(drives.demos, dataclasses.replace(TINY, bic_heldout_by="demonstration")) == \
        (None, "demonstration")
    one = [dataclasses.replace(d, meta=d.meta | {"track_seed": None}) for d in drives.demos] \
        if dataclasses.is_dataclass(drives.demos[0]) else None
    if one is not None:
        assert heldout_groups(one, TINY) == (None, "demonstration")
    with pytest.raises(ConfigError) as err:
        DriveTrainingConfig(bic_heldout_by="subject")
    assert err.value.key == "bic_heldout_by"


def test_demonstrations_come_from_expert_subjects_on_training_tracks(drives):
    seeds = TINY.track_seeds()
    assert seeds == [TINY.track_seed, TINY.track_seed + 1] and min(seeds) >= 10_000
    assert {d.meta["track_seed"] for d in drives.demos} <= set(seeds)
    assert all(d.finished and d.collisions == 0 for d in drives.demos)
    assert {d.meta["skill"] for d in drives.demos + drives.heldout} == {"expert"}
    assert {d.meta["skill"] for d in drives.pretest} == {"novice"}
    people = drives.by_subject()
    assert len([p for p in people if p.startswith("expert")]) == 2 and len(
        [p for p in people if p.startswith("novice")]) == 2


def test_thesis_form_models_and_metadata(drives, tmp_path):
    spec_path = train_from_drives(drives, tmp_path, TINY)
    spec = load_inference_spec(spec_path)
    assert load_model(spec.stiffness.models[0]).feature_names == list(LAMBDA_K)
    assert load_model(spec.damping.models[0]).feature_names == list(LAMBDA_B)
    for axis, path in (("steer", spec.setpoints.steer), ("pedal", spec.setpoints.pedal)):
        mf = load_model(path)
        assert isinstance(mf.model, HMMGMR) and mf.feature_names == [axis, f"{axis}_rate"]
        assert mf.model.weights == "thesis" and (mf.model.theta_dims, mf.model.theta_dot_dims) == ([0], [1])
    assert spec.start_prior == "occupancy" and spec.window == 5
    record = json.loads(spec_path.with_name("training.json").read_text())
    assert record["track_seeds"] == TINY.track_seeds() and record["setpoints"] == "thesis"
    assert record["n_states"] == {"lambda_K": 4, "lambda_B": 4, "lambda_theta_steer": 4, "lambda_theta_pedal": 4}
    assert not spec_path.with_name("bic.png").exists()  # a fixed K: no BIC


def test_set_points_are_seds_stable_by_default_and_every_option_is_checked(drives, tmp_path):
    spec_path = train_from_drives(drives, tmp_path, TINY)
    record = json.loads(spec_path.with_name("training.json").read_text())
    assert record["setpoint_model"] == "seds_hmm_gmr"
    table = spec_path.with_name("setpoints.md").read_text()
    for axis in ("steer", "pedal"):
        checks = record["setpoint_checks"][f"lambda_theta_{axis}"]
        assert set(checks) >= {"seds_hmm_gmr", "hmm_gmr", "gmm_seds"}
        for option in ("seds_hmm_gmr", "gmm_seds"):  # stable by construction: every start converges
            assert checks[option]["convergence"] == checks[option]["convergence"] | {"starts": 50, "converged": 50}
            assert f"| lambda_theta_{axis} | {option} | 50/50 (100.0%) |" in table
        assert checks["hmm_gmr"]["heldout"]["samples"] == sum(len(d.data["t"]) for d in drives.heldout)
        # the saved model is the stable one: each state on a contracting system through θ*
        hmm = load_model(getattr(load_inference_spec(spec_path).setpoints, axis)).model.model
        cov, mu = hmm.covars_[:, 0], hmm.means_[:, 0]
        A = cov[:, 1, 0] / cov[:, 0, 0]
        assert np.all(A < 0)
        assert np.allclose(mu[:, 1], A * (mu[:, 0] - checks["attractor"][0]), atol=1e-9)


def test_gmm_seds_option_serves_a_seds_file_and_policy_refuses_seds(drives, tmp_path):
    cfg = dataclasses.replace(TINY, setpoint_model="gmm_seds", setpoint_check_starts=0)
    spec = load_inference_spec(train_from_drives(drives, tmp_path, cfg))
    assert isinstance(load_model(spec.setpoints.steer).model, SEDS)
    assert not (tmp_path / "setpoints.md").exists()  # checks off
    for bad in ({"setpoints": "policy"}, {"setpoints": "context", "setpoint_model": "gmm_seds"},
                {"setpoint_model": "sedz"}):
        with pytest.raises(ConfigError) as err:
            DriveTrainingConfig(**bad)
        assert err.value.key == "setpoint_model"


def test_context_option_conditions_the_set_points_on_the_pose(drives, tmp_path):
    spec = load_inference_spec(train_from_drives(drives, tmp_path, dataclasses.replace(TINY, setpoints="context")))
    mf = load_model(spec.setpoints.steer)
    assert mf.feature_names == ["steer", "x", "y", "steer_rate", "vx", "vy"]
    assert (mf.model.theta_dims, mf.model.theta_dot_dims) == ([0, 1, 2], [3, 4, 5])


def test_bic_picks_k_records_the_curve_and_saves_the_png(oracle_drives, tmp_path):
    # the selection's mechanics on two tiny drives: the features' mean tau leaves an interior
    # minimum here (max, the default, picks the smallest model, K = 1, on so little data)
    cfg = dataclasses.replace(TINY, n_states=None, bic_states=(2, 5), bic_effective="mean")
    spec_path = train_from_drives(oracle_drives, tmp_path, cfg)
    for label in ("lambda_K", "lambda_B", "lambda_theta_steer", "lambda_theta_pedal"):
        mf = load_model(tmp_path / f"{label}.npz")
        bic = mf.training["bic"]
        assert {2, 5} <= set(bic["n_states"]) and len(bic["bic"]) == len(bic["n_states"])
        best = min((b, k) for k, b in zip(bic["n_states"], bic["bic"]) if b is not None)[1]
        assert bic["chosen"] == best and min(bic["n_states"]) < best < max(bic["n_states"])
        assert len(bic["heldout_ll_per_frame"]) == len(bic["n_states"]) and bic["reason"].startswith(f"K = {best}")
        assert mf.training["em"]["n_iter"] >= 1 and "converged" in mf.training["em"]
        assert (mf.model.model if isinstance(mf.model, HMMGMR) else mf.model).n_components == best
    png = spec_path.with_name("bic.png").read_bytes()
    assert png[:8] == b"\x89PNG\r\n\x1a\n"
    assert "<- chosen" in spec_path.with_name("bic.txt").read_text()


def test_too_few_demonstrations_for_k_is_a_clear_error(oracle_drives):
    X = [d.features(LAMBDA_K) for d in oracle_drives.demos]
    n = sum(len(x) for x in X)
    too_many = n // samples_needed(1, 2, len(LAMBDA_K)) + 1  # one state more than the samples support
    assert supports(X, too_many - 1, 2) is None and "samples" in supports(X, too_many, 2)
    with pytest.raises(ConfigError) as err:
        fit_skill_hmm(X, dataclasses.replace(TINY, n_states=too_many, n_mix=2), 2, "lambda_K")
    assert err.value.key == "training.demonstrations"
    assert f"K = {too_many}" in str(err.value) and "training.n_states" in str(err.value)
    # under BIC an unsupported candidate is a skipped row with its reason, the supported ones fitted
    cfg = dataclasses.replace(TINY, n_states=None, bic_states=(1, 2, 3, too_many), bic_heldout=False,
                              bic_effective="mean")
    model, result = fit_skill_hmm(X, cfg, 2, "lambda_K")
    rows = {row.n_states: row for row in result.table}
    assert "samples" in rows[too_many].error and rows[2].ok and model.n_components in (2, 3)
    with pytest.raises(ConfigError, match="bic_states"):
        DriveTrainingConfig(n_states=None, bic_states=())


def test_pretest_range_is_the_recognition_threshold_of_its_own_cohort(tmp_path):
    """s_range: pretest: experts who gave no demonstration and the pretest novices, their own ids
    and trial seeds; S_min = the balanced-error argmin of their windows, S_max their experts'
    median window; the curve in training.json and pretest.png."""
    from lbg_net.training.drive import _window_scores, pretest_ids, training_ids
    from lbg_net.training.pretest import recognition_threshold

    cfg = dataclasses.replace(TINY, s_range="pretest", calibration_runs=2)
    setup = DriveSetup(World(generate_track(TrackConfig(), 0)), max_time_s=60)
    drives = collect_drives(setup, cfg)
    assert {d.meta["skill"] for d in drives.pretest_experts} == {"expert"} and len(drives.pretest_experts) == 2
    demonstrators = {d.meta["person"] for d in drives.demos + drives.heldout}
    assert not demonstrators & {d.meta["person"] for d in drives.pretest_experts}
    ids, train = pretest_ids(cfg), training_ids(cfg)
    assert not ids["people"] & train["people"] and not ids["seeds"] & train["seeds"]
    spec_path = train_from_drives(drives, tmp_path, cfg)
    spec = load_inference_spec(spec_path)
    record = json.loads(spec_path.with_name("training.json").read_text())
    assert spec_path.with_name("pretest.png").read_bytes()[:4] == b"\x89PNG"
    for gain, label in (("stiffness", "lambda_K"), ("damping", "lambda_B")):
        e = _window_scores(tmp_path / f"{label}.npz", drives.pretest_experts, 5, "occupancy")
        n = _window_scores(tmp_path / f"{label}.npz", drives.pretest, 5, "occupancy")
        t, curve = recognition_threshold(e, n)
        m = getattr(spec, gain).modulation
        assert (m.s_min, m.s_max) == pytest.approx((t, float(np.median(e))))
        assert record["pretest"][label]["threshold"] == pytest.approx(t)
        assert record["pretest"][label]["min_error"] == pytest.approx(curve.min_error)
    assert record["people"]["pretest_expert"] == [cfg.seed + 800, cfg.seed + 801]


def test_pretest_cohort_overlapping_the_study_stops_before_anything_is_written(tmp_path):
    from lbg_net.study.runner import load_study

    config = tmp_path / "ch4_overlap.yaml"
    config.write_text("study: ch4\nsubjects: 4\ntraining: {s_range: pretest, seed: 49200}\n")
    with pytest.raises(ConfigError, match=r"ch4_overlap\.yaml: training\.seed: the pretest cohort shares 4 people "
                                          r"with the study's subjects"):
        load_study(config)
    config.write_text("study: ch4\nsubjects: 4\ntraining: {s_range: pretest}\n")
    load_study(config)  # the default training seed keeps them apart
