"""Simulated stylus, eq. 3: f_h + f_hg = M a + D v, against its analytic solution."""

import math

import numpy as np
import pytest
from lbg_net.devices.phantom.sim import SimStylus, SimStylusParams

from lbg_net.bus.config import build
from lbg_net.errors import ConfigError
from lbg_net.bus.messages import StylusImpedanceCommand

M, D = 0.08, 1.0


def test_free_motion_decays_with_d_over_m():
    dev = SimStylus(SimStylusParams(mass_kg=(M, M, M), damping_ns_m=(D, D, D)))
    v0 = np.array([0.1, -0.05, 0.02])
    dev.plant.v = v0.copy()
    for _ in range(100):
        dev.step(1e-3)
    t = 0.1
    assert np.allclose(dev.plant.v, v0 * math.exp(-D * t / M), rtol=1e-9, atol=1e-15)
    assert np.allclose(dev.plant.x, v0 * (M / D) * (1 - math.exp(-D * t / M)), rtol=1e-9, atol=1e-15)


def test_steady_force_gives_velocity_f_over_d():
    dev = SimStylus(SimStylusParams(mass_kg=(M, M, 0.2), damping_ns_m=(D, 2.0, 4.0)))
    f = np.array([0.05, -0.06, 0.04])
    dev.apply_human(f)
    for _ in range(1000):
        dev.step(1e-3)
    d = np.array([D, 2.0, 4.0])
    m = np.array([M, M, 0.2])
    t = 1.0
    assert np.allclose(dev.plant.v, f / d * (1 - np.exp(-d * t / m)), rtol=1e-9)
    assert np.allclose(dev.plant.v, f / d, rtol=1e-4)  # terminal velocity reached
    expect_x = f / d * t - (f / d) * (m / d) * (1 - np.exp(-d * t / m))
    assert np.allclose(dev.plant.x, expect_x, rtol=1e-9)


def test_result_does_not_depend_on_the_step_for_a_held_force():
    a, b = SimStylus(), SimStylus()
    for dev in (a, b):
        dev.apply_human(np.array([0.02, 0.01, -0.01]))
    for _ in range(200):
        a.step(1e-3)
    for _ in range(400):
        b.step(0.5e-3)
    assert np.allclose(a.plant.x, b.plant.x, rtol=1e-9) and np.allclose(a.plant.v, b.plant.v, rtol=1e-9)


def test_guidance_force_is_clamped_and_acts_with_the_hand():
    dev = SimStylus()
    sent = dev.write_force(np.array([10.0, 0.0, 0.0]))
    assert np.allclose(sent, (3.3, 0.0, 0.0))
    assert np.array_equal(dev.write_force(np.array([math.nan, 1.0, 0.0])), np.zeros(3))
    dev.write_force(np.array([0.03, 0.0, 0.0]))
    dev.apply_human(np.array([0.02, 0.0, 0.0]))
    for _ in range(1000):
        dev.step(1e-3)
    assert math.isclose(dev.plant.v[0], 0.05 / D * (1 - math.exp(-D * 1.0 / M)), rel_tol=1e-9)


def test_servo_renders_the_command_through_the_device():
    dev = SimStylus()
    dev.reset(np.array([0.0, 0.01, 0.0]))
    dev.set_command(StylusImpedanceCommand(seq=1, stamp_s=0.0, stiffness=100.0, damping=0.0, force_limit=3.3,
                                           valid_until_s=1.0, path_m=(-0.05, 0, 0, 0.05, 0, 0)), 0.0)
    s, f = dev.servo(0.5)
    assert np.allclose(s.position_m, (0, 0.01, 0)) and np.allclose(f, (0, -1.0, 0))
    assert np.allclose(dev.servo(2.0)[1], 0.0)  # expired and faded


def test_workspace_walls_stop_the_tool():
    dev = SimStylus()
    dev.apply_human(np.array([1.0, -1.0, 0.0]))
    for _ in range(2000):
        dev.step(1e-3)
    lo, hi = SimStylusParams().workspace_lo_m, SimStylusParams().workspace_hi_m
    assert dev.plant.x[0] == hi[0] and dev.plant.x[1] == lo[1] and dev.plant.x[2] == 0.0
    assert dev.plant.v[0] == 0.0 and dev.plant.v[1] == 0.0


def test_nan_human_force_is_ignored():
    dev = SimStylus()
    dev.apply_human(np.array([math.nan, 0.1, 0.0]))
    dev.step(1e-3)
    assert np.array_equal(dev.plant.x, np.zeros(3)) and np.array_equal(dev.plant.v, np.zeros(3))


def test_params_are_validated_from_config():
    with pytest.raises(ConfigError, match="mass_kg"):
        build(SimStylusParams, {"mass_kg": [0.1, 0.0, 0.1]}, file="x.yaml", key="device")
    with pytest.raises(ConfigError, match="start_m"):
        build(SimStylusParams, {"start_m": [1.0, 0.0, 0.0]}, file="x.yaml", key="device")
