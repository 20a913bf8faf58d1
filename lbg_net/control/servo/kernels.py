"""Compiled render kernels: the laws of :class:`lbg_net.control.render.ImpedanceRenderer`
(one axis) and :class:`lbg_net.control.stylus_render.StylusRenderer` (path guidance)
over flat float64 records, for a servo loop that never takes the GIL.

A command crosses into the loop as a *record* (the ``A_*`` / ``S_*`` layouts below)
through a seqlock block (:mod:`.block`); the Python side has already converted its
validity to the device clock (:class:`~lbg_net.control.render.CommandClock`, once per
command, not per cycle). When the loop sees a new record it checks it
(:func:`accept_axis` / :func:`accept_stylus`) into its *active* copy:

* a non-finite field (``expires`` may be +inf, "until replaced"), a field outside
  the bus message's range, a path that is not 1..MAX_PATH_POINTS finite points, or a
  stale record (received in the future, claiming validity past ``max_valid_s``, or
  first seen after ``max_valid_s`` had already passed) is rejected: zero force and
  :data:`FAULT_COMMAND` with a reason (``REASON_*``) until a good command replaces it;
* gains and force limit are clipped to the device exactly as the Python renderers do.

Per cycle :func:`axis_torque` / :func:`stylus_force` render it: linear fade to zero
over ``fade_s`` after expiry, the law, the command's force limit, the device's.
A non-finite sample gives zero force: nothing non-finite is ever returned.

The e-stop latch is one word of the limits record (``L_ESTOP`` / ``SL_ESTOP``), set
and cleared by Python with a single aligned store (:func:`set_estop_word`): while it
is non-zero both render functions return zero force whatever the command, checked
every cycle (see docs/hardware.md, "E-stop").

Live limits (docs/parameters.md): the device's force ceiling (``L_FORCE_MAX`` /
``SL_FORCE_PEAK``) can be lowered on a running loop. Python never stores into the words the
loop renders with: it publishes a *live-limits record* through a seqlock block held inside
the limits record (:class:`LiveLimits`, one writer at a time), and the loop takes it at its
next poll (:func:`take_live_limits`, from :func:`poll_axis` / :func:`poll_stylus`), so it never
reads a half-written record. The loop clips what it takes to the hardware ceiling the record
was made with (``L_FORCE_HW`` / ``SL_FORCE_HW``): no value raises the device's own clamp.

Passivity: the rendered torque/force then passes the energy tank of
:mod:`.tank` (its parameters at ``L_TANK`` / ``SL_TANK`` of the limits record, its
level at ``A_TANK`` / ``S_TANK`` of the active record; docs/passivity.md).
"""

from __future__ import annotations

import math
from dataclasses import fields

import numpy as np
from numba import njit

from lbg_net.bus.messages import MAX_PATH_POINTS, ImpedanceCommand, StylusImpedanceCommand
from lbg_net.control.passivity import STYLUS_TANK, WHEEL_TANK, TankParams
from lbg_net.control.servo.block import WriterLock, new_block, seqlock_read
from lbg_net.control.servo.tank import TANK_FIELDS, init_tank_state, tank_scalar, tank_vector3, write_tank_limits

#: sample ``fault`` bit: the latest command was rejected (see the reason); zero force
FAULT_COMMAND = 1 << 8
REASON_NONE, REASON_NONFINITE, REASON_RANGE, REASON_STALE, REASON_PATH = range(5)
REASON_NAMES = {REASON_NONE: "", REASON_NONFINITE: "non-finite field", REASON_RANGE: "field out of range",
                REASON_STALE: "stale (outside its validity when it reached the servo loop)",
                REASON_PATH: "malformed path"}
#: a command stamped this much after the servo's clock is from the future (s)
FUTURE_TOLERANCE_S = 1e-3
#: tries per cycle to read a block mid-write before keeping the previous command
READ_TRIES = 4

# -- one axis (wheel, pedal) ----------------------------------------------------
A_PRESENT, A_STIFFNESS, A_DAMPING, A_SETPOINT, A_SETPOINT_RATE, A_FORCE_LIMIT, A_RECEIVED, A_EXPIRES = range(8)
AXIS_RECORD = 8
A_SEQ, A_REASON, A_TANK = AXIS_RECORD, AXIS_RECORD + 1, AXIS_RECORD + 2    # the active copy adds these
AXIS_ACTIVE = A_TANK + 1
(L_K_MAX, L_B_MAX, L_FORCE_MAX, L_FADE, L_MAX_VALID, L_FUTURE,
 L_K_HI, L_B_HI, L_SP_LO, L_SP_HI, L_SPR_LO, L_SPR_HI, L_FL_HI, L_ESTOP) = range(14)
