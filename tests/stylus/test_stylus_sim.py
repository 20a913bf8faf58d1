"""Lock-step guided stylus trials through the real InferenceEngine and StylusGuidance:
learned guidance adapts its gain and keeps a novice nearer the path; the trial lasts
what the operator takes (no pacing rule); zero-gain guidance is no guidance."""

import numpy as np
import pytest
import yaml

from lbg_net.guidance.inference import InferenceEngine
from lbg_net.guidance.stylus import StylusGuidance, StylusGuidanceConfig
from lbg_net.sim.operators.stylus import StylusOperator, square_task, stylus_preset
from lbg_net.training.drive import load_inference_spec
from lbg_net.training.stylus import HCRF_SPEC, HMM_SPEC
from lbg_net.trials.stylus import TrialSetup, run_guided_trial

TASK = square_task(0.05)
NOVICE = stylus_preset("novice")


def trial(mode, engine=None, seed=11, skill=NOVICE, setup=None, **guidance):
    g = StylusGuidance(StylusGuidanceConfig(mode=mode, **guidance), TASK.points)
    return run_guided_trial(TASK, skill, seed=seed, guidance=g, engine=engine, setup=setup)


def engine(models, spec):
    return InferenceEngine(load_inference_spec(models / spec))


@pytest.mark.parametrize("spec", [HMM_SPEC, HCRF_SPEC])
def test_learned_gain_follows_the_engine(tiny_models, spec):
    guided = trial("hmm" if spec == HMM_SPEC else "hcrf", engine(tiny_models, spec))
    k = guided.data["stiffness"][guided.start_index : guided.end_index]
    assert k.min() >= 0.0 and k.max() <= 222.0 and np.ptp(k) > 5.0  # it adapts


def test_hmm_guidance_reduces_novice_rmse(tiny_models):
    unguided = trial("none")
    guided = trial("hmm", engine(tiny_models, HMM_SPEC))
    assert unguided.metrics["mean_stiffness_n_m"] == 0.0
    assert guided.metrics["mean_stiffness_n_m"] > 20.0
    assert guided.metrics["rmse_mm"] < 0.8 * unguided.metrics["rmse_mm"]


def test_learned_mode_without_engine_is_unguided():
    a, b = trial("none"), trial("hmm", engine=None)
    np.testing.assert_array_equal(a.positions(), b.positions())


def test_zero_gain_guidance_is_no_guidance(tiny_models, tmp_path):
    """Negative control: the same subject and noise with a zero gain -- constant or
    learned (an eq. 10 range onto K in [0, 0]) -- traces exactly what it traces unguided."""
    unguided = trial("none")
    zero_cs = trial("constant", constant_stiffness=0.0)
    spec = yaml.safe_load((tiny_models / HMM_SPEC).read_text())
    spec["stiffness"]["modulation"]["k_max"] = 0.0
    spec["stiffness"]["models"] = [str(tiny_models / m) for m in spec["stiffness"]["models"]]
    (tmp_path / "zero.yaml").write_text(yaml.safe_dump(spec))
    zero_hmm = trial("hmm", InferenceEngine(load_inference_spec(tmp_path / "zero.yaml")))
    for other in (zero_cs, zero_hmm):
        np.testing.assert_array_equal(other.positions(), unguided.positions())
        assert other.metrics["time_s"] == unguided.metrics["time_s"]


def test_the_trial_lasts_what_the_operator_takes():
    # on schedule, the operator finishes when its plan ends whatever the guidance ...
    on_time = stylus_preset("novice", next_gesture="on_schedule")
    plan = StylusOperator(TASK, on_time, seed=11)
    for mode in ("none", "constant"):
        tr = trial(mode, skill=on_time)
        assert tr.finished
        assert tr.metrics["time_s"] == pytest.approx(plan.planned_time_s - plan.start_delay_s, abs=0.05)
    # ... while reaching each corner (the default) takes the novice longer than planned
    reach = trial("none")
    assert reach.finished and reach.metrics["time_s"] > plan.planned_time_s - plan.start_delay_s + 0.5


def test_unfinished_trial_is_cut_at_the_time_limit():
    tr = trial("none", setup=TrialSetup(max_time_s=2.0))
    assert not tr.finished and tr.metrics["finished"] == 0.0
    assert tr.data["t"][-1] == pytest.approx(2.0, abs=0.03)


def test_metrics_columns():
    tr = trial("constant")
    for key in ("time_s", "path_length_m", "n_ms", "aae_deg", "rmse_mm", "mean_hand_force_n"):
        assert np.isfinite(tr.metrics[key])
    assert tr.metrics["mean_stiffness_n_m"] == pytest.approx(118.0)
    assert 0.0 <= tr.metrics["aae_deg"] <= 180.0
    assert tr.metrics["mean_hand_force_n"] > 0.0
