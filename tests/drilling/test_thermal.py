"""Bone temperature model and thermal-necrosis thresholds (thesis 3.4.7)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from lbg_net.sim.drilling import (
    BoneThermalModel,
    DrillingInputError,
    NecrosisMonitor,
    ThermalParams,
)

DT = 1e-3


def _hold(monitor: NecrosisMonitor, temperature: float, seconds: float, t0: float = 0.0):
    """Feed a constant temperature for ``seconds``; returns {threshold_c: fire time}."""
    fired = {}
    n = round(seconds / DT)
    for i in range(1, n + 1):
        for ev in monitor.update(temperature, DT, t0 + i * DT):
            fired[ev.threshold.temperature_c] = ev.time_s
    return fired


def test_hold_48c_fires_47c_threshold_at_60s_not_before():
    monitor = NecrosisMonitor()
    fired = _hold(monitor, 48.0, 59.9)
    assert fired == {}  # not before 60 s
    fired = _hold(monitor, 48.0, 10.1, t0=59.9)
    assert set(fired) == {47.0}
    assert abs(fired[47.0] - 60.0) <= DT + 1e-9
    assert monitor.necrosis
    (event,) = monitor.events
    assert event.threshold.duration_s == 60.0 and event.temperature_c == 48.0


def test_hold_51c_fires_50c_at_30s_and_47c_at_60s():
    fired = _hold(NecrosisMonitor(), 51.0, 65.0)
    assert set(fired) == {50.0, 47.0}
    assert abs(fired[50.0] - 30.0) <= DT + 1e-9
    assert abs(fired[47.0] - 60.0) <= DT + 1e-9


def test_45c_needs_600s():
    monitor = NecrosisMonitor()
    n_before = int(599.0 / DT)
    for i in range(1, n_before + 1):
        assert not monitor.update(46.0, DT, i * DT)
    fired = _hold(monitor, 46.0, 2.0, t0=599.0)
    assert set(fired) == {45.0}
    assert abs(fired[45.0] - 600.0) <= DT + 1e-9


def test_above_60c_fires_at_once_but_60c_exactly_does_not():
    monitor = NecrosisMonitor()
    assert monitor.update(60.0, DT, DT) == []  # "more than 60 C"
    (event,) = monitor.update(60.5, DT, 2 * DT)
    assert event.threshold.temperature_c == 60.0 and event.time_s == 2 * DT
    # each threshold fires once
    assert all(ev.threshold.temperature_c != 60.0 for ev in monitor.update(61.0, DT, 3 * DT))


def test_timers_are_cumulative_across_cooling():
    monitor = NecrosisMonitor()
    fired = {}
    t = 0.0
    for _ in range(6):  # 10 s at 48 C, 10 s at 40 C, ...
        fired |= _hold(monitor, 48.0, 10.0, t0=t)
        t += 10.0
        fired |= _hold(monitor, 40.0, 10.0, t0=t)
        t += 10.0
    # the 60th second above 47 C ends at wall time 5 * 20 + 10 = 110 s
    assert abs(fired[47.0] - 110.0) <= DT + 1e-9
    assert monitor.time_above_s[2] == pytest.approx(60.0)


def test_temperature_follows_first_order_solution():
    params = ThermalParams(body_temperature_c=37.0, heating_k_per_n_rad=2e-3,
                           time_constant_s=20.0)
    model = BoneThermalModel(params)
    force, speed = 2.0, 100.0
    t_eq = 37.0 + 2e-3 * force * speed * 20.0
    for _ in range(5000):
        model.step(force, speed, DT)
    expected = t_eq + (37.0 - t_eq) * math.exp(-5.0 / 20.0)
    assert model.temperature_c == pytest.approx(expected, abs=1e-9)
    # no drilling: relaxes back toward body temperature without undershoot, any dt
    for dt in (1e-3, 1.0, 1e3):
        model.step(0.0, 0.0, dt)
        assert model.temperature_c >= 37.0
    assert model.temperature_c == pytest.approx(37.0, abs=1e-9)


def test_huge_step_never_overshoots_equilibrium():
    model = BoneThermalModel()
    t_eq = model.equilibrium(3.0, 150.0)
    model.step(3.0, 150.0, 1e6)
    assert model.temperature_c == pytest.approx(t_eq)


def test_bad_thermal_params():
    with pytest.raises(DrillingInputError, match="time_constant_s"):
        ThermalParams(time_constant_s=0.0)
    with pytest.raises(DrillingInputError, match="heating"):
        ThermalParams(heating_k_per_n_rad=float("nan"))
    with pytest.raises(DrillingInputError, match="necrosis_thresholds"):
        NecrosisMonitor(())


def test_timer_precision_over_many_steps():
    # 600 000 steps of 1 ms must still count as 600 s (float accumulation).
    monitor = NecrosisMonitor()
    times = np.arange(1, 600_001) * DT
    fire = None
    for t in times:
        if monitor.update(45.5, DT, t):
            fire = t
    assert fire is not None and abs(fire - 600.0) <= DT + 1e-9
