"""StylusRenderer against hand-computed forces: f = -K (x - x_d) - B v, x_d the closest
path point, faded after expiry, clamped to min(force_limit, device peak)."""

import math

import numpy as np
import pytest

from lbg_net.control.limits import StylusLimits
from lbg_net.control.stylus_render import StylusRenderer
from lbg_net.bus.messages import StylusImpedanceCommand

X_AXIS_PATH = ((0.0, 0.0, 0.0), (0.1, 0.0, 0.0))


def command(path=X_AXIS_PATH, k=100.0, b=0.0, limit=3.3, stamp=0.0, valid_for=math.inf):
    return StylusImpedanceCommand(seq=1, stamp_s=stamp, stiffness=k, damping=b, force_limit=limit,
                                  valid_until_s=stamp + valid_for, path_m=tuple(np.ravel(path)))


def rendered(cmd, x, v=(0.0, 0.0, 0.0), now=1.0, received=0.0, limits=StylusLimits(), fade_s=0.02):
    r = StylusRenderer(limits, fade_s)
    r.set_command(cmd, received)
    return r.force(np.array(x, float), np.array(v, float), now)


def test_no_command_renders_nothing():
    r = StylusRenderer()
    assert np.array_equal(r.force(np.array([0.01, 0.02, 0.0]), np.zeros(3), 0.0), np.zeros(3))
    assert not r.has_command


def test_point_on_the_path_gets_no_force():
    assert np.allclose(rendered(command(), (0.03, 0.0, 0.0)), 0.0, atol=1e-15)


def test_point_off_the_path_is_pulled_back_perpendicular():
    # x_d = (0.05, 0, 0); f = -100 * (0, 0.01, 0)
    assert np.allclose(rendered(command(), (0.05, 0.01, 0.0)), (0.0, -1.0, 0.0), atol=1e-12)


def test_point_beyond_the_end_is_pulled_to_the_end_vertex():
    # x_d = (0.1, 0, 0); f = -100 * (0.02, 0, 0.01) = (-2, 0, -1), |f| = 2.24 < 3.3
    assert np.allclose(rendered(command(), (0.12, 0.0, 0.01)), (-2.0, 0.0, -1.0), atol=1e-12)


def test_closest_point_at_a_corner_of_a_square():
    square = ((0, 0.05, 0), (0, 0, 0), (0.05, 0, 0))  # down then right
    # (0.01, 0.005, 0): 5 mm from the lower edge, 10 mm from the vertical one
    assert np.allclose(rendered(command(square), (0.01, 0.005, 0.0)), (0.0, -0.5, 0.0), atol=1e-12)


def test_damping_opposes_velocity():
    f = rendered(command(b=2.0), (0.05, 0.01, 0.0), v=(0.1, 0.0, -0.05))
    assert np.allclose(f, (-0.2, -1.0, 0.1), atol=1e-12)


def test_force_clamped_to_command_limit_keeping_direction():
    # raw = -100 * (0, 0.04, 0.03) = (0, -4, -3), |raw| = 5 -> scaled to 1.0
    f = rendered(command(limit=1.0), (0.05, 0.04, 0.03))
    assert np.allclose(f, (0.0, -0.8, -0.6), atol=1e-12)


def test_force_clamped_to_device_peak_when_command_asks_more():
    f = rendered(command(limit=50.0), (0.05, 0.04, 0.03))  # Phantom Omni peak 3.3 N
    assert np.allclose(f, (0.0, -4 * 3.3 / 5, -3 * 3.3 / 5), atol=1e-12)
    f = rendered(command(limit=50.0), (0.05, 0.04, 0.03), limits=StylusLimits(force_peak=2.0, force_continuous=0.5))
    assert math.isclose(np.linalg.norm(f), 2.0)


def test_stiffness_and_damping_clamped_to_device_limits():
    # K 1000 -> 222 N/m; B 10 -> 2 N s/m (Phantom defaults)
    f = rendered(command(k=1000.0, b=10.0), (0.05, 0.001, 0.0), v=(0.0, 0.0, 0.1))
    assert np.allclose(f, (0.0, -0.222, -0.2), atol=1e-12)


def test_fade_after_validity_measured_from_receipt():
    # stamped 10 s on the sender's clock, valid 0.1 s; received at 100 s locally
    cmd = command(stamp=10.0, valid_for=0.1)
    r = StylusRenderer(StylusLimits(), fade_s=0.02)
    r.set_command(cmd, 100.0)
    x, v = np.array([0.05, 0.01, 0.0]), np.zeros(3)
    assert np.allclose(r.force(x, v, 100.09), (0, -1.0, 0))     # still valid
    assert np.allclose(r.force(x, v, 100.11), (0, -0.5, 0))     # half-way through the 20 ms fade
    assert np.allclose(r.force(x, v, 100.115), (0, -0.25, 0))
    assert np.array_equal(r.force(x, v, 100.13), np.zeros(3))   # faded out
    r.set_command(command(stamp=20.0, valid_for=0.1), 100.2)    # a new command restores it
    assert np.allclose(r.force(x, v, 100.25), (0, -1.0, 0))


def test_nan_path_rejected_and_previous_command_kept():
    r = StylusRenderer()
    bad = command(path=((0.0, 0.0, 0.0), (math.nan, 0.0, 0.0)))
    with pytest.raises(ValueError, match="finite"):
        r.set_command(bad, 0.0)
    assert np.array_equal(r.force(np.array([0.05, 0.01, 0.0]), np.zeros(3), 1.0), np.zeros(3))
    r.set_command(command(), 0.0)
    with pytest.raises(ValueError):
        r.set_command(bad, 0.5)
    assert np.allclose(r.force(np.array([0.05, 0.01, 0.0]), np.zeros(3), 1.0), (0, -1.0, 0))


@pytest.mark.parametrize("flat", [(), (0.0, 0.0), (0.0, 0.0, 0.0, 1.0)])
def test_path_of_wrong_length_rejected(flat):
    cmd = StylusImpedanceCommand(seq=1, stamp_s=0.0, stiffness=1.0, damping=0.0, force_limit=1.0,
                                 valid_until_s=1.0, path_m=flat)
    with pytest.raises(ValueError, match="path_m"):
        StylusRenderer().set_command(cmd, 0.0)


def test_nan_state_renders_zero_never_nan():
    r = StylusRenderer()
    r.set_command(command(b=1.0), 0.0)
    for x, v in [((math.nan, 0, 0), (0, 0, 0)), ((0.05, 0.01, 0), (0, math.inf, 0))]:
        f = r.force(np.array(x, float), np.array(v, float), 1.0)
        assert np.array_equal(f, np.zeros(3))


def test_single_point_path_is_a_spring_to_that_point():
    f = rendered(command(path=((0.01, 0.02, 0.03),), k=50.0), (0.0, 0.0, 0.0))
    assert np.allclose(f, (0.5, 1.0, 1.5), atol=1e-12)
