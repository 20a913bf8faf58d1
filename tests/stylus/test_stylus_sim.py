"""Lock-step guided stylus trials: learned guidance through the real InferenceEngine and
StylusGuidance keeps a novice nearer the path than no guidance; the plan pacing and
the metrics window behave as documented."""

import numpy as np
import pytest
from lbg_net.sim.operators.stylus import StylusOperator, square_task, stylus_preset

from lbg_net.guidance.inference import InferenceEngine
from lbg_net.trials.stylus import PacedOperator, TrialSetup, run_guided_trial
from lbg_net.guidance.stylus import StylusGuidance, StylusGuidanceConfig
from lbg_net.training.drive import load_inference_spec
from lbg_net.training.stylus import HCRF_SPEC, HMM_SPEC

TASK = square_task(0.05)
NOVICE = stylus_preset("novice")


def trial(mode, engine=None, seed=11, setup=None):
    g = StylusGuidance(StylusGuidanceConfig(mode=mode), TASK.points)
    return run_guided_trial(TASK, NOVICE, seed=seed, guidance=g, engine=engine, setup=setup)


@pytest.mark.parametrize("spec", [HMM_SPEC, HCRF_SPEC])
def test_learned_guidance_reduces_novice_rmse(tiny_models, spec):
    engine = InferenceEngine(load_inference_spec(tiny_models / spec))
    unguided = trial("none")
    guided = trial("hmm" if spec == HMM_SPEC else "hcrf", engine)
    assert unguided.metrics["mean_stiffness_n_m"] == 0.0
    assert guided.metrics["mean_stiffness_n_m"] > 10.0
    assert guided.metrics["rmse_mm"] < 0.8 * unguided.metrics["rmse_mm"]
    # the gain follows the engine: it varies along the trial, within [0, 222] N/m
    k = guided.data["stiffness"][guided.start_index : guided.end_index]
    assert k.min() >= 0.0 and k.max() <= 222.0 and np.ptp(k) > 5.0


def test_learned_mode_without_engine_is_unguided():
    a, b = trial("none"), trial("hmm", engine=None)
    np.testing.assert_array_equal(a.positions(), b.positions())


def test_unpaced_trial_lasts_the_plan_and_paced_one_longer_when_off_path():
    open_loop = trial("none")
    plan = StylusOperator(TASK, NOVICE, seed=11)
    # metrics window: first gesture start to the end of the plan (50 Hz samples)
    assert open_loop.finished
    assert open_loop.metrics["time_s"] == pytest.approx(
        plan.end_time_s - plan.start_delay_s, abs=0.03
    )
    paced = trial("none", setup=TrialSetup(pace_error_m=0.005))
    assert paced.metrics["time_s"] > open_loop.metrics["time_s"] + 0.5
    rate = paced.data["plan_rate"]
    assert rate.min() >= 0.2 and rate.max() <= 1.0


def test_paced_operator_at_rate_one_is_the_operator():
    a, b = StylusOperator(TASK, NOVICE, seed=3), PacedOperator(TASK, NOVICE, seed=3)
    for t in np.linspace(0, 4, 50):
        np.testing.assert_array_equal(a.reference(t), b.reference(t))
        assert a.gesture_at(t) == b.gesture_at(t)
    half = PacedOperator(TASK, NOVICE, seed=3)
    half.rate = 0.5
    half.plan_time(0.0)
    assert half.plan_time(2.0) == pytest.approx(1.0)
    np.testing.assert_array_equal(half.reference(2.0), a.reference(1.0))


def test_metrics_columns():
    tr = trial("constant")
    for key in ("time_s", "path_length_m", "n_ms", "aae_deg", "rmse_mm"):
        assert np.isfinite(tr.metrics[key])
    assert tr.metrics["mean_stiffness_n_m"] == pytest.approx(118.0)
    assert 0.0 <= tr.metrics["aae_deg"] <= 180.0