L_TANK = 14                           # the tank's TANK_FIELDS words

# -- the live-limits record (Python -> loop), inside a limits record at L_LIVE / SL_LIVE --
LV_FORCE_MAX = 0                      # the new force ceiling (N or N·m)
LIVE_RECORD = 1
# offsets from L_LIVE / SL_LIVE: the hardware ceiling (fixed), the sequence the loop took
# last (the loop's word), the seqlock block Python writes, the loop's copy of it
LV_HW, LV_TAKEN, LV_BLOCK = 0, 1, 2
LV_COPY = LV_BLOCK + 1 + LIVE_RECORD
LIVE_FIELDS = LV_COPY + LIVE_RECORD
L_LIVE = L_TANK + TANK_FIELDS
L_FORCE_HW = L_LIVE + LV_HW
AXIS_LIMITS = L_LIVE + LIVE_FIELDS

# -- stylus path guidance ---------------------------------------------------------
S_PRESENT, S_STIFFNESS, S_DAMPING, S_FORCE_LIMIT, S_RECEIVED, S_EXPIRES, S_N_POINTS, S_PATH = range(8)
STYLUS_RECORD = S_PATH + 3 * MAX_PATH_POINTS
S_SEQ, S_REASON, S_AB = STYLUS_RECORD, STYLUS_RECORD + 1, STYLUS_RECORD + 2
S_INV_LEN2 = S_AB + 3 * MAX_PATH_POINTS
S_TANK = S_INV_LEN2 + MAX_PATH_POINTS
STYLUS_ACTIVE = S_TANK + 1
(SL_K_MAX, SL_B_MAX, SL_FORCE_PEAK, SL_FADE, SL_MAX_VALID, SL_FUTURE,
 SL_K_HI, SL_B_HI, SL_FL_HI, SL_PATH_LO, SL_PATH_HI, SL_ESTOP) = range(12)
SL_TANK = 12
SL_LIVE = SL_TANK + TANK_FIELDS
SL_FORCE_HW = SL_LIVE + LV_HW
STYLUS_LIMITS = SL_LIVE + LIVE_FIELDS


def _message_range(cls, name: str) -> tuple[float, float]:
    meta = {f.name: f.metadata for f in fields(cls)}[name]
    lo, hi = meta.get("lo"), meta.get("hi")
    return (-math.inf if lo is None else lo), (math.inf if hi is None else hi)


def axis_limits(k_max: float, b_max: float, force_max: float, fade_s: float, max_valid_s: float,
                tank: TankParams | None = WHEEL_TANK, period_s: float = 0.002) -> np.ndarray:
    """The limits record of one axis: the device's ceilings, the fade, the ranges
    of :class:`ImpedanceCommand` (a field outside them is rejected) and the energy
    tank (None: passivity off) for a servo period ``period_s``."""
    lim = np.zeros(AXIS_LIMITS)
    write_tank_limits(lim, L_TANK, tank, period_s)
    lim[[L_K_MAX, L_B_MAX, L_FORCE_MAX, L_FADE, L_MAX_VALID, L_FUTURE, L_FORCE_HW]] = (
        k_max, b_max, force_max, fade_s, max_valid_s, FUTURE_TOLERANCE_S, force_max)
    lim[L_K_HI] = _message_range(ImpedanceCommand, "stiffness")[1]
    lim[L_B_HI] = _message_range(ImpedanceCommand, "damping")[1]
    lim[L_SP_LO], lim[L_SP_HI] = _message_range(ImpedanceCommand, "setpoint_rad")
    lim[L_SPR_LO], lim[L_SPR_HI] = _message_range(ImpedanceCommand, "setpoint_rate_rad_s")
    lim[L_FL_HI] = _message_range(ImpedanceCommand, "force_limit")[1]
    return lim


