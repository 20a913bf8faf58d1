"""A command with NaN, out-of-range or stale fields that reaches the servo block
gives zero force and FAULT_COMMAND, never a NaN; a good command clears it."""

from __future__ import annotations

import math

import numpy as np
import pytest

from lbg_net.bus.messages import ImpedanceCommand, StylusImpedanceCommand
from lbg_net.control.limits import PHANTOM_OMNI, AxisLimits
from lbg_net.control.servo import kernels as k
from lbg_net.control.servo.block import seqlock_write
from lbg_net.control.servo.renderers import CompiledAxisRenderer, CompiledStylusRenderer

NAN = math.nan
NOW = 2000.0


def axis(**over) -> ImpedanceCommand:
    base = dict(seq=1, stamp_s=NOW, axis="steer", stiffness=20.0, damping=1.0, setpoint_rad=0.5,
                setpoint_rate_rad_s=0.0, force_limit=2.0, valid_until_s=NOW + 0.5)
    return ImpedanceCommand(**{**base, **over})


def stylus(**over) -> StylusImpedanceCommand:
    base = dict(seq=1, stamp_s=NOW, stiffness=118.0, damping=0.5, force_limit=3.3, valid_until_s=NOW + 0.5,
                path_m=(0.0, 0.0, 0.0, 0.05, 0.0, 0.0))
    return StylusImpedanceCommand(**{**base, **over})


@pytest.mark.parametrize(("over", "received", "reason"), [
    (dict(stiffness=NAN), NOW, k.REASON_NONFINITE),
    (dict(damping=math.inf), NOW, k.REASON_NONFINITE),
    (dict(setpoint_rad=NAN), NOW, k.REASON_NONFINITE),
    (dict(valid_until_s=NAN), NOW, k.REASON_NONFINITE),
    (dict(stiffness=-1.0), NOW, k.REASON_RANGE),
    (dict(stiffness=2e5), NOW, k.REASON_RANGE),
    (dict(setpoint_rad=20.0), NOW, k.REASON_RANGE),
    (dict(force_limit=-0.1), NOW, k.REASON_RANGE),
    (dict(stamp_s=NOW - 3.0, valid_until_s=NOW - 2.5), NOW - 3.0, k.REASON_STALE),  # sat 3 s before the loop saw it
    (dict(), NOW + 0.5, k.REASON_STALE),      # received in the loop's future
])
def test_bad_axis_command_is_zero_torque_and_a_fault(over, received, reason):
    r = CompiledAxisRenderer(AxisLimits(30.0, 3.0, 3.0))
    r.set_command(axis(), NOW)
    assert r.torque(0.0, 0.0, NOW) == pytest.approx(2.0)   # a good one renders
    r.set_command(axis(seq=2, **over), received)
    t = r.torque(0.0, 0.0, NOW)
    assert t == 0.0 and r.fault == k.FAULT_COMMAND and r.active[k.A_REASON] == reason
    r.set_command(axis(seq=3), NOW)
    assert r.torque(0.0, 0.0, NOW) == pytest.approx(2.0) and r.fault == 0


def test_axis_record_claiming_validity_past_max_valid_is_stale():
    r = CompiledAxisRenderer(AxisLimits(30.0, 3.0, 3.0), max_valid_s=1.0)
    rec = np.array([1.0, 20.0, 1.0, 0.5, 0.0, 2.0, NOW, NOW + 5.0])   # written past CommandClock
    seqlock_write(r.block, rec)
    assert r.torque(0.0, 0.0, NOW) == 0.0 and r.active[k.A_REASON] == k.REASON_STALE


def test_non_finite_axis_sample_gives_zero_torque():
    r = CompiledAxisRenderer(AxisLimits(30.0, 3.0, 3.0))
    r.set_command(axis(), NOW)
    assert r.torque(NAN, 0.0, NOW) == 0.0 and r.torque(0.0, math.inf, NOW) == 0.0


@pytest.mark.parametrize(("over", "reason"), [
    (dict(stiffness=NAN), k.REASON_NONFINITE),
    (dict(force_limit=math.inf), k.REASON_NONFINITE),
    (dict(valid_until_s=NAN), k.REASON_NONFINITE),
    (dict(damping=-2.0), k.REASON_RANGE),
    (dict(stiffness=1e6), k.REASON_RANGE),
])
def test_bad_stylus_command_is_zero_force_and_a_fault(over, reason):
    r = CompiledStylusRenderer(PHANTOM_OMNI)
    x, v = np.array([0.02, 0.01, 0.0]), np.zeros(3)
    r.set_command(stylus(), NOW)
    assert np.linalg.norm(r.force(x, v, NOW)) > 1.0
    r.set_command(stylus(seq=2, **over), NOW)
    f = r.force(x, v, NOW)
    assert np.all(f == 0.0) and r.fault == k.FAULT_COMMAND and r.active[k.S_REASON] == reason
    r.set_command(stylus(seq=3), NOW)
    assert np.linalg.norm(r.force(x, v, NOW)) > 1.0 and r.fault == 0


@pytest.mark.parametrize("n_points, poison", [(0, None), (2.5, None), (300, None), (2, NAN), (2, 50.0)])
def test_malformed_path_record_is_zero_force_and_a_fault(n_points, poison):
    """Records written straight into the block (the Python slot refuses these)."""
    r = CompiledStylusRenderer(PHANTOM_OMNI)
    r.set_command(stylus(), NOW)
    rec = np.zeros(k.STYLUS_RECORD)
    rec[[k.S_PRESENT, k.S_STIFFNESS, k.S_DAMPING, k.S_FORCE_LIMIT, k.S_RECEIVED, k.S_EXPIRES, k.S_N_POINTS]] = (
        1.0, 100.0, 0.5, 3.3, NOW, NOW + 0.1, n_points)
    if poison is not None:
        rec[k.S_PATH + 4] = poison
    seqlock_write(r.block, rec)
    f = r.force(np.array([0.02, 0.01, 0.0]), np.zeros(3), NOW)
    assert np.all(f == 0.0) and r.active[k.S_REASON] == k.REASON_PATH


def test_python_slot_refuses_a_malformed_path_and_keeps_the_previous_command():
    r = CompiledStylusRenderer(PHANTOM_OMNI)
    r.set_command(stylus(), NOW)
    with pytest.raises(ValueError, match="path_m"):
        r.set_command(stylus(path_m=(0.0, 0.0)), NOW)
    assert np.linalg.norm(r.force(np.array([0.02, 0.01, 0.0]), np.zeros(3), NOW)) > 1.0


def test_non_finite_stylus_sample_gives_zero_force():
    r = CompiledStylusRenderer(PHANTOM_OMNI)
    r.set_command(stylus(), NOW)
    assert np.all(r.force(np.array([NAN, 0.0, 0.0]), np.zeros(3), NOW) == 0.0)
    assert np.all(r.force(np.zeros(3), np.array([0.0, math.inf, 0.0]), NOW) == 0.0)
