"""The e-stop word of a limits record: while set, the compiled render kernels give
zero force whatever the command (a new command included), and force comes back only
when it is cleared."""

from __future__ import annotations

import numpy as np
import pytest

from lbg_net.control.limits import PHANTOM_OMNI, AxisLimits
from lbg_net.control.servo import kernels as k
from lbg_net.control.servo.renderers import CompiledAxisRenderer, CompiledStylusRenderer
from tests.servo.test_servo_bad_input import NOW, axis, stylus


def test_estop_word_zeroes_axis_torque_until_cleared():
    r = CompiledAxisRenderer(AxisLimits(30.0, 3.0, 3.0))
    r.set_command(axis(), NOW)
    assert r.torque(0.0, 0.0, NOW) == pytest.approx(2.0)
    k.set_estop_word(r.lim, True)
    assert r.torque(0.0, 0.0, NOW) == 0.0
    r.set_command(axis(seq=2, stiffness=25.0), NOW)          # a fresh command does not lift it
    assert r.torque(0.0, 0.0, NOW) == 0.0 and r.fault == 0
    k.set_estop_word(r.lim, False)
    assert r.torque(0.0, 0.0, NOW) == pytest.approx(2.0)


def test_estop_word_zeroes_stylus_force_until_cleared():
    r = CompiledStylusRenderer(PHANTOM_OMNI)
    r.set_command(stylus(), NOW)
    x, v = np.array([0.02, 0.01, 0.0]), np.zeros(3)
    assert np.linalg.norm(r.force(x, v, NOW)) > 0.5
    k.set_estop_word(r.lim, True)
    assert not r.force(x, v, NOW).any()
    r.set_command(stylus(seq=2), NOW)
    assert not r.force(x, v, NOW).any()
    k.set_estop_word(r.lim, False)
    assert np.linalg.norm(r.force(x, v, NOW)) > 0.5


def test_estop_word_refuses_an_array_that_is_not_a_limits_record():
    with pytest.raises(ValueError, match="not a limits record"):
        k.set_estop_word(np.zeros(5), True)