def stylus_limits(k_max: float, b_max: float, force_peak: float, fade_s: float, max_valid_s: float,
                  tank: TankParams | None = STYLUS_TANK, period_s: float = 0.001) -> np.ndarray:
    """The limits record of a stylus (see :func:`axis_limits`)."""
    lim = np.zeros(STYLUS_LIMITS)
    write_tank_limits(lim, SL_TANK, tank, period_s)
    lim[[SL_K_MAX, SL_B_MAX, SL_FORCE_PEAK, SL_FADE, SL_MAX_VALID, SL_FUTURE, SL_FORCE_HW]] = (
        k_max, b_max, force_peak, fade_s, max_valid_s, FUTURE_TOLERANCE_S, force_peak)
    lim[SL_K_HI] = _message_range(StylusImpedanceCommand, "stiffness")[1]
    lim[SL_B_HI] = _message_range(StylusImpedanceCommand, "damping")[1]
    lim[SL_FL_HI] = _message_range(StylusImpedanceCommand, "force_limit")[1]
    lim[SL_PATH_LO], lim[SL_PATH_HI] = _message_range(StylusImpedanceCommand, "path_m")
    return lim


def set_estop_word(lim: np.ndarray, latched: bool) -> None:
    """Latch (or release) zero force in a servo loop reading ``lim`` (an axis or a stylus
    limits record): one aligned float64 store, which the loop sees from its next cycle."""
    if lim.size not in (AXIS_LIMITS, STYLUS_LIMITS):
        raise ValueError(f"not a limits record ({lim.size} fields)")
    lim[L_ESTOP if lim.size == AXIS_LIMITS else SL_ESTOP] = 1.0 if latched else 0.0


def _live_at(lim: np.ndarray) -> tuple[int, int]:
    """(where the live-limits fields start, the force-ceiling word) of a limits record."""
    if lim.size == AXIS_LIMITS:
        return L_LIVE, L_FORCE_MAX
    if lim.size == STYLUS_LIMITS:
        return SL_LIVE, SL_FORCE_PEAK
    raise ValueError(f"not a limits record ({lim.size} fields)")


class LiveLimits:
    """Python's side of the live limits of one limits record ``lim`` (an axis's or a
    stylus's), which a servo loop may be reading: :meth:`set_force_max` publishes a new
    force ceiling through the record's seqlock block (one writer at a time), and the loop
    takes it at its next poll. Nothing here stores into the words the loop renders with."""

    def __init__(self, lim: np.ndarray):
        at, self._force_at = _live_at(lim)
        self.lim = lim
        #: the ceiling the record was made with: the most a live value may be (N or N·m)
        self.hardware = float(lim[at + LV_HW])
        self._writer = WriterLock(lim[at + LV_BLOCK:at + LV_BLOCK + 1 + LIVE_RECORD])

    def set_force_max(self, force_max: float) -> None:
        """The loop renders at most ``force_max`` from its next cycle; ValueError (nothing
        published) unless ``0 <= force_max <= hardware``."""
        force_max = float(force_max)
        if not (math.isfinite(force_max) and 0.0 <= force_max <= self.hardware):
            raise ValueError(f"a live force ceiling must be in [0, {self.hardware:g}] (got {force_max!r})")
        record = np.zeros(LIVE_RECORD)
        record[LV_FORCE_MAX] = force_max
        self._writer.write(record)

    @property
    def force_max(self) -> float:
        """The ceiling the loop renders with now (what it took last)."""
        return float(self.lim[self._force_at])


def new_axis_block() -> np.ndarray:
    return new_block(AXIS_RECORD)


def new_stylus_block() -> np.ndarray:
    return new_block(STYLUS_RECORD)


def new_axis_active(tank: TankParams | None = WHEEL_TANK) -> np.ndarray:
    """The active record of one axis, its tank at E(0) (NaN: no tank)."""
    a = np.zeros(AXIS_ACTIVE)
    a[A_SEQ] = 0.0   # block sequence 0: nothing written yet
    init_tank_state(a, A_TANK, tank)
    return a


def new_stylus_active(tank: TankParams | None = STYLUS_TANK) -> np.ndarray:
    a = np.zeros(STYLUS_ACTIVE)
    init_tank_state(a, S_TANK, tank)
    return a


# -- shared pieces -----------------------------------------------------------------
@njit(nogil=True, cache=True)
def fade_gain(expires_s, fade_s, now):
    """1 until ``expires_s``, then a linear ramp to 0 over ``fade_s`` (as
    :func:`lbg_net.control.render.fade_gain`)."""
    over = now - expires_s
    if over <= 0.0:
        return 1.0
    if over >= fade_s:
        return 0.0
    return 1.0 - over / fade_s


