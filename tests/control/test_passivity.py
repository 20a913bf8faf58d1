"""Passive variable impedance (docs/passivity.md): the energy tank in the wheel/pedal
and stylus renderers bounds the energy adversarial gain schedules inject, measured on
the device's samples (Σ τ·ω·T); without it the same schedules inject far more; the
compiled renderers equal the Python ones with the tank to 1e-12; a gain switch takes
effect at once and never injects more than the tank holds."""

from __future__ import annotations

import math

import numpy as np
import pytest

from lbg_net.bus.messages import ImpedanceCommand
from lbg_net.control.limits import AxisLimits
from lbg_net.control.passivity import STYLUS_TANK, WHEEL_TANK, EnergyTank, TankParams, tank_or_none
from lbg_net.control.render import ImpedanceRenderer
from lbg_net.control.servo.renderers import CompiledAxisRenderer, CompiledStylusRenderer
from lbg_net.control.stylus_render import StylusRenderer
from lbg_net.sim.passivity_check import STYLUS_PERIOD_S, WHEEL_PERIOD_S, stylus_schedule, wheel_pedal_schedule

TOL = 1e-12
SECONDS = 20.0


@pytest.mark.parametrize("seed", [0, 1])
def test_adversarial_wheel_pedal_schedule_injects_at_most_the_tank(seed):
    runs = wheel_pedal_schedule(lambda axis, lim: ImpedanceRenderer(lim, tank=WHEEL_TANK), SECONDS, seed)
    for axis, run in runs.items():
        # from the start: E(0) + P·t; over any window τ: E_max + P·τ
        assert run.rendered_j <= WHEEL_TANK.initial_j + WHEEL_TANK.refill_w * SECONDS + 1e-9, axis
        assert run.max_window_j(WHEEL_TANK.refill_w) <= WHEEL_TANK.max_j + 1e-9, axis
        assert np.all(run.tank_before_j >= 0.0) and np.all(run.tank_before_j <= WHEEL_TANK.max_j)
        # the tank was used up: the bound is what held the energy down, not a quiet schedule
        assert run.tank_before_j.min() < 0.01 * WHEEL_TANK.max_j, axis


@pytest.mark.parametrize("seed", [0, 1])
def test_the_same_wheel_pedal_schedule_without_the_tank_injects_far_more(seed):
    runs = wheel_pedal_schedule(lambda axis, lim: ImpedanceRenderer(lim, tank=None), SECONDS, seed)
    for axis, run in runs.items():
        assert run.rendered_j > 2 * (WHEEL_TANK.initial_j + WHEEL_TANK.refill_w * SECONDS), (axis, run.rendered_j)
        assert run.max_window_j(WHEEL_TANK.refill_w) > 2 * WHEEL_TANK.max_j, axis
        assert np.all(np.isnan(run.tank_before_j))


def test_adversarial_stylus_schedule_injects_at_most_the_tank_and_far_more_without():
    on = stylus_schedule(lambda lim: StylusRenderer(lim, tank=STYLUS_TANK), SECONDS, seed=0)
    off = stylus_schedule(lambda lim: StylusRenderer(lim, tank=None), SECONDS, seed=0)
    assert on.rendered_j <= STYLUS_TANK.initial_j + STYLUS_TANK.refill_w * SECONDS + 1e-12
    assert on.max_window_j(STYLUS_TANK.refill_w) <= STYLUS_TANK.max_j + 1e-12
    assert on.tank_before_j.min() < 0.01 * STYLUS_TANK.max_j
    assert off.rendered_j > 10 * (STYLUS_TANK.initial_j + STYLUS_TANK.refill_w * SECONDS), off.rendered_j


class Twin:
    """A Python and a compiled renderer fed the same commands and samples; every output
    and tank level compared to 1e-12, the Python output returned."""

    def __init__(self, ref, comp):
        self.ref, self.comp, self.samples = ref, comp, 0

    def set_command(self, cmd, received_s):
        self.ref.set_command(cmd, received_s)
        self.comp.set_command(cmd, received_s)

    @property
    def tank_j(self):
        assert self.comp.tank_j == pytest.approx(self.ref.tank_j, abs=TOL, nan_ok=True)
        return self.ref.tank_j

    def torque(self, angle, rate, now):
        want, got = self.ref.torque(angle, rate, now), self.comp.torque(angle, rate, now)
        assert got == pytest.approx(want, abs=TOL), (self.samples, want, got)
        self.samples += 1
        return want

    def force(self, x, v, now):
        want, got = self.ref.force(x, v, now), self.comp.force(x, v, now)
        np.testing.assert_allclose(got, want, rtol=0, atol=TOL, err_msg=f"sample {self.samples}")
        self.samples += 1
        return want


