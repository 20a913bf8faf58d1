"""Adversarial gain schedules on the simulated devices: how much energy a local
impedance renderer puts into a simulated operator's limb (docs/passivity.md).

A hostile (or merely careless) guidance sender changes stiffness, damping and the
set-point at 50 Hz at random, past the device's ceilings; the operator only holds the
handle with the arm impedance of a simulated novice (lbg_net.sim.operators presets).
The energy the renderer injected is measured on the device's own samples, as the
tank accounts it (Σ u_k·w_k·T), and as mechanical work on the plant's true motion
under the held output (Σ u_k·(x_{k+1} − x_k)).

Renderers are given as factories, so the same schedule runs the Python and the
compiled renderers, with the tank and without.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from lbg_net.bus.messages import ImpedanceCommand, StylusImpedanceCommand
from lbg_net.sim.operators.driver import PRESETS
from lbg_net.sim.operators.stylus import STYLUS_PRESETS
from lbg_net.sim.world.stylus import StylusPlant
from lbg_net.sim.world.wheel_pedal import WheelPedalPlant

#: the schedule changes the command every this many servo cycles (50 Hz at 500 Hz / 1 kHz)
WHEEL_EVERY, STYLUS_EVERY = 10, 20
WHEEL_PERIOD_S, STYLUS_PERIOD_S = 0.002, 0.001


@dataclass
class EnergyRun:
    """One group's run: per-cycle output, velocity and tank level before the cycle;
    energies in J."""

    output: np.ndarray          # (n,) torque N·m, or (n, 3) force N
    velocity: np.ndarray        # (n,) rad/s, or (n, 3) m/s
    tank_before_j: np.ndarray   # (n,) NaN without a tank
    rendered_j: float           # Σ u_k·w_k·T on the device's samples
    work_j: float               # Σ u_k·(x_{k+1} − x_k): the plant's true work under the held output
    period_s: float

    def cycle_energy_j(self) -> np.ndarray:
        """u_k·w_k·T per cycle (J)."""
        p = self.output * self.velocity if self.output.ndim == 1 else np.sum(self.output * self.velocity, axis=1)
        return p * self.period_s

    def max_window_j(self, budget_w: float = 0.0) -> float:
        """The largest net energy injected over any window of the run (J), less the
        tank's refill budget over that window (``budget_w`` · its length)."""
        c = np.concatenate([[0.0], np.cumsum(self.cycle_energy_j() - budget_w * self.period_s)])
        return float(np.max(c - np.minimum.accumulate(c)))


def _axis_command(rng, t: float, lim, setpoint_range: tuple[float, float], old_setpoint: float) -> ImpedanceCommand:
    jump = rng.random() < 0.3
    return ImpedanceCommand(
        seq=0, stamp_s=t, axis="steer", stiffness=rng.uniform(0.0, 2.0 * lim.k_max),
        damping=0.0 if rng.random() < 0.5 else rng.uniform(0.0, lim.b_max),
        setpoint_rad=rng.uniform(*setpoint_range) if jump else old_setpoint,
        setpoint_rate_rad_s=rng.uniform(-3.0, 3.0) if rng.random() < 0.3 else 0.0,
        force_limit=lim.force_max, valid_until_s=t + 0.1)


