import itertools
import math

import numpy as np
import pytest

from lbg_net.control.laws import (
    AxisImpedance,
    AxisGains,
    AxisReading,
    ObstacleView,
    WheelPedalObservation,
    WheelPedalReference,
    ObstacleScaling,
    VicMode,
    mg_vic_pedal,
    mg_vic_steering,
    path_guidance,
    sg_vic_pedal,
    sg_vic_steering,
    speed_of,
    vic,
    wheel_pedal_guidance,
)
from lbg_net.control.limits import AxisLimits, StylusLimits
from lbg_net.control.paths import Polyline

WIDE = AxisLimits(k_max=1e6, b_max=1e6, force_max=1e6)
SCALING = ObstacleScaling(lateral_floor=0.05, range_max=3.0)
PI = math.pi


def test_vic_eq24_by_hand():
    r = vic(0.3, 0.1, 0.5, 0.2, k=2.0, b=0.5, limits=WIDE)
    assert r.force == pytest.approx(-2 * 0.2 - 0.5 * 0.3)
    assert (r.stiffness, r.damping, r.setpoint, r.setpoint_rate) == (2.0, 0.5, 0.1, 0.2)
    assert not r.saturated


def test_vic_force_and_gain_limits():
    r = vic(0.3, 0.1, 0.5, 0.2, k=2.0, b=0.5, limits=AxisLimits(1.0, 0.1, 0.1))
    assert (r.stiffness, r.damping) == (1.0, 0.1)
    assert r.force == -0.1 and r.saturated


def test_sg_vic_steering_eq35_by_hand():
    r = sg_vic_steering(0.2, 0.0, k_lbg=0.1, d=1.0, phi=PI / 6, limits=WIDE, scaling=SCALING)
    assert r.stiffness == pytest.approx(0.1 / (1.0 * 0.5))
    assert r.force == pytest.approx(-0.2 * 0.2)
    assert r.damping == 0.0


@pytest.mark.parametrize("d, phi", [(0.0, PI / 6), (2.0, 0.0), (0.0, 0.0), (0.01, 0.1)])
def test_sg_vic_steering_singular_denominator_is_floored(d, phi):
    # d sin(phi) <= 0.05 in every case -> scale 1/0.05 = 20
    r = sg_vic_steering(0.2, 0.0, 0.1, d, phi, WIDE, SCALING)
    assert r.stiffness == pytest.approx(2.0)
    assert r.force == pytest.approx(-0.4)


def test_sg_vic_steering_floor_then_gain_saturation():
    r = sg_vic_steering(0.2, 0.0, 0.1, 0.0, 0.0, AxisLimits(1.0, 1.0, 10.0), SCALING)
    assert r.stiffness == 1.0 and r.force == pytest.approx(-0.2) and r.saturated


@pytest.mark.parametrize("phi", [PI / 2 - 1e-9, PI / 2, PI, -PI / 2])
def test_sg_vic_steering_beside_or_behind(phi):
    r = sg_vic_steering(0.2, 0.0, 0.1, 2.0, phi, WIDE, SCALING)
    assert r.stiffness == pytest.approx(0.1 / 2.0)


def test_sg_vic_steering_signed_angle_uses_magnitude():
    a = sg_vic_steering(0.2, 0.0, 0.1, 1.0, -PI / 6, WIDE, SCALING)
    assert a.stiffness == pytest.approx(0.2)


@pytest.mark.parametrize("d, phi", [(math.nan, 0.3), (5.0, 0.3), (-1.0, 0.3), (1.0, math.nan),
                                    (math.inf, 0.3)])
def test_sg_vic_steering_no_obstacle_uses_range_max(d, phi):
    r = sg_vic_steering(0.2, 0.0, 0.3, d, phi, WIDE, SCALING)
    assert r.stiffness == pytest.approx(0.3 / 3.0)
    assert r.force == pytest.approx(-0.1 * 0.2)