@pytest.mark.parametrize("passivity", ["tank", "none"])
def test_compiled_axis_renderer_equals_python_on_the_adversarial_schedule(passivity):
    tank = tank_or_none(passivity, WHEEL_TANK)
    twins = {}

    def make(axis, lim):
        twins[axis] = Twin(ImpedanceRenderer(lim, tank=tank), CompiledAxisRenderer(lim, tank=tank))
        return twins[axis]

    runs = wheel_pedal_schedule(make, 4.0, seed=2)
    for axis, twin in twins.items():
        assert twin.samples == 2000
        assert twin.comp.tank_j == pytest.approx(twin.ref.tank_j, abs=TOL, nan_ok=True)
    if passivity == "tank":   # the comparison went through the tank's every branch
        e = runs["steer"].cycle_energy_j()
        assert (e < 0).sum() > 100 and (e > 0).sum() > 100
        assert (runs["steer"].tank_before_j == 0.0).sum() > 50


def test_compiled_stylus_renderer_equals_python_on_the_adversarial_schedule():
    twin = []

    def make(lim):
        twin.append(Twin(StylusRenderer(lim, tank=STYLUS_TANK), CompiledStylusRenderer(lim, tank=STYLUS_TANK)))
        return twin[0]

    run = stylus_schedule(make, 3.0, seed=3)
    assert twin[0].samples == 3000
    assert twin[0].comp.tank_j == pytest.approx(twin[0].ref.tank_j, abs=TOL)
    assert (run.tank_before_j == 0.0).sum() > 50


LIM = AxisLimits(k_max=30.0, b_max=3.0, force_max=3.0)


def stiffness_step(renderer, k_after: float, cycles: int = 60):
    """A stiffness jump 0 -> ``k_after`` at cycle 10 while the handle, displaced 0.3 rad,
    moves back at 2 rad/s; (torques, tank levels before each cycle)."""
    torques, levels = [], []
    for i in range(cycles):
        now = i * WHEEL_PERIOD_S
        if i % 10 == 0:   # 50 Hz commands
            k = 0.0 if i < 10 else k_after
            renderer.set_command(ImpedanceCommand(seq=i, stamp_s=now, axis="steer", stiffness=k, damping=0.0,
                                                  setpoint_rad=0.0, setpoint_rate_rad_s=0.0, force_limit=3.0,
                                                  valid_until_s=now + 0.1), now)
        levels.append(renderer.tank_j)
        torques.append(renderer.torque(0.3 - 2.0 * now, -2.0, now))
    return np.array(torques), np.array(levels)


@pytest.mark.parametrize("make", [ImpedanceRenderer, CompiledAxisRenderer], ids=["python", "compiled"])
def test_a_gain_switch_takes_effect_at_once_and_injects_no_more_than_the_tank_holds(make):
    tank = TankParams(initial_j=0.05, max_j=0.05)
    torques, levels = stiffness_step(make(LIM, tank=tank), 30.0)
    free, _ = stiffness_step(make(LIM, tank=None), 30.0)
    e = torques * -2.0 * WHEEL_PERIOD_S
    # before the switch nothing; on the switch's own cycle the new law, in full (the
    # tank can pay for it): the mode change takes effect within one 2 ms cycle, < 50 ms
    assert np.all(torques[:10] == 0.0)
    assert torques[10] == free[10] == pytest.approx(-3.0)
    # no cycle injects more than the tank held before it, and the total stays within E(0)
    assert np.all(e <= levels + TOL)
    assert e.sum() <= tank.initial_j + TOL
    # once the tank is empty the torque is cut (same direction, smaller), not reversed
    assert np.all(np.sign(torques[10:]) * np.sign(free[10:]) >= 0) and np.all(np.abs(torques) <= np.abs(free))
    assert abs(torques[-1]) < 0.01 * abs(free[-1])
    # without the tank the same switch injects far more than that tank's bound
    assert (free * -2.0 * WHEEL_PERIOD_S).sum() > 5 * tank.initial_j


