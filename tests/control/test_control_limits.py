import math

import numpy as np
import pytest

from lbg_net.control.limits import (
    PHANTOM_OMNI,
    AxisLimits,
    StylusLimits,
    clamp_force_vector,
    clamp_gain,
    clamp_scalar_force,
)
from lbg_net.errors import ConfigError


def test_thesis_defaults():
    assert PHANTOM_OMNI.force_peak == 3.3
    assert PHANTOM_OMNI.force_continuous == 0.88
    assert PHANTOM_OMNI.k_max == 222.0


def test_gain_clamp():
    assert clamp_gain(300.0, 222.0) == 222.0
    assert clamp_gain(-5.0, 222.0) == 0.0
    assert clamp_gain(math.nan, 222.0) == 0.0
    assert clamp_gain(math.inf, 222.0) == 0.0


def test_scalar_force_clamp():
    lim = AxisLimits(k_max=5.0, b_max=1.0, force_max=2.0)
    assert lim.clamp_force(3.0) == 2.0
    assert lim.clamp_force(-3.0) == -2.0
    assert lim.clamp_force(1.5) == 1.5
    assert lim.clamp_force(math.nan) == 0.0
    assert clamp_scalar_force(-math.inf, 2.0) == 0.0


def test_vector_clamp_keeps_direction():
    f = clamp_force_vector([3.0, 4.0, 0.0], 3.3)
    np.testing.assert_allclose(f, [3.3 * 0.6, 3.3 * 0.8, 0.0])
    np.testing.assert_allclose(clamp_force_vector([0.3, 0.4, 0.0], 3.3), [0.3, 0.4, 0.0])
    np.testing.assert_array_equal(PHANTOM_OMNI.clamp_force([1.0, math.nan, 0.0]), np.zeros(3))


def test_invalid_limits():
    with pytest.raises(ConfigError):
        AxisLimits(k_max=-1.0, b_max=1.0, force_max=1.0)
    with pytest.raises(ConfigError):
        AxisLimits(k_max=1.0, b_max=math.nan, force_max=1.0)
    with pytest.raises(ConfigError):
        StylusLimits(force_peak=1.0, force_continuous=2.0)


def test_stylus_as_axis():
    ax = PHANTOM_OMNI.axis()
    assert (ax.k_max, ax.force_max) == (222.0, 3.3)
