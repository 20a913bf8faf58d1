import math

import numpy as np
import pytest

from lbg_net.control.modulation import (
    CH2_GESTURE,
    CH3_DRILLING,
    CS_HG_STIFFNESS_N_PER_M,
    GainMode,
    GainSchedule,
    LinearModulation,
)
from lbg_net.errors import ConfigError


def test_endpoints_follow_thesis_direction():
    # eq. 10: S = S_max (like the expert) -> K_min; S = S_min -> K_max.
    assert CH2_GESTURE(0.0) == 0.0
    assert CH2_GESTURE(-400.0) == 222.0
    assert CH3_DRILLING(0.0) == 0.0
    assert CH3_DRILLING(-2500.0) == 250.0


def test_midpoint_and_general_formula():
    m = LinearModulation(s_min=-10.0, s_max=10.0, k_min=5.0, k_max=25.0)
    # by hand: (25-5)/(-10-10) * (S-10) + 5 = -(S-10) + 5
    assert m(0.0) == pytest.approx(15.0)
    assert m(4.0) == pytest.approx(11.0)
    assert CH2_GESTURE(-100.0) == pytest.approx(55.5)
    assert m.slope == pytest.approx(-1.0)


def test_clamped_outside_domain():
    assert CH2_GESTURE(-1e6) == 222.0
    assert CH2_GESTURE(50.0) == 0.0


@pytest.mark.parametrize("bad", [math.nan, -math.inf, math.inf])
def test_non_finite_maps_to_minimum_similarity_gain(bad):
    assert CH2_GESTURE(bad) == 222.0


def test_array_input_keeps_shape_and_never_nan():
    s = np.array([[-400.0, np.nan], [-200.0, 0.0]])
    k = CH2_GESTURE(s)
    assert k.shape == (2, 2)
    np.testing.assert_allclose(k, [[222.0, 222.0], [111.0, 0.0]])
    assert isinstance(CH2_GESTURE(-200.0), float)


@pytest.mark.parametrize("args", [(0.0, 0.0, 0.0, 1.0), (1.0, 0.0, 0.0, 1.0),
                                  (-1.0, 0.0, 2.0, 1.0), (-1.0, 0.0, -1.0, 1.0),
                                  (-1.0, math.nan, 0.0, 1.0)])
def test_bad_ranges_rejected(args):
    with pytest.raises(ConfigError):
        LinearModulation(*args)


def test_schedule_modes():
    assert GainSchedule(GainMode.NONE).update(-400.0) == 0.0
    assert GainSchedule("constant").update(-400.0) == CS_HG_STIFFNESS_N_PER_M == 118.0
    with pytest.raises(ConfigError):
        GainSchedule(GainMode.ADAPTIVE)


def test_schedule_adaptive_filters_modulated_gain():
    sched = GainSchedule(GainMode.ADAPTIVE, CH2_GESTURE, window=3)
    # gains 222, 111, 0, 0 -> running means 222, 166.5, 111, 37
    out = [sched.update(s) for s in (-400.0, -200.0, 0.0, 0.0)]
    np.testing.assert_allclose(out, [222.0, 166.5, 111.0, 37.0])
    sched.reset()
    assert sched.update(0.0) == 0.0


def test_scalar_and_array_paths_agree():
    s = np.concatenate([np.linspace(-3000, 100, 157), [np.nan, np.inf, -np.inf]])
    k_arr = CH3_DRILLING(s)
    k_scalar = [CH3_DRILLING(float(v)) for v in s]
    np.testing.assert_allclose(k_arr, k_scalar, rtol=0, atol=1e-12)
    assert CH3_DRILLING(np.float32(-1250.0)) == pytest.approx(125.0)
    assert CH3_DRILLING(-1250) == pytest.approx(125.0)