@pytest.mark.parametrize("make", [ImpedanceRenderer, CompiledAxisRenderer], ids=["python", "compiled"])
def test_a_nan_velocity_renders_zero_and_leaves_the_tank_unchanged(make):
    r = make(LIM, tank=WHEEL_TANK)
    r.set_command(ImpedanceCommand(seq=1, stamp_s=0.0, axis="steer", stiffness=10.0, damping=1.0, setpoint_rad=0.0,
                                   setpoint_rate_rad_s=0.0, force_limit=3.0, valid_until_s=1.0), 0.0)
    r.torque(0.2, -1.0, 0.0)     # injects: the tank pays
    before = r.tank_j
    assert before < WHEEL_TANK.initial_j
    for angle, rate in ((0.2, math.nan), (math.nan, -1.0), (0.2, math.inf)):
        assert r.torque(angle, rate, 0.01) == 0.0
        assert r.tank_j == before


@pytest.mark.parametrize("make", [StylusRenderer, CompiledStylusRenderer], ids=["python", "compiled"])
def test_a_nan_stylus_sample_renders_zero_and_leaves_the_tank_unchanged(make):
    from lbg_net.bus.messages import StylusImpedanceCommand
    from lbg_net.control.limits import PHANTOM_OMNI

    r = make(PHANTOM_OMNI, tank=STYLUS_TANK)
    r.set_command(StylusImpedanceCommand(seq=1, stamp_s=0.0, stiffness=200.0, damping=0.0, force_limit=3.3,
                                         valid_until_s=1.0, path_m=(0.0, 0.0, 0.0)), 0.0)
    r.force(np.array([0.01, 0.0, 0.0]), np.array([-0.1, 0.0, 0.0]), 0.0)
    before = r.tank_j
    assert before < STYLUS_TANK.initial_j
    out = r.force(np.array([0.01, 0.0, 0.0]), np.array([math.nan, 0.0, 0.0]), 0.001)
    assert np.all(out == 0.0) and r.tank_j == before


def test_energy_tank_refills_a_fraction_up_to_its_cap_and_checks_its_params():
    t = EnergyTank(TankParams(initial_j=0.1, max_j=0.3, refill_fraction=0.5), period_s=0.01)
    assert t.render_scalar(-2.0, 0.0, 5.0) == -2.0        # absorbs 0.1 J, keeps half
    assert t.level_j == pytest.approx(0.15)
    for _ in range(10):
        t.render_scalar(-2.0, 0.0, 5.0)
    assert t.level_j == 0.3                               # capped at E_max
    with pytest.raises(ValueError, match="initial_j"):
        TankParams(initial_j=1.0, max_j=0.5)
    with pytest.raises(ValueError, match="refill_fraction"):
        TankParams(initial_j=0.1, max_j=0.5, refill_fraction=0.0)
    with pytest.raises(ValueError, match="passivity"):
        tank_or_none("off", WHEEL_TANK)


def test_stylus_period_is_the_servo_period():
    # the harness and the default renderer account at the same 1 kHz period
    assert StylusRenderer().tank.period_s == STYLUS_PERIOD_S


@pytest.mark.parametrize("make", [ImpedanceRenderer, CompiledAxisRenderer], ids=["python", "compiled"])
def test_a_refill_budget_pays_p_watts_and_no_more(make):
    """With ``refill_w`` = P the tank gains P·T a cycle (up to E_max): a law that injects
    steadily gets E(0) + P·t over t, the strict tank (P = 0) only E(0)."""
    rate = 2.0
    for budget in (0.0, 0.5):
        tank = TankParams(initial_j=0.05, max_j=0.1, refill_w=budget)
        r = make(LIM, tank=tank)
        n = 2000        # 4 s at 500 Hz; the law asks −1·(2 − 5) = 3 N·m at 2 rad/s: 6 W
        e = np.zeros(n)
        for k in range(n):
            now = k * WHEEL_PERIOD_S
            if k % 50 == 0:     # a fresh command every 0.1 s, as guidance sends them
                r.set_command(ImpedanceCommand(seq=k + 1, stamp_s=now, axis="steer", stiffness=0.0, damping=1.0,
                                               setpoint_rad=0.0, setpoint_rate_rad_s=5.0, force_limit=3.0,
                                               valid_until_s=now + 0.2), now)
            e[k] = r.torque(0.0, rate, now) * rate * WHEEL_PERIOD_S
        assert e.sum() <= tank.initial_j + budget * n * WHEEL_PERIOD_S + TOL
        assert e.sum() >= tank.initial_j + budget * (n - 1) * WHEEL_PERIOD_S - 1e-9
        assert 0.0 <= r.tank_j <= tank.max_j
