"""Live force ceilings in the renderers (docs/parameters.md, "Device output limits"): the
compiled kernels take a new ceiling through the limits record's live-limits seqlock and
render exactly what the Python renderers render under the same change; a ceiling above the
hardware's is refused on the Python side and clipped by the kernel whatever is written; a
half-written record is never taken."""

from __future__ import annotations

import math

import numpy as np
import pytest

from lbg_net.bus.messages import ImpedanceCommand, StylusImpedanceCommand
from lbg_net.control.limits import AxisLimits, StylusLimits
from lbg_net.control.render import ImpedanceRenderer
from lbg_net.control.servo import kernels as k
from lbg_net.control.servo.block import seqlock_write
from lbg_net.control.servo.renderers import CompiledAxisRenderer, CompiledStylusRenderer
from lbg_net.control.stylus_render import StylusRenderer

AXIS = AxisLimits(k_max=30.0, b_max=3.0, force_max=3.0)
STYLUS = StylusLimits(k_max=222.0, b_max=2.0, force_peak=3.3, force_continuous=0.88)


def axis_command(now: float) -> ImpedanceCommand:
    # far from the set-point: the law asks for 30 N·m/rad x 2 rad, clamped to the ceiling
    return ImpedanceCommand(seq=1, stamp_s=now, axis="steer", stiffness=30.0, damping=0.5, setpoint_rad=2.0,
                            setpoint_rate_rad_s=0.0, force_limit=100.0, valid_until_s=now + 10.0)


def stylus_command(now: float) -> StylusImpedanceCommand:
    return StylusImpedanceCommand(seq=1, stamp_s=now, stiffness=200.0, damping=0.5, force_limit=100.0,
                                  valid_until_s=now + 10.0, path_m=(0.05, 0.0, 0.0))


@pytest.mark.parametrize("tank", [None, "default"])
def test_a_lowered_axis_ceiling_renders_the_same_in_python_and_compiled(tank):
    kw = {} if tank else {"tank": None}
    py, cc = ImpedanceRenderer(AXIS, **kw), CompiledAxisRenderer(AXIS, **kw)
    for r in (py, cc):
        r.set_command(axis_command(0.0), 0.0)
    rng = np.random.default_rng(3)
    out_py, out_cc = [], []
    for i in range(600):
        if i == 200:
            py.set_limits(AXIS.with_force_max(0.5))
            cc.set_limits(AXIS.with_force_max(0.5))
        if i == 400:   # back up: the running command was clamped at the old ceiling, a new one is not
            py.set_limits(AXIS)
            cc.set_limits(AXIS)
            for r in (py, cc):
                r.set_command(axis_command(i * 0.001), i * 0.001)
        angle, rate = rng.uniform(-0.5, 0.5), rng.uniform(-0.2, 0.2)
        out_py.append(py.torque(angle, rate, i * 0.001))
        out_cc.append(cc.torque(angle, rate, i * 0.001))
    out_py, out_cc = np.array(out_py), np.array(out_cc)
    np.testing.assert_allclose(out_cc, out_py, atol=1e-12)
    assert np.max(np.abs(out_py[:200])) > 2.9 if tank is None else np.max(np.abs(out_py[:200])) > 0.5
    assert np.max(np.abs(out_py[200:400])) <= 0.5 + 1e-12
    assert np.max(np.abs(out_cc[200:400])) <= 0.5 + 1e-12
    if tank is None:
        assert np.min(np.abs(out_py[200:400])) == pytest.approx(0.5)   # saturated at the new ceiling
        assert np.max(np.abs(out_py[400:])) > 2.9                      # restored for the next command
    assert cc.live.force_max == pytest.approx(3.0)