def test_sg_vic_pedal_eq36_by_hand():
    r = sg_vic_pedal(0.3, 0.1, k_lbg=2.0, speed=1.5, d=1.0, phi=PI / 3, limits=WIDE,
                     scaling=SCALING)
    assert r.stiffness == pytest.approx(2.0 * 1.5 * 0.5)
    assert r.force == pytest.approx(-1.5 * 0.2)


@pytest.mark.parametrize("d", [0.0, 1.0, math.nan])
def test_sg_vic_pedal_zero_speed_is_zero(d):
    r = sg_vic_pedal(0.3, 0.1, 2.0, 0.0, d, 0.0, WIDE, SCALING)
    assert r.stiffness == 0.0 and r.force == 0.0


@pytest.mark.parametrize("phi", [PI / 2, 2.0, -2.5])
def test_sg_vic_pedal_beside_or_receding_gives_no_gain(phi):
    r = sg_vic_pedal(0.3, 0.1, 2.0, 1.5, 1.0, phi, WIDE, SCALING)
    assert r.stiffness == pytest.approx(0.0, abs=1e-12)


def test_sg_vic_pedal_without_obstacle_configurable():
    assert sg_vic_pedal(0.3, 0.1, 2.0, 1.5, math.nan, 0.0, WIDE, SCALING).stiffness == 0.0
    full = ObstacleScaling(pedal_without_obstacle=1.0)
    assert sg_vic_pedal(0.3, 0.1, 2.0, 1.5, math.nan, 0.0, WIDE, full).stiffness == 3.0


def test_mg_vic_steering_eq37_by_hand():
    r = mg_vic_steering(0.2, 0.0, 0.4, 0.1, k_lbg=0.1, b_lbg=0.05, d=1.0, phi=PI / 6,
                        limits=WIDE, scaling=SCALING)
    assert (r.stiffness, r.damping) == (pytest.approx(0.2), pytest.approx(0.1))
    assert r.force == pytest.approx(-0.2 * 0.2 - 0.1 * 0.3)


def test_mg_vic_steering_singular_with_damping_limit():
    r = mg_vic_steering(0.2, 0.0, 0.4, 0.1, 0.1, 0.05, 0.0, 0.0, WIDE, SCALING)
    assert r.force == pytest.approx(-2.0 * 0.2 - 1.0 * 0.3)
    r = mg_vic_steering(0.2, 0.0, 0.4, 0.1, 0.1, 0.05, 0.0, 0.0, AxisLimits(10, 0.5, 10), SCALING)
    assert r.damping == 0.5 and r.saturated
    assert r.force == pytest.approx(-2.0 * 0.2 - 0.5 * 0.3)


def test_mg_vic_pedal_eq38_by_hand():
    r = mg_vic_pedal(0.3, 0.1, -0.2, 0.0, k_lbg=2.0, b_lbg=1.0, speed=1.5, d=1.0, phi=PI / 3,
                     limits=WIDE, scaling=SCALING)
    assert (r.stiffness, r.damping) == (pytest.approx(1.5), pytest.approx(0.75))
    assert r.force == pytest.approx(-1.5 * 0.2 - 0.75 * (-0.2))
    z = mg_vic_pedal(0.3, 0.1, -0.2, 0.0, 2.0, 1.0, 0.0, 1.0, PI / 3, WIDE, SCALING)
    assert (z.stiffness, z.damping, z.force) == (0.0, 0.0, 0.0)