@njit(nogil=True, cache=True)
def clamp_scalar(value, force_max):
    """Clip to ``[-force_max, force_max]``; non-finite -> 0."""
    if not math.isfinite(value):
        return 0.0
    return min(max(value, -force_max), force_max)


@njit(nogil=True, cache=True)
def clamp_vector3(f, force_max):
    """Scale ``f`` (3,) in place to ``|f| <= force_max``; any non-finite -> zeros."""
    if not (math.isfinite(f[0]) and math.isfinite(f[1]) and math.isfinite(f[2])):
        f[0] = f[1] = f[2] = 0.0
        return
    norm = math.sqrt(f[0] * f[0] + f[1] * f[1] + f[2] * f[2])
    if norm > force_max:
        scale = force_max / norm
        f[0] *= scale
        f[1] *= scale
        f[2] *= scale


@njit(nogil=True, cache=True)
def _validity_reason(received, expires, now, max_valid, future):
    if not math.isfinite(received) or math.isnan(expires) or expires == -math.inf:
        return REASON_NONFINITE
    if received > now + future or expires > received + max_valid or now - received > max_valid:
        return REASON_STALE
    return REASON_NONE


@njit(nogil=True, cache=True)
def take_live_limits(lim, at, force_at):
    """Take a live-limits record Python published at ``lim[at + LV_BLOCK:]`` (see the
    module doc) if there is a new one: the force ceiling ``lim[force_at]`` becomes its
    value, clipped to the hardware's (``lim[at + LV_HW]``; a non-finite or negative one
    is ignored). Mid-write: the old ceiling stays, the loop looks again next cycle."""
    if lim[at + LV_BLOCK] == lim[at + LV_TAKEN]:
        return
    b, c = at + LV_BLOCK, at + LV_COPY
    seq = seqlock_read(lim[b:b + 1 + LIVE_RECORD], lim[c:c + LIVE_RECORD], READ_TRIES)
    if seq < 0.0:
        return
    lim[at + LV_TAKEN] = seq
    f = lim[c + LV_FORCE_MAX]
    if math.isfinite(f) and f >= 0.0:
        lim[force_at] = min(f, lim[at + LV_HW])


# -- one axis ----------------------------------------------------------------------
@njit(nogil=True, cache=True)
def accept_axis(record, lim, now, active):
    """Check ``record`` into ``active`` (see the module doc); returns the reason (0: ok)."""
    active[A_PRESENT] = 0.0
    reason = REASON_NONE
    if record[A_PRESENT] != 0.0:
        k, b = record[A_STIFFNESS], record[A_DAMPING]
        sp, spr, fl = record[A_SETPOINT], record[A_SETPOINT_RATE], record[A_FORCE_LIMIT]
        if not (math.isfinite(k) and math.isfinite(b) and math.isfinite(sp) and math.isfinite(spr)
                and math.isfinite(fl)):
            reason = REASON_NONFINITE
        elif not (0.0 <= k <= lim[L_K_HI] and 0.0 <= b <= lim[L_B_HI] and lim[L_SP_LO] <= sp <= lim[L_SP_HI]
                  and lim[L_SPR_LO] <= spr <= lim[L_SPR_HI] and 0.0 <= fl <= lim[L_FL_HI]):
            reason = REASON_RANGE
        else:
            reason = _validity_reason(record[A_RECEIVED], record[A_EXPIRES], now, lim[L_MAX_VALID], lim[L_FUTURE])
        if reason == REASON_NONE:
            active[A_STIFFNESS] = min(k, lim[L_K_MAX])
            active[A_DAMPING] = min(b, lim[L_B_MAX])
            active[A_SETPOINT] = sp
            active[A_SETPOINT_RATE] = spr
            active[A_FORCE_LIMIT] = min(fl, lim[L_FORCE_MAX])
            active[A_RECEIVED] = record[A_RECEIVED]
            active[A_EXPIRES] = record[A_EXPIRES]
            active[A_PRESENT] = 1.0
    active[A_REASON] = reason
    return reason


