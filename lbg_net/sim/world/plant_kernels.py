"""Compiled steps of the simulated plants, for a servo loop that runs without the
GIL: the same arithmetic, in the same order, as :meth:`WheelPedalPlant.step` and
:meth:`StylusPlant.step` (tests check them against each other to 1e-12).

State and parameters are flat float64 arrays (``W_*`` / ``P_*`` layouts, built from
a plant by :func:`wheel_pedal_params` / :func:`stylus_params`).
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

import lbg_net.control.servo.machine  # noqa: F401  (chooses a writable numba cache dir before the decorators below)
from lbg_net.sim.world.stylus import StylusPlant
from lbg_net.sim.world.wheel_pedal import WheelPedalPlant

# wheel/pedal: state [steer, steer_rate, pedal, pedal_rate]; parameters:
(W_STEER_I, W_STEER_D, W_STEER_K, W_STEER_RANGE, W_PEDAL_I, W_PEDAL_D, W_PEDAL_K, W_PEDAL_RANGE,
 W_LEVER, W_STEER_MAX, W_PEDAL_MAX) = range(11)
WHEEL_PARAMS = 11
# stylus: state [x(3), v(3)]; parameters: damping, decay, lag, lo, hi, 3 each
P_DAMPING, P_DECAY, P_LAG, P_LO, P_HI = 0, 3, 6, 9, 12
STYLUS_PARAMS = 15


def wheel_pedal_params(plant: WheelPedalPlant) -> np.ndarray:
    p = plant.params
    return np.array([p.steer_inertia, p.steer_damping, p.steer_spring, p.steer_range_rad, p.pedal_inertia,
                     p.pedal_damping, p.pedal_spring, p.pedal_range_rad, plant.lever_m,
                     plant.steer_limits.force_max, plant.pedal_limits.force_max], dtype=float)


def stylus_params(plant: StylusPlant, dt: float) -> np.ndarray:
    """Parameters for steps of ``dt`` s (decay and lag as :meth:`StylusPlant._coefficients`)."""
    decay = np.exp(-plant.damping * dt / plant.mass)
    lag = (plant.mass / plant.damping) * (1.0 - decay)
    return np.concatenate([plant.damping, decay, lag, plant.lo, plant.hi])


@njit(nogil=True, cache=True)
def _finite_or_zero(x):
    return x if math.isfinite(x) else 0.0


@njit(nogil=True, cache=True)
def wheel_pedal_step(state, prm, guid_steer_nm, guid_pedal_nm, human_steer_nm, human_pedal_n, dt):
    """One step of eq. 29-31 (semi-implicit Euler, inelastic end stops); the guidance
    torques are clamped to the plant's limits and non-finite inputs become zero, as
    :meth:`WheelPedalPlant.write_torque` / :meth:`~WheelPedalPlant.apply_human` do."""
    gs = _finite_or_zero(guid_steer_nm)
    gs = min(max(gs, -prm[W_STEER_MAX]), prm[W_STEER_MAX])
    gp = _finite_or_zero(guid_pedal_nm)
    gp = min(max(gp, -prm[W_PEDAL_MAX]), prm[W_PEDAL_MAX])
    t_s = _finite_or_zero(human_steer_nm) + gs
    acc = (t_s - prm[W_STEER_D] * state[1] - prm[W_STEER_K] * state[0]) / prm[W_STEER_I]
    state[1] += acc * dt
    state[0] += state[1] * dt
    if abs(state[0]) > prm[W_STEER_RANGE]:
        state[0] = math.copysign(prm[W_STEER_RANGE], state[0])
        state[1] = 0.0
    t_p = prm[W_LEVER] * _finite_or_zero(human_pedal_n) + gp
    acc = (t_p - prm[W_PEDAL_D] * state[3] - prm[W_PEDAL_K] * state[2]) / prm[W_PEDAL_I]
    state[3] += acc * dt
    state[2] += state[3] * dt
    if state[2] < 0.0 or state[2] > prm[W_PEDAL_RANGE]:
        state[2] = min(max(state[2], 0.0), prm[W_PEDAL_RANGE])
        state[3] = 0.0


@njit(nogil=True, cache=True)
def stylus_step(state, prm, human_n, guidance_n, dt):
    """One exact mass-damper step under a held force (eq. 3), then the workspace walls
    (inelastic). ``guidance_n`` must already be clamped (the render kernel does)."""
    hit = False
    for d in range(3):
        v_inf = (human_n[d] + guidance_n[d]) / prm[P_DAMPING + d]
        dv = state[3 + d] - v_inf
        state[d] = state[d] + v_inf * dt + dv * prm[P_LAG + d]
        state[3 + d] = v_inf + dv * prm[P_DECAY + d]
        hit = hit or state[d] < prm[P_LO + d] or state[d] > prm[P_HI + d]
    if hit:
        for d in range(3):
            below, above = state[d] < prm[P_LO + d], state[d] > prm[P_HI + d]
            state[d] = min(max(state[d], prm[P_LO + d]), prm[P_HI + d])
            if (below and state[3 + d] < 0.0) or (above and state[3 + d] > 0.0):
                state[3 + d] = 0.0


@njit(nogil=True, cache=True)
def limb_force(f0, x_ref, v_ref, stiffness, damping, x, v):
    """The operator's limb force at (``x``, ``v``), given ``f0`` at (``x_ref``, ``v_ref``):
    a limb is an impedance (f = K (x_hand - x) + B (v_hand - v) + bias), so between two
    updates of the simulated person's plan the force still follows the device's motion.
    Non-finite -> 0 (as ``apply_human``)."""
    f = f0 - stiffness * (x - x_ref) - damping * (v - v_ref)
    return f if math.isfinite(f) else 0.0
