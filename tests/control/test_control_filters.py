import math

import numpy as np
import pytest

from lbg_net.control.filters import MovingAverage, moving_average
from lbg_net.errors import ConfigError


def test_three_point_window_by_hand():
    f = MovingAverage(3)
    assert [f.push(x) for x in (3.0, 6.0, 9.0, 12.0, 0.0)] == [3.0, 4.5, 6.0, 9.0, 7.0]
    assert f.count == 3


def test_five_point_window():
    f = MovingAverage(5)
    out = [f.push(float(x)) for x in range(1, 8)]
    np.testing.assert_allclose(out, [1, 1.5, 2, 2.5, 3, 4, 5])


def test_reset_and_initial_value():
    f = MovingAverage(3, initial=7.0)
    assert f.value == 7.0
    f.push(1.0)
    f.reset()
    assert f.value == 7.0 and f.count == 0
    assert f.push(4.0) == 4.0


def test_non_finite_rejected_output_never_nan():
    f = MovingAverage(3)
    assert f.push(math.nan) == 0.0
    f.push(2.0)
    assert f.push(math.inf) == 2.0
    assert f.rejected == 2


def test_vector_samples():
    f = MovingAverage(2)
    f.push(np.array([1.0, 10.0]))
    np.testing.assert_allclose(f.push(np.array([3.0, 20.0])), [2.0, 15.0])
    with pytest.raises(ValueError):
        f.push(np.array([1.0, 2.0, 3.0]))


def test_batch_equals_streaming():
    rng = np.random.default_rng(0)
    x = rng.normal(size=50)
    f = MovingAverage(5)
    np.testing.assert_allclose(moving_average(x, 5), [f.push(v) for v in x])


@pytest.mark.parametrize("w", [0, -1, 2.5, True])
def test_bad_window(w):
    with pytest.raises(ConfigError):
        MovingAverage(w)
