import math

import numpy as np
import pytest

from lbg_net.control.paths import Polyline
from lbg_net.study.metrics import (
    angular_errors,
    average_angular_error,
    average_closeness,
    average_temperature,
    completion_time,
    count_collisions,
    desired_directions_from_path,
    motion_smoothness_cost,
    normalized_motion_smoothness,
    path_length,
    rmse_to_path,
    thermal_necrosis,
    wrap_degrees,
)


def test_completion_time_and_path_length():
    t = np.linspace(2.0, 7.0, 51)
    x = np.stack([3 * (t - 2), 4 * (t - 2), np.zeros_like(t)], axis=1)
    assert completion_time(t) == pytest.approx(5.0)
    assert path_length(x) == pytest.approx(25.0)


def test_straight_line_constant_speed_is_perfectly_smooth():
    for dt in (0.02, 0.001):
        t = np.arange(0.0, 10.0, dt)
        x = np.stack([0.3 * t, -0.1 * t + 2.0, 0.05 * t], axis=1)
        assert motion_smoothness_cost(t, x) == 0.0
        assert normalized_motion_smoothness(t, x) == 1.0


def test_constant_jerk_profile_by_hand():
    # x = c t^3 / 6 on [0, T]: a = c t spans [0, cT] -> a_norm = t/T, j = 1/T,
    # integral j^2 dt = 1/T, MS = (1/T) sqrt(1/(2T)).  T = 2: MS = 0.25, N-MS = 0.75.
    t = np.linspace(0.0, 2.0, 2001)
    for c in (1.0, 50.0):  # normalisation makes it independent of the amplitude
        x = c * t**3 / 6
        assert motion_smoothness_cost(t, x) == pytest.approx(0.25, rel=1e-3)
        assert normalized_motion_smoothness(t, x) == pytest.approx(0.75, rel=1e-3)


def test_sinusoid_jerk_by_hand():
    # x = sin(w t): a = -w^2 sin -> a_norm = (1 - sin)/2, j = -(w/2) cos(w t);
    # over whole periods integral j^2 dt = (w^2/4)(T/2), MS = sqrt(w^2 T / 16) / T.
    w, T = 2 * np.pi, 3.0
    t = np.linspace(0.0, T, 30001)
    x = np.stack([np.sin(w * t), np.zeros_like(t)], axis=1)
    expected = math.sqrt(w**2 * T / 16) / T
    assert motion_smoothness_cost(t, x) == pytest.approx(expected, rel=1e-3)


def test_jerkier_motion_scores_lower():
    t = np.linspace(0.0, 5.0, 251)
    smooth = np.sin(0.5 * t)
    shaky = smooth + 0.01 * np.sin(40 * t)
    assert normalized_motion_smoothness(t, smooth) > normalized_motion_smoothness(t, shaky)
    assert 0.0 <= normalized_motion_smoothness(t, shaky) <= 1.0


def test_wrap_degrees():
    np.testing.assert_allclose(wrap_degrees([180.0, -180.0, 190.0, -190.0, 359.0, 0.0]),
                               [-180.0, -180.0, -170.0, 170.0, -1.0, 0.0])


def test_aae_known_angle_2d():
    # moving along (cos 30, sin 30) while the gesture is "right" (+x): alpha = +30
    s = np.arange(20.0)[:, None]
    x = s * np.array([np.cos(np.radians(30)), np.sin(np.radians(30))])
    np.testing.assert_allclose(angular_errors(x, [1.0, 0.0]), 30.0)
    x_down = s * np.array([np.cos(np.radians(-45)), np.sin(np.radians(-45))])
    np.testing.assert_allclose(angular_errors(x_down, [1.0, 0.0]), -45.0)
    # moving "left" against "right": 180 -> wrapped to -180, |alpha| = 180
    np.testing.assert_allclose(angular_errors(-s * np.array([1.0, 0.0]), [1.0, 0.0]), -180.0)
    assert average_angular_error(x_down, [1.0, 0.0]) == pytest.approx(45.0)


def test_aae_3d_and_per_step_desired():
    x = np.array([[0, 0, 0], [1, 0, 0], [1, 1, 0], [1, 1, 1]], dtype=float)
    desired = np.array([[1, 0, 0], [1, 0, 0], [0, 0, 1]], dtype=float)
    np.testing.assert_allclose(angular_errors(x, desired), [0.0, 90.0, 0.0], atol=1e-12)
    assert average_angular_error(x, desired) == pytest.approx(30.0)


def test_aae_skips_standstill():
    x = np.array([[0, 0], [0, 0], [1, 1]], dtype=float)
    np.testing.assert_allclose(angular_errors(x, [1.0, 0.0]), [45.0])
    assert math.isnan(average_angular_error(np.zeros((4, 2)), [1.0, 0.0]))


def test_desired_directions_from_square_path():
    square = Polyline([[0, 0], [1, 0], [1, 1], [0, 1]])
    x = np.array([[0.2, -0.1], [0.5, -0.1], [1.1, 0.5], [1.1, 0.7]])
    d = desired_directions_from_path(x, square)
    np.testing.assert_allclose(d, [[1, 0], [1, 0], [0, 1]])


def test_rmse_to_path_by_hand():
    planned = np.array([[0, 0, 0], [0, 0, 10.0]])
    drilled = np.array([[0.3, 0, 1], [0, 0.4, 2], [0, 0, 3], [np.nan, 0, 0]])
    assert rmse_to_path(drilled, planned) == pytest.approx(math.sqrt((0.09 + 0.16) / 3))


def test_average_temperature():
    assert average_temperature([40.0, 44.0, np.nan, 42.0]) == pytest.approx(42.0)


def test_thermal_necrosis():
    t = np.arange(0.0, 100.0, 1.0)
    temp = np.full(t.shape, 40.0)
    temp[10:45] = 51.0  # 35 samples: 34 s first-to-last >= 30 s at 50 degC
    res = {e.threshold_c: e for e in thermal_necrosis(t, temp)}
    assert res[50.0].exceeded and res[50.0].longest_s == pytest.approx(34.0)
    assert not res[47.0].exceeded and not res[60.0].exceeded and not res[45.0].exceeded
    temp[70] = 60.5
    assert {e.threshold_c: e for e in thermal_necrosis(t, temp)}[60.0].exceeded


def test_count_collisions_rising_edges():
    assert count_collisions([0, 0, 1, 1, 0, 1, 0, 0, 1]) == 3
    assert count_collisions([1, 1, 0, 1]) == 2
    assert count_collisions([False, np.nan, True]) == 1
    assert count_collisions([]) == 0


def test_average_closeness_valid_only():
    d = np.array([0.4, np.nan, 0.6, -1.0, 5.0, 0.5])
    assert average_closeness(d) == pytest.approx((0.4 + 0.6 + 5.0 + 0.5) / 4)
    assert average_closeness(d, range_max=3.0) == pytest.approx(0.5)
    assert average_closeness(d, valid=[1, 1, 0, 1, 1, 1], range_max=3.0) == pytest.approx(0.45)
    assert math.isnan(average_closeness([np.nan]))