@njit(nogil=True, cache=True)
def take_new_record(block, scratch, active, seq_index):
    """Copy ``block``'s record into ``scratch`` if its sequence differs from the one
    kept in ``active[seq_index]`` (then updated); False if nothing new (or mid-write:
    the old command stays, the loop looks again next cycle)."""
    if block[0] == active[seq_index]:
        return False
    seq = seqlock_read(block, scratch, READ_TRIES)
    if seq < 0.0:
        return False
    active[seq_index] = seq
    return True


@njit(nogil=True, cache=True)
def poll_axis(block, scratch, lim, now, active):
    """Take new live limits into ``lim`` and the newest record of ``block`` into
    ``active``, if they changed."""
    take_live_limits(lim, L_LIVE, L_FORCE_MAX)
    if take_new_record(block, scratch, active, A_SEQ):
        accept_axis(scratch, lim, now, active)


@njit(nogil=True, cache=True)
def axis_torque(active, lim, angle, rate, now):
    """Torque (clamped to the command's and the device's limit, then let through the
    energy tank) for one axis; zero (tank unchanged) for a non-finite sample."""
    torque = 0.0
    if active[A_PRESENT] != 0.0 and lim[L_ESTOP] == 0.0:
        gain = fade_gain(active[A_EXPIRES], lim[L_FADE], now)
        if gain != 0.0:
            raw = (-active[A_STIFFNESS] * (angle - active[A_SETPOINT])
                   - active[A_DAMPING] * (rate - active[A_SETPOINT_RATE]))
            torque = clamp_scalar(clamp_scalar(gain * raw, active[A_FORCE_LIMIT]), lim[L_FORCE_MAX])
    return tank_scalar(active, A_TANK, lim, L_TANK, torque, angle, rate)


# -- stylus ------------------------------------------------------------------------
@njit(nogil=True, cache=True)
def _path_reason(record, lim):
    n = record[S_N_POINTS]
    if not (n >= 1.0 and n <= MAX_PATH_POINTS and n == math.floor(n)):
        return REASON_PATH
    for i in range(3 * int(n)):
        p = record[S_PATH + i]
        if not (math.isfinite(p) and lim[SL_PATH_LO] <= p <= lim[SL_PATH_HI]):
            return REASON_PATH
    return REASON_NONE


@njit(nogil=True, cache=True)
def accept_stylus(record, lim, now, active):
    """Check ``record`` into ``active`` and precompute its segments (as
    :class:`lbg_net.control.paths.Polyline` does); returns the reason (0: ok)."""
    active[S_PRESENT] = 0.0
    reason = REASON_NONE
    if record[S_PRESENT] != 0.0:
        k, b, fl = record[S_STIFFNESS], record[S_DAMPING], record[S_FORCE_LIMIT]
        if not (math.isfinite(k) and math.isfinite(b) and math.isfinite(fl)):
            reason = REASON_NONFINITE
        elif not (0.0 <= k <= lim[SL_K_HI] and 0.0 <= b <= lim[SL_B_HI] and 0.0 <= fl <= lim[SL_FL_HI]):
            reason = REASON_RANGE
        else:
            reason = _path_reason(record, lim)
        if reason == REASON_NONE:
            reason = _validity_reason(record[S_RECEIVED], record[S_EXPIRES], now, lim[SL_MAX_VALID], lim[SL_FUTURE])
        if reason == REASON_NONE:
            n = int(record[S_N_POINTS])
            for i in range(3 * n):
                active[S_PATH + i] = record[S_PATH + i]
            n_seg = max(1, n - 1)
            for s in range(n_seg):
                len2 = 0.0
                for d in range(3):
                    ab = record[S_PATH + 3 * (s + 1) + d] - record[S_PATH + 3 * s + d] if n > 1 else 0.0
                    active[S_AB + 3 * s + d] = ab
                    len2 += ab * ab
                active[S_INV_LEN2 + s] = 1.0 / len2 if len2 > 0.0 else 0.0
            active[S_N_POINTS] = n
            active[S_STIFFNESS] = min(max(k, 0.0), lim[SL_K_MAX])
            active[S_DAMPING] = min(max(b, 0.0), lim[SL_B_MAX])
            active[S_FORCE_LIMIT] = min(max(fl, 0.0), lim[SL_FORCE_PEAK])
            active[S_RECEIVED] = record[S_RECEIVED]
            active[S_EXPIRES] = record[S_EXPIRES]
            active[S_PRESENT] = 1.0
    active[S_REASON] = reason
    return reason


