"""FeatureSampler: each named feature read from the field the table in
lbg_net.guidance.features documents, in the model's order, and stylus acceleration
as the difference of consecutive velocities over the period (past data only)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from lbg_net.bus import messages as m
from lbg_net.errors import ConfigError
from lbg_net.guidance.features import FEATURES, FeatureSampler

WHEEL = m.WheelPedalState(seq=1, stamp_s=0.0, steer_rad=0.1, steer_rate_rad_s=-0.2, pedal_rad=0.3,
                          pedal_rate_rad_s=0.4, steer_torque_nm=9.0, pedal_torque_nm=9.0, fault=0)
ROBOT = m.RobotState(seq=1, stamp_s=0.0, x_m=1.5, y_m=-2.0, heading_rad=0.5, linear_m_s=-0.3, angular_rad_s=0.7,
                     wheel_left_rad_s=9.0, wheel_right_rad_s=9.0, collisions=0)
ECHO = m.UltrasonicReading(seq=1, stamp_s=0.0, distance_m=0.8, angle_rad=0.2, range_m=3.0, valid=True)


def stylus(v):
    return m.StylusState(seq=1, stamp_s=0.0, position_m=(0.01, 0.02, 0.03), velocity_m_s=v, force_n=(9.0, 9.0, 9.0),
                         buttons=0, fault=0)


EXPECTED = {"steer": 0.1, "steer_rate": -0.2, "pedal": 0.3, "pedal_rate": 0.4, "x": 1.5, "y": -2.0, "heading": 0.5,
            "speed": 0.3, "vx": -0.3 * math.cos(0.5), "vy": -0.3 * math.sin(0.5), "angular": 0.7,
            "distance": 0.8, "angle": 0.2, "px": 0.01, "py": 0.02, "pz": 0.03,
            "vx_s": 0.1, "vy_s": -0.1, "vz_s": 0.2}


def test_every_feature_in_the_models_order():
    names = tuple(n for n in reversed(list(EXPECTED)))   # an order unlike the sources'
    s = FeatureSampler(names, period_s=0.02)
    x = s.sample({"wheel": WHEEL, "robot": ROBOT, "echo": ECHO, "stylus": stylus((0.1, -0.1, 0.2))})
    np.testing.assert_allclose(x, [EXPECTED[n] for n in names], rtol=0, atol=1e-15)
    assert set(EXPECTED) | {"ax_s", "ay_s", "az_s"} == set(FEATURES)


def test_stylus_acceleration_is_the_velocity_difference_over_the_period():
    s = FeatureSampler(("ax_s", "vz_s", "az_s", "ay_s"), period_s=0.01)
    first = s.sample({"stylus": stylus((0.1, -0.1, 0.2))})
    np.testing.assert_array_equal(first, [0.0, 0.2, 0.0, 0.0])   # no past velocity yet
    second = s.sample({"stylus": stylus((0.2, -0.1, 0.1))})
    np.testing.assert_allclose(second, [10.0, 0.1, -10.0, 0.0], atol=1e-12)
    s.reset()
    np.testing.assert_array_equal(s.sample({"stylus": stylus((5.0, 5.0, 5.0))})[[0, 2, 3]], 0.0)


def test_an_invalid_echo_reads_as_its_range_and_no_angle():
    bad = m.UltrasonicReading(seq=1, stamp_s=0.0, distance_m=0.1, angle_rad=0.4, range_m=3.0, valid=False)
    np.testing.assert_array_equal(FeatureSampler(("angle", "distance")).sample({"echo": bad}), [0.0, 3.0])


def test_a_missing_source_gives_none_and_unknown_names_are_refused():
    s = FeatureSampler(("steer", "x"))
    assert s.sources == ["robot", "wheel"]
    assert s.sample({"wheel": WHEEL}) is None
    with pytest.raises(ConfigError, match="unknown feature 'nope'"):
        FeatureSampler(("steer", "nope"))


def test_each_sample_is_a_new_array():
    s = FeatureSampler(("steer",))
    a = s.sample({"wheel": WHEEL})
    a[0] = 99.0
    assert s.sample({"wheel": WHEEL})[0] == 0.1