def test_nan_inputs():
    # state NaN: gain kept for the command, its term dropped from the force
    r = vic(math.nan, 0.1, 0.5, 0.2, 2.0, 0.5, WIDE)
    assert r.stiffness == 2.0 and r.force == pytest.approx(-0.5 * 0.3)
    # set-point NaN: its gain is zeroed, set-point reported as 0
    r = vic(0.3, math.nan, 0.5, 0.2, 2.0, 0.5, WIDE)
    assert r.stiffness == 0.0 and r.setpoint == 0.0 and r.force == pytest.approx(-0.15)
    r = vic(0.3, 0.1, 0.5, math.nan, 2.0, 0.5, WIDE)
    assert r.damping == 0.0 and r.setpoint_rate == 0.0 and r.force == pytest.approx(-0.4)
    # gain NaN -> 0
    r = sg_vic_steering(0.2, 0.0, math.nan, 1.0, 0.3, WIDE, SCALING)
    assert r.stiffness == 0.0 and r.force == 0.0
    assert sg_vic_pedal(0.3, 0.1, 2.0, math.nan, 1.0, 0.0, WIDE, SCALING).stiffness == 0.0


def test_no_nan_ever_leaves_a_law():
    specials = [0.0, 0.3, -1.0, math.nan, math.inf, -math.inf, 1e308]
    lim = AxisLimits(5.0, 1.0, 2.0)
    for th, th_hat, k, d, phi in itertools.product(specials, repeat=5):
        for r in (sg_vic_steering(th, th_hat, k, d, phi, lim),
                  mg_vic_pedal(th, th_hat, th, th_hat, k, k, d, d, phi, lim)):
            vals = (r.stiffness, r.damping, r.setpoint, r.setpoint_rate, r.force)
            assert all(math.isfinite(v) for v in vals)
            assert 0.0 <= r.stiffness <= 5.0 and 0.0 <= r.damping <= 1.0
            assert abs(r.force) <= 2.0


def test_render_matches_law_force():
    r = mg_vic_steering(0.2, 0.0, 0.4, 0.1, 0.1, 0.05, 1.0, PI / 6, WIDE, SCALING)
    assert r.render(0.2, 0.4, 1e6) == pytest.approx(r.force)
    assert r.render(math.nan, 0.1, 1e6) == 0.0
    assert AxisImpedance.zero(0.5).render(1.0, 1.0, 1.0) == 0.0


def test_speed_of():
    assert speed_of([3.0, 4.0]) == 5.0
    assert speed_of(-2.0) == 2.0
    assert math.isnan(speed_of([1.0, math.nan]))


PATH = Polyline([[0, 0, 0], [1, 0, 0], [1, 1, 0]])


def test_path_guidance_eq9_by_hand():
    r = path_guidance([0.5, 0.3, 0.1], PATH, k=10.0)
    np.testing.assert_allclose(r.target, [0.5, 0.0, 0.0])
    np.testing.assert_allclose(r.force, [0.0, -3.0, -1.0])
    assert r.stiffness == 10.0 and not r.saturated and r.segment == 0
    assert r.distance == pytest.approx(math.sqrt(0.1))


def test_path_guidance_saturates_gain_then_force():
    r = path_guidance([0.5, 0.3, 0.1], PATH, k=300.0, limits=StylusLimits())
    assert r.stiffness == 222.0 and r.saturated
    assert np.linalg.norm(r.force) == pytest.approx(3.3)
    np.testing.assert_allclose(r.force / 3.3, [0.0, -0.3, -0.1] / np.sqrt(0.1))


def test_path_guidance_nan():
    r = path_guidance([math.nan, 0.0, 0.0], PATH, k=10.0)
    assert not r.valid and r.stiffness == 0.0
    np.testing.assert_array_equal(r.force, np.zeros(3))
    r = path_guidance([0.5, 0.3, 0.1], PATH, k=math.nan)
    np.testing.assert_array_equal(r.force, np.zeros(3))
    assert r.valid