@njit(nogil=True, cache=True)
def poll_stylus(block, scratch, lim, now, active):
    """Take new live limits into ``lim`` and the newest record of ``block`` into
    ``active``, if they changed."""
    take_live_limits(lim, SL_LIVE, SL_FORCE_PEAK)
    if take_new_record(block, scratch, active, S_SEQ):
        accept_stylus(scratch, lim, now, active)


@njit(nogil=True, cache=True)
def closest_on_path(active, x):
    """The point (a 3-tuple) of the active path closest to ``x`` (first segment on
    ties, as :meth:`lbg_net.control.paths.Polyline.closest`)."""
    n_seg = max(1, int(active[S_N_POINTS]) - 1)
    best = math.inf
    p0 = p1 = p2 = 0.0
    for s in range(n_seg):
        a0, a1, a2 = active[S_PATH + 3 * s], active[S_PATH + 3 * s + 1], active[S_PATH + 3 * s + 2]
        b0, b1, b2 = active[S_AB + 3 * s], active[S_AB + 3 * s + 1], active[S_AB + 3 * s + 2]
        r0, r1, r2 = x[0] - a0, x[1] - a1, x[2] - a2
        t = min(max((r0 * b0 + r1 * b1 + r2 * b2) * active[S_INV_LEN2 + s], 0.0), 1.0)
        d0, d1, d2 = r0 - t * b0, r1 - t * b1, r2 - t * b2
        dist2 = d0 * d0 + d1 * d1 + d2 * d2
        if dist2 < best:
            best = dist2
            p0, p1, p2 = a0 + t * b0, a1 + t * b1, a2 + t * b2
    return p0, p1, p2


@njit(nogil=True, cache=True)
def stylus_force(active, lim, x, v, now, out):
    """Guidance force (N) at tool position ``x`` (m), velocity ``v`` (m/s) into ``out``
    (3,): f = -K (x - x_d) - B v, faded, clamped to the command's then the device's
    peak force, let through the energy tank; zero without a valid command or for a
    non-finite sample (tank unchanged)."""
    out[0] = out[1] = out[2] = 0.0
    if active[S_PRESENT] != 0.0 and lim[SL_ESTOP] == 0.0:
        gain = fade_gain(active[S_EXPIRES], lim[SL_FADE], now)
        if gain != 0.0 and math.isfinite(x[0] + x[1] + x[2] + v[0] + v[1] + v[2]):
            _path_force(active, lim, x, v, gain, out)
    tank_vector3(active, S_TANK, lim, SL_TANK, out, x, v)


@njit(nogil=True, cache=True)
def _path_force(active, lim, x, v, gain, out):
    t0, t1, t2 = closest_on_path(active, x)
    k, b = active[S_STIFFNESS], active[S_DAMPING]
    out[0] = gain * (-k * (x[0] - t0) - b * v[0])
    out[1] = gain * (-k * (x[1] - t1) - b * v[1])
    out[2] = gain * (-k * (x[2] - t2) - b * v[2])
    clamp_vector3(out, active[S_FORCE_LIMIT])
    clamp_vector3(out, lim[SL_FORCE_PEAK])


# -- the stylus sample a servo loop publishes (simulated or OpenHaptics) ---------
(SS_STAMP, SS_X, SS_V, SS_FORCE) = (0, 1, 4, 7)
SS_BUTTONS, SS_FAULT, SS_REASON, SS_TANK = 10, 11, 12, 13
STYLUS_SAMPLE = 14


def new_stylus_sample_block() -> np.ndarray:
    return new_block(STYLUS_SAMPLE)


@njit(nogil=True, cache=True)
def fill_stylus_sample(sample, now, x, v, force, buttons, fault, active):
    """The sample record: ``fault`` plus :data:`FAULT_COMMAND` while the latest
    command stands rejected; the tank level (J, NaN without a tank)."""
    sample[SS_STAMP] = now
    for d in range(3):
        sample[SS_X + d] = x[d]
        sample[SS_V + d] = v[d]
        sample[SS_FORCE + d] = force[d]
    sample[SS_BUTTONS] = buttons
    reason = active[S_REASON]
    sample[SS_FAULT] = fault | (FAULT_COMMAND if reason != 0.0 else 0)
    sample[SS_REASON] = reason
    sample[SS_TANK] = active[S_TANK]
