"""Chapter 3: what the run-time path may read, and guidance acting only through its force.

Short trials (a few seconds of simulated drilling on the 1 mm phantom's shallow
path) and HCRFs trained for a few iterations: fast, and enough to check

* no path from the simulator's true layer reaches the guidance gain or the skill
  discrimination (the layers are poisoned where they leave the simulator; the
  gains, trajectories and scores stay bit-identical; the true-layer ablation,
  run the same way, does change);
* zero-gain guidance is no guidance (the negative control);
* a stiff guidance spring keeps the drill nearer its path (the one effect
  direction physics guarantees).
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

import lbg_net.sim.operators.drilling as operators
from lbg_net.control.modulation import CH3_DRILLING, LinearModulation
from lbg_net.guidance.drilling import (
    DrillingLbG,
    SkillModelParams,
    SkillModels,
    TrueLayerLbG,
    feature_windows,
    window_similarity,
)
from lbg_net.sim.drilling.sim import DrillingSim
from lbg_net.sim.drilling.volume import Layer
from lbg_net.sim.operators.drilling import SKILL_LEVELS, DrillTrialSetup, drilling_world, run_trial
from lbg_net.study.metrics import rmse_to_path

SETUP = DrillTrialSetup(max_time_s=3.0)
PARAMS = SkillModelParams(expert_hidden=3, resident_hidden=3, max_iter=15)


@pytest.fixture(scope="module")
def world():
    return drilling_world(1e-3, 0.0015, "shallow")


@pytest.fixture(scope="module")
def resident():
    return SKILL_LEVELS["resident"].draw(np.random.default_rng(5))


@pytest.fixture(scope="module")
def models(world):
    volume, path = world
    trials = {level: [run_trial(volume, path, SKILL_LEVELS[level].draw(np.random.default_rng(i)),
                                np.random.default_rng(100 + i), setup=SETUP) for i in range(2)]
              for level in ("expert", "resident")}
    return SkillModels(PARAMS).fit(trials["expert"], trials["resident"])


# A pretest-like range, so that the gains are large and any leak would move the drill.
STRONG = LinearModulation(s_min=-1.0, s_max=0.0, k_min=0.0, k_max=250.0)


class PoisonedLayerSim(DrillingSim):
    """The simulator with its layer outputs replaced by random layers; physics untouched."""

    rng = np.random.default_rng(1234)

    def step(self, *args, **kwargs):
        r = super().step(*args, **kwargs)
        fake = [Layer(int(v)) for v in self.rng.integers(0, len(Layer), size=2)]
        return replace(r, layer_in_contact=fake[0], layer_at_tip=fake[1])


def _trial(world, skill, guidance, seed=7):
    volume, path = world
    return run_trial(volume, path, skill, np.random.default_rng(seed), guidance=guidance, setup=SETUP)


def test_guidance_never_reads_the_true_layer(world, resident, models, monkeypatch):
    clean = _trial(world, resident, DrillingLbG(models.expert_, modulation=STRONG))
    with monkeypatch.context() as m:
        m.setattr(operators, "DrillingSim", PoisonedLayerSim)
        poisoned = _trial(world, resident, DrillingLbG(models.expert_, modulation=STRONG))
    assert not np.array_equal(clean.labels, poisoned.labels)  # the poison reached the trial
    assert clean.gain.max() > 1.0  # real guidance, not a zero gain
    np.testing.assert_array_equal(poisoned.gain, clean.gain)
    np.testing.assert_array_equal(poisoned.features, clean.features)


def test_the_true_layer_ablation_does_read_it(world, resident, models, monkeypatch):
    """The same poisoning changes the label-informed variant: the check above can see a leak."""
    clean = _trial(world, resident, TrueLayerLbG(models.expert_, modulation=STRONG))
    with monkeypatch.context() as m:
        m.setattr(operators, "DrillingSim", PoisonedLayerSim)
        poisoned = _trial(world, resident, TrueLayerLbG(models.expert_, modulation=STRONG))
    assert not np.array_equal(poisoned.gain, clean.gain)


def test_discrimination_never_reads_the_recorded_layers(world, resident, models):
    trial = _trial(world, resident, None)
    shuffled = replace(trial, labels=np.random.default_rng(0).permutation(trial.labels[::-1]))
    a, b = models.trial_scores(trial), models.trial_scores(shuffled)
    for field in ("expert_ms", "resident_ms", "segments"):
        np.testing.assert_array_equal(getattr(a, field), getattr(b, field))
    for method in ("label_vote", "sum", "threshold"):
        assert models.classify(trial, method) == models.classify(shuffled, method)


def test_zero_gain_guidance_is_no_guidance(world, resident, models):
    zero = LinearModulation(s_min=-1.0, s_max=0.0, k_min=0.0, k_max=0.0)
    free = _trial(world, resident, None)
    guided = _trial(world, resident, DrillingLbG(models.expert_, modulation=zero))
    np.testing.assert_array_equal(guided.features, free.features)
    np.testing.assert_array_equal(guided.temperature, free.temperature)
    assert guided.gain.max() == 0.0


class ConstantGain:
    def __init__(self, k: float):
        self.k = k

    def reset(self) -> None:
        pass

    def update(self, features: np.ndarray) -> float:
        return self.k


def test_a_stiff_guidance_spring_keeps_the_drill_nearer_its_path(world, resident):
    _, path = world
    skill = replace(resident, misalign_deg=6.0)  # a clearly misaligned entry
    free = _trial(world, skill, None)
    guided = _trial(world, skill, ConstantGain(250.0))
    e_free = rmse_to_path(free.position[free.in_bone], path)
    e_guided = rmse_to_path(guided.position[guided.in_bone], path)
    assert guided.guidance_n.max() > 0 and free.guidance_n.max() == 0
    assert e_guided < e_free


def test_the_thesis_range_gives_almost_no_gain(world, resident, models):
    """Eq. 15 is a log posterior in [-ln |Y|, 0]; through MS in [-2500, 0] K stays below 250 ln|Y| / 2500."""
    trial = _trial(world, resident, DrillingLbG(models.expert_, modulation=CH3_DRILLING))
    bound = 250.0 * np.log(len(models.expert_.classes_)) / 2500.0
    assert 0.0 <= trial.gain.max() <= bound + 1e-12


def test_streaming_similarity_equals_a_full_pass_over_the_window(world, resident, models):
    trial = _trial(world, resident, None)
    lbg = DrillingLbG(models.expert_)
    for i, row in enumerate(trial.features[:40]):
        ms = lbg.motion_similarity(row)
        window = trial.features[max(0, i - 4):i + 1]
        assert ms == pytest.approx(window_similarity(models.expert_, [window])[0], abs=1e-9)
    assert len(feature_windows(trial.features, 5, 5)) == len(trial.features) // 5


def test_the_surgeon_steers_back_what_it_saw_a_reaction_delay_ago(world, resident):
    _, path = world
    skill = replace(resident, misalign_deg=6.0)

    def rmse(**change):
        t = _trial(world, replace(skill, **change), None)
        return rmse_to_path(t.position[t.in_bone], path)

    blind, prompt, late = rmse(steer_gain=0.0), rmse(steer_gain=0.6, reaction_delay_s=0.0), \
        rmse(steer_gain=0.6, reaction_delay_s=1.0)
    assert prompt < blind  # steering toward the reference trajectory helps ...
    assert prompt < late  # ... less when it acts on what was seen a second ago


@pytest.mark.parametrize("field, value", [("max_time_s", 0.0), ("rate_hz", float("nan")),
                                          ("record_hz", 300.0), ("target_tolerance_m", -1.0)])
def test_trial_setup_rejects_bad_values_by_name(field, value):
    with pytest.raises(ValueError, match=field):
        DrillTrialSetup(**{field: value})
