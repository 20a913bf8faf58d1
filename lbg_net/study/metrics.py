"""Performance metrics of the thesis's user studies (ch. 2.2.2, 3.6, 4.3.3).

All inputs are numpy arrays in SI units sampled over one trial: time ``t``
(N,) in s, positions ``x`` (N, D) in m.  Rows with non-finite values are
dropped where a metric can do without them (the docstring says so).

Ch. 2: completion time, path length, N-MS (eq. 1), AAE (eq. 2).
Ch. 3: RMSE between the drilled and the planned path, average bone
temperature, thermal-necrosis exposure.
Ch. 4: number of collisions, completion time, average closeness to obstacles.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from lbg_net.control.paths import Polyline
from lbg_net.control.paths import path_length as _polyline_length

# An acceleration range below this fraction of (position range / T^2) is
# rounding noise of a constant-velocity motion, not a real acceleration change.
_ACCEL_RANGE_RTOL = 1e-6


def _as_2d(x: np.ndarray) -> np.ndarray:
    a = np.asarray(x, dtype=float)
    return a[:, None] if a.ndim == 1 else a


def _finite_rows(t: np.ndarray, x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    t = np.asarray(t, dtype=float).reshape(-1)
    x = _as_2d(x)
    if x.shape[0] != t.shape[0]:
        raise ValueError(f"t has {t.shape[0]} samples, x has {x.shape[0]}")
    keep = np.isfinite(t) & np.all(np.isfinite(x), axis=1)
    return t[keep], x[keep]


def completion_time(t: np.ndarray) -> float:
    """Completion time T (s): last minus first finite time stamp of the trial."""
    tt = np.asarray(t, dtype=float)
    tt = tt[np.isfinite(tt)]
    return float(tt.max() - tt.min()) if tt.size else 0.0


def path_length(x: np.ndarray) -> float:
    """Length (m) of the path traversed, sum of |x_{i+1} - x_i|; non-finite rows skipped."""
    return _polyline_length(x)


def motion_smoothness_cost(t: np.ndarray, x: np.ndarray) -> float:
    """MS = (1/T) sqrt(1/2 integral |j|^2 dt) on normalised acceleration (the part of eq. 1 under 1 -).

    Acceleration is obtained from the position by two finite-difference
    derivatives (``np.gradient``, second order, non-uniform ``t`` allowed)
    and normalised to [0, 1] with one min-max over all axes and samples --
    "the acceleration data ... are normalized in a range of 0 through 1"
    (ch. 2.2.2).  One common scale keeps the direction of the acceleration;
    the offset does not change the jerk.  The jerk j is the time derivative
    of the normalised acceleration, so it has units 1/s and MS has units
    s^-3/2: compare trials of the same sampling only.

    A constant acceleration (including a constant-velocity line) has zero
    jerk and MS = 0.  Needs >= 3 finite samples; returns 0 otherwise.
    Differentiating three times amplifies noise: low-pass noisy positions first.
    """
    t, x = _finite_rows(t, x)
    if t.shape[0] < 3:
        return 0.0
    duration = float(t[-1] - t[0])
    if duration <= 0:
        raise ValueError("time stamps must increase")
    v = np.gradient(x, t, axis=0, edge_order=2)
    a = np.gradient(v, t, axis=0, edge_order=2)
    a_range = float(a.max() - a.min())
    x_range = float(np.ptp(x)) if x.size else 0.0
    if a_range <= _ACCEL_RANGE_RTOL * max(x_range, np.finfo(float).tiny) / duration**2:
        return 0.0
    a_norm = (a - a.min()) / a_range
    j = np.gradient(a_norm, t, axis=0, edge_order=2)
    j2 = np.einsum("ij,ij->i", j, j)
    integral = float(np.trapezoid(j2, t))
    return float(np.sqrt(0.5 * integral) / duration)


def normalized_motion_smoothness(t: np.ndarray, x: np.ndarray) -> float:
    """N-MS = 1 - MS (eq. 1), MS from :func:`motion_smoothness_cost` clipped to [0, 1].

    The thesis normalises "the acceleration data and MS ... in a range of 0
    through 1"; clipping MS to [0, 1] keeps N-MS in [0, 1] for every trial
    without needing the other trials of the study.  1 is perfectly smooth.
    """
    return 1.0 - min(max(motion_smoothness_cost(t, x), 0.0), 1.0)


def wrap_degrees(angle: float | np.ndarray) -> float | np.ndarray:
    """Wrap angle(s) in degrees to [-180, 180)."""
    w = (np.asarray(angle, dtype=float) + 180.0) % 360.0 - 180.0
    return float(w) if w.ndim == 0 else w


def angular_errors(x: np.ndarray, desired: np.ndarray, min_step: float = 1e-9) -> np.ndarray:
    """alpha_i (degrees) between the motion tangent and the desired direction (eq. 2).

    The motion tangent of step i is ``x[i+1] - x[i]``.  In 2-D alpha is
    signed (counter-clockwise from the desired direction to the motion),
    wrapped to [-180, 180); in 3-D there is no sign and alpha is the
    unsigned angle in [0, 180].

    Parameters
    ----------
    x : (N, D) positions
    desired : (D,) one direction for the whole trial, (N-1, D) one per step,
        or (N, D) one per sample (the first N-1 are used, at each step's start)
    min_step : float
        Steps shorter than this (m), a zero desired direction, or non-finite
        values have no tangent and are skipped.

    Returns
    -------
    ndarray (K,), K <= N-1
    """
    xx = _as_2d(x)
    steps = np.diff(xx, axis=0)
    d = np.asarray(desired, dtype=float)
    if d.ndim == 1:
        d = np.broadcast_to(d, steps.shape)
    elif d.shape[0] == xx.shape[0]:
        d = d[:-1]
    if d.shape != steps.shape:
        raise ValueError(f"desired has shape {d.shape}, expected {steps.shape[1:]} or "
                         f"({steps.shape[0]} or {xx.shape[0]}, {steps.shape[1]})")
    ok = (np.all(np.isfinite(steps), axis=1) & np.all(np.isfinite(d), axis=1)
          & (np.linalg.norm(steps, axis=1) > min_step) & (np.linalg.norm(d, axis=1) > 0))
    s, d = steps[ok], d[ok]
    dot = np.einsum("ij,ij->i", s, d)
    if s.shape[1] == 2:
        cross = d[:, 0] * s[:, 1] - d[:, 1] * s[:, 0]
        return wrap_degrees(np.degrees(np.arctan2(cross, dot))).reshape(-1)
    cross = np.linalg.norm(np.cross(d, s), axis=1) if s.shape[1] == 3 else \
        np.sqrt(np.maximum(np.einsum("ij,ij->i", s, s) * np.einsum("ij,ij->i", d, d) - dot**2, 0))
    return np.degrees(np.arctan2(cross, dot))


def average_angular_error(x: np.ndarray, desired: np.ndarray, min_step: float = 1e-9) -> float:
    """AAE = (1/N) sum |alpha_i| in degrees (eq. 2); NaN if no step has a tangent."""
    alpha = angular_errors(x, desired, min_step)
    return float(np.mean(np.abs(alpha))) if alpha.size else float("nan")


def desired_directions_from_path(x: np.ndarray, path: Polyline) -> np.ndarray:
    """Direction of the desired gesture per step: tangent of the reference segment closest
    to each step's start point.  Shape (N-1, D); use with :func:`average_angular_error`."""
    xx = _as_2d(x)
    starts = xx[:-1]
    out = np.full(starts.shape, np.nan)
    ok = np.all(np.isfinite(starts), axis=1)
    if np.any(ok):
        _, seg, _, _ = path.closest_many(starts[ok])
        lengths = path.segment_lengths[seg]
        ab = path.points[np.minimum(seg + 1, path.points.shape[0] - 1)] - path.points[seg]
        out[ok] = np.where(lengths[:, None] > 0, ab / np.where(lengths > 0, lengths, 1)[:, None],
                           np.nan)
    return out


def rmse_to_path(x: np.ndarray, planned: Polyline | np.ndarray) -> float:
    """RMSE (m) between a drilled path and a planned path (ch. 3.6).

    sqrt(mean_i dist(x_i, planned)^2), dist to the closest point of the
    planned polyline; non-finite rows of ``x`` skipped; NaN if none remain.
    """
    poly = planned if isinstance(planned, Polyline) else Polyline(planned)
    xx = _as_2d(x)
    xx = xx[np.all(np.isfinite(xx), axis=1)]
    if xx.shape[0] == 0:
        return float("nan")
    _, _, _, dist = poly.closest_many(xx)
    return float(np.sqrt(np.mean(dist**2)))


def average_temperature(temperature: np.ndarray) -> float:
    """Average bone temperature over the trial (mean of the finite samples, degC)."""
    temp = np.asarray(temperature, dtype=float)
    temp = temp[np.isfinite(temp)]
    return float(np.mean(temp)) if temp.size else float("nan")


@dataclass(frozen=True)
class ThermalExposure:
    """Longest continuous exposure above one necrosis threshold (ch. 3.4)."""

    threshold_c: float
    allowed_s: float
    longest_s: float
    exceeded: bool


# Bone necrosis thresholds quoted in ch. 3: > 60 degC at once; 50 degC for 30 s;
# 47 degC for 60 s; 45 degC for 600 s.
NECROSIS_THRESHOLDS: tuple[tuple[float, float], ...] = (
    (60.0, 0.0), (50.0, 30.0), (47.0, 60.0), (45.0, 600.0))


def thermal_necrosis(t: np.ndarray, temperature: np.ndarray,
                     thresholds: tuple[tuple[float, float], ...] = NECROSIS_THRESHOLDS
                     ) -> list[ThermalExposure]:
    """Exposure per threshold: the longest run of consecutive samples at or above it
    (strictly above for an allowed time of 0), measured first-to-last sample.
    ``exceeded`` is True when that run lasts at least the allowed time (any sample
    counts for an allowed time of 0)."""
    tt, temp = _finite_rows(t, temperature)
    temp = temp[:, 0]
    out = []
    for threshold, allowed in thresholds:
        hot = temp > threshold if allowed == 0 else temp >= threshold
        longest = 0.0
        any_hot = bool(np.any(hot))
        if any_hot:
            edges = np.diff(np.concatenate(([0], hot.astype(int), [0])))
            starts, ends = np.flatnonzero(edges == 1), np.flatnonzero(edges == -1) - 1
            longest = float(np.max(tt[ends] - tt[starts]))
        exceeded = any_hot if allowed == 0 else (any_hot and longest >= allowed)
        out.append(ThermalExposure(threshold, allowed, longest, exceeded))
    return out


def count_collisions(collision_flag: np.ndarray) -> int:
    """Number of collisions: rising edges of the flag (a trial starting in contact counts one).

    Non-zero means colliding; NaN counts as not colliding.
    """
    f = np.asarray(collision_flag, dtype=float).reshape(-1)
    on = np.nan_to_num(f, nan=0.0) != 0
    if on.size == 0:
        return 0
    return int(on[0]) + int(np.count_nonzero(on[1:] & ~on[:-1]))


def average_closeness(distance: np.ndarray, valid: np.ndarray | None = None,
                      range_max: float | None = None) -> float:
    """Average closeness to obstacles (m, ch. 4.3.3): mean sensed obstacle distance
    over the samples where the reading is valid.

    A sample counts when it is finite, >= 0, <= ``range_max`` (if given; a
    reading beyond range means "no obstacle", not a distance) and ``valid``
    (if given) is true.  NaN if no sample counts.
    """
    d = np.asarray(distance, dtype=float).reshape(-1)
    ok = np.isfinite(d) & (d >= 0)
    if range_max is not None:
        ok &= d <= range_max
    if valid is not None:
        v = np.asarray(valid).reshape(-1)
        if v.shape != d.shape:
            raise ValueError(f"valid has shape {v.shape}, distance {d.shape}")
        ok &= v.astype(bool)
    return float(np.mean(d[ok])) if np.any(ok) else float("nan")