def wheel_pedal_schedule(make_renderer: Callable[[str, object], object], seconds: float = 20.0,
                         seed: int = 0) -> dict[str, EnergyRun]:
    """Random K/B/set-point jumps at 50 Hz on both axes of the simulated wheel/pedal,
    held by a novice's hand and foot. ``make_renderer(axis, limits)`` gives a renderer
    with ``set_command``/``torque``/``tank_j``; returns the run per axis."""
    rng = np.random.default_rng(seed)
    plant = WheelPedalPlant()
    limb = PRESETS["novice"]
    axes = {"steer": (plant.steer_limits, (-1.5, 1.5)), "pedal": (plant.pedal_limits, (0.0, 0.35))}
    renderers = {a: make_renderer(a, lim) for a, (lim, _) in axes.items()}
    setpoints = {"steer": 0.0, "pedal": 0.0}
    plant.steer, plant.pedal = 0.4, 0.1
    n = int(round(seconds / WHEEL_PERIOD_S))
    rec = {a: (np.zeros(n), np.zeros(n), np.zeros(n), np.zeros(n + 1)) for a in axes}
    for i in range(n):
        now = i * WHEEL_PERIOD_S
        if i % WHEEL_EVERY == 0:
            for a, (lim, span) in axes.items():
                cmd = _axis_command(rng, now, lim, span, setpoints[a])
                setpoints[a] = cmd.setpoint_rad
                renderers[a].set_command(cmd, now)
        s = plant.reading()
        state = {"steer": (s.steer_rad, s.steer_rate_rad_s), "pedal": (s.pedal_rad, s.pedal_rate_rad_s)}
        torques = {}
        for a, (angle, rate) in state.items():
            u, w, tank, pos = rec[a]
            tank[i] = renderers[a].tank_j
            torques[a] = renderers[a].torque(angle, rate, now)
            u[i], w[i], pos[i] = torques[a], rate, angle
        plant.write_torque(torques["steer"], torques["pedal"])
        # the limbs hold the wheel at 0 and the pedal at 0.1 rad with a novice's impedance
        hand = -limb.hand_stiffness * s.steer_rad - limb.hand_damping * s.steer_rate_rad_s
        foot = -limb.foot_stiffness * (s.pedal_rad - 0.1) - limb.foot_damping * s.pedal_rate_rad_s
        plant.apply_human(hand, foot)
        plant.step(WHEEL_PERIOD_S)
    end = plant.reading()
    rec["steer"][3][n], rec["pedal"][3][n] = end.steer_rad, end.pedal_rad
    return {a: _run(u, w, tank, np.diff(pos), WHEEL_PERIOD_S) for a, (u, w, tank, pos) in rec.items()}


def stylus_schedule(make_renderer: Callable[[object], object], seconds: float = 20.0, seed: int = 0) -> EnergyRun:
    """Random K/B and path jumps at 50 Hz on the simulated stylus, held by a novice's
    arm (its stiffness and damping about the start point). ``make_renderer(limits)``
    gives a renderer with ``set_command``/``force``/``tank_j``."""
    rng = np.random.default_rng(seed)
    plant = StylusPlant()
    lim = plant.limits
    arm = STYLUS_PRESETS["novice"]
    renderer = make_renderer(lim)
    hold = plant.x.copy()
    n = int(round(seconds / STYLUS_PERIOD_S))
    u, w, tank, pos = np.zeros((n, 3)), np.zeros((n, 3)), np.zeros(n), np.zeros((n + 1, 3))
    for i in range(n):
        now = i * STYLUS_PERIOD_S
        if i % STYLUS_EVERY == 0:
            a = rng.uniform(plant.lo, plant.hi)
            b = a + rng.normal(0.0, 0.02, 3)
            renderer.set_command(StylusImpedanceCommand(
                seq=i, stamp_s=now, stiffness=rng.uniform(0.0, 2.0 * lim.k_max),
                damping=0.0 if rng.random() < 0.5 else rng.uniform(0.0, lim.b_max),
                force_limit=lim.force_peak, valid_until_s=now + 0.1,
                path_m=tuple(np.concatenate([a, b]).tolist())), now)
        x, v = plant.x.copy(), plant.v.copy()
        tank[i] = renderer.tank_j
        f = plant.write_force(renderer.force(x, v, now))
        u[i], w[i], pos[i] = f, v, x
        plant.apply_human(-arm.arm_stiffness * (x - hold) - arm.arm_damping * v)
        plant.step(STYLUS_PERIOD_S)
    pos[n] = plant.x
    return _run(u, w, tank, np.diff(pos, axis=0), STYLUS_PERIOD_S)


def _run(u: np.ndarray, w: np.ndarray, tank: np.ndarray, dx: np.ndarray, period_s: float) -> EnergyRun:
    rendered = float(np.sum(u * w) * period_s)
    return EnergyRun(u, w, tank, rendered, float(np.sum(u * dx)), period_s)