def test_wheel_pedal_dispatch():
    obs = WheelPedalObservation(AxisReading(0.2, 0.4), AxisReading(0.3, -0.2), ObstacleView(1.0, PI / 6, True), 1.5)
    ref = WheelPedalReference(AxisReading(0.0, 0.1), AxisReading(0.1, 0.0))
    gains = AxisGains(0.1, 0.05)
    args = (obs, ref, gains, gains, WIDE, WIDE, SCALING)
    none = wheel_pedal_guidance(VicMode.NONE, *args)
    assert none.steering.force == 0.0 and none.pedal.stiffness == 0.0
    sg = wheel_pedal_guidance("sg_vic", *args)
    assert sg.steering == sg_vic_steering(0.2, 0.0, 0.1, 1.0, PI / 6, WIDE, SCALING, 0.1)
    assert sg.pedal.damping == 0.0
    mg = wheel_pedal_guidance("mg_vic", *args)
    assert mg.pedal == mg_vic_pedal(0.3, 0.1, -0.2, 0.0, 0.1, 0.05, 1.5, 1.0, PI / 6,
                                    WIDE, SCALING)
    plain = wheel_pedal_guidance("vic", *args)
    assert plain.steering.force == pytest.approx(-0.1 * 0.2 - 0.05 * 0.3)
    # per-axis gains reach their own axis only
    split = wheel_pedal_guidance("vic", obs, ref, AxisGains(0.1, 0.05), AxisGains(0.0), WIDE, WIDE, SCALING)
    assert split.pedal.stiffness == 0.0 and split.steering.stiffness == pytest.approx(0.1)


def test_path_guidance_optional_damping():
    r = path_guidance([0.5, 0.3, 0.1], PATH, k=5.0, velocity=[0.1, 0.0, 0.2], b=2.0)
    np.testing.assert_allclose(r.force, [-0.2, -1.5, -0.5 - 0.4])
    assert r.damping == 2.0 and not r.saturated
    r = path_guidance([0.5, 0.3, 0.1], PATH, k=5.0, velocity=[math.nan, 0.0, 0.0], b=2.0)
    np.testing.assert_allclose(r.force, [0.0, -1.5, -0.5])
    r = path_guidance([0.5, 0.3, 0.1], PATH, k=5.0, velocity=[0.1, 0.0, 0.2], b=50.0)
    assert r.damping == StylusLimits().b_max and r.saturated


def test_commands_survive_the_wire_codec():
    from lbg_net.control.laws import axis_command, stylus_command
    from lbg_net.bus.messages import decode, encode

    imp = mg_vic_steering(0.2, 0.0, 0.4, 0.1, 0.1, 0.05, 1.0, PI / 6, WIDE, SCALING)
    cmd = decode(encode(axis_command(imp, "steer", 2.0, seq=3, stamp_s=1.0, valid_until_s=1.1)))
    assert (cmd.stiffness, cmd.damping, cmd.setpoint_rad, cmd.setpoint_rate_rad_s) == (
        imp.stiffness, imp.damping, imp.setpoint, imp.setpoint_rate)
    res = path_guidance([0.5, 0.3, 0.1], PATH, k=10.0)
    piece = PATH.local_piece([0.5, 0.3, 0.1])
    scmd = decode(encode(stylus_command(res, piece, StylusLimits(), seq=1, stamp_s=1.0,
                                        valid_until_s=1.1)))
    assert scmd.stiffness == 10.0 and scmd.force_limit == 3.3
    np.testing.assert_allclose(np.reshape(scmd.path_m, (-1, 3)), piece)


def test_invalid_reading_is_not_an_obstacle_at_range():
    s, ref = AxisReading(0.2), WheelPedalReference()
    k = AxisGains(0.3)
    # an invalid reading carries distance = range and angle 0: must not floor the denominator
    blind = WheelPedalObservation(s, s, ObstacleView(3.0, 0.0, valid=False), 1.0)
    out = wheel_pedal_guidance("sg_vic", blind, ref, k, k, WIDE, WIDE, SCALING)
    assert out.steering.stiffness == pytest.approx(0.3 / 3.0)
    assert out.pedal.stiffness == 0.0
    seen = WheelPedalObservation(s, s, ObstacleView(3.0, 0.0, valid=True), 1.0)
    head_on = wheel_pedal_guidance("sg_vic", seen, ref, k, k, WIDE, WIDE, SCALING)
    assert head_on.steering.stiffness == pytest.approx(0.3 / 0.05)