def test_a_lowered_stylus_ceiling_renders_the_same_in_python_and_compiled():
    py, cc = StylusRenderer(STYLUS, tank=None), CompiledStylusRenderer(STYLUS, tank=None)
    for r in (py, cc):
        r.set_command(stylus_command(0.0), 0.0)
    rng = np.random.default_rng(4)
    norms = []
    for i in range(300):
        if i == 100:
            for r in (py, cc):
                r.set_limits(STYLUS.with_force_peak(1.0))
        x, v = rng.uniform(-0.05, 0.0, 3), rng.uniform(-0.05, 0.05, 3)
        f_py, f_cc = py.force(x, v, i * 0.001), cc.force(x, v, i * 0.001)
        np.testing.assert_allclose(f_cc, f_py, atol=1e-12)
        norms.append(np.linalg.norm(f_py))
    assert max(norms[:100]) == pytest.approx(3.3)
    assert max(norms[100:]) == pytest.approx(1.0)


def test_a_live_ceiling_above_the_hardware_is_refused_and_publishes_nothing():
    cc = CompiledAxisRenderer(AXIS, tank=None)
    live = cc.lim[k.L_LIVE + k.LV_BLOCK]
    for bad in (3.01, -0.1, math.nan, math.inf):
        with pytest.raises(ValueError, match=r"must be in \[0, 3\]"):
            cc.live.set_force_max(bad)
    assert cc.lim[k.L_LIVE + k.LV_BLOCK] == live == 0.0   # the seqlock was never written
    cc.set_command(axis_command(0.0), 0.0)
    assert abs(cc.torque(0.0, 0.0, 0.0)) == pytest.approx(3.0)


@pytest.mark.parametrize("kind", ["axis", "stylus"])
def test_the_kernel_clips_whatever_is_written_to_the_hardware_ceiling(kind):
    """A record written around LiveLimits (straight into the seqlock): above the hardware
    it is clipped to it, NaN or negative is ignored."""
    if kind == "axis":
        r = CompiledAxisRenderer(AXIS, tank=None)
        at, force_at, hw = k.L_LIVE, k.L_FORCE_MAX, 3.0

        def out():   # a new command each time: one accepted under a lower ceiling keeps it
            r.set_command(axis_command(0.0), 0.0)
            return abs(r.torque(0.0, 0.0, 0.0))
    else:
        r = CompiledStylusRenderer(STYLUS, tank=None)
        at, force_at, hw = k.SL_LIVE, k.SL_FORCE_PEAK, 3.3

        def out():
            r.set_command(stylus_command(0.0), 0.0)
            return float(np.linalg.norm(r.force(np.zeros(3), np.zeros(3), 0.0)))
    block = r.lim[at + k.LV_BLOCK:at + k.LV_BLOCK + 1 + k.LIVE_RECORD]
    r.live.set_force_max(1.0)
    assert out() == pytest.approx(1.0)
    for hostile, want in ((1e6, hw), (math.nan, hw), (-5.0, hw), (0.25, 0.25)):
        seqlock_write(block, np.array([hostile]))
        assert out() == pytest.approx(want), hostile
        assert r.lim[force_at] == pytest.approx(want)


def test_a_half_written_live_record_is_not_taken():
    r = CompiledAxisRenderer(AXIS, tank=None)
    r.set_command(axis_command(0.0), 0.0)
    block = r.lim[k.L_LIVE + k.LV_BLOCK:k.L_LIVE + k.LV_BLOCK + 1 + k.LIVE_RECORD]
    r.live.set_force_max(2.0)
    assert abs(r.torque(0.0, 0.0, 0.0)) == pytest.approx(2.0)
    block[0] += 1.0            # a writer in the middle of its write: odd sequence...
    block[1] = 0.1             # ...and the new value half there
    for _ in range(5):
        assert abs(r.torque(0.0, 0.0, 0.0)) == pytest.approx(2.0)   # the old ceiling holds
    block[0] += 1.0            # the write completes
    assert abs(r.torque(0.0, 0.0, 0.0)) == pytest.approx(0.1)


def test_the_estop_word_and_the_live_ceiling_are_separate():
    r = CompiledAxisRenderer(AXIS, tank=None)
    r.set_command(axis_command(0.0), 0.0)
    k.set_estop_word(r.lim, True)
    r.live.set_force_max(1.0)
    assert r.torque(0.0, 0.0, 0.0) == 0.0
    k.set_estop_word(r.lim, False)
    assert abs(r.torque(0.0, 0.0, 0.0)) == pytest.approx(1.0)
