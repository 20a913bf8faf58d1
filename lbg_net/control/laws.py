"""Guidance laws of the thesis, in SI units, ending in the device limits.

Every law returns what a guidance service needs to send as an impedance
command -- the *effective* stiffness and damping the device should render
around a set-point -- plus the force at the current state (for simulation,
logging, or a device that takes raw forces).  The device renders

    f = -K_eff (theta - theta_hat) - B_eff (theta_dot - theta_hat_dot),

clipped to its force limit, at its own servo rate.

Laws (thesis equation numbers):

* eq. 9 / 16 -- path guidance  f = -K (x - x_d), x_d the closest point of the
  reference polyline:                                  :func:`path_guidance`
* eq. 24 -- VIC  f = -K (theta - theta_hat) - B (theta_dot - theta_hat_dot): :func:`vic`
* eq. 35 -- SG-VIC steering  f_s = -K / (d sin phi) (theta_s - theta_hat_s):
  :func:`sg_vic_steering`
* eq. 36 -- SG-VIC pedal  f_p = -K |v| cos phi (theta_p - theta_hat_p): :func:`sg_vic_pedal`
* eq. 37 / 38 -- MG-VIC: the same scalings applied to a damping term as well:
  :func:`mg_vic_steering`, :func:`mg_vic_pedal`
* modes ``none`` and ``constant`` (CS-HG, 118 N/m) are gain choices, see
  :class:`lbg_net.control.modulation.GainSchedule`; :func:`wheel_pedal_guidance`
  dispatches the ch. 4 modes.

Singular and invalid cases (see docs/control.md):

* eq. 35/37: ``d sin phi`` is floored at ``ObstacleScaling.lateral_floor``
  (head-on approach or contact, d = 0, phi = 0); the effective gain is then
  saturated at the axis ``k_max`` / ``b_max``.  ``|phi|`` is used (the sensor
  may sign the angle) and clipped to pi/2, so an obstacle beside or behind
  acts like one beside: continuous in phi.
* eq. 36/38: ``cos phi`` is clipped at 0 (moving away from / beside the
  obstacle gives no pedal gain); ``|v| = 0`` gives zero gain exactly.
* no obstacle in range (d non-finite, d < 0, d > range_max, phi non-finite;
  pass d = NaN for a reading flagged invalid):
  steering uses ``d sin phi = range_max`` (the weakest in-range value) and the
  pedal uses ``cos phi = ObstacleScaling.pedal_without_obstacle`` (0 by default,
  the literal reading: no relative velocity to an obstacle).
* a non-finite gain becomes 0; a non-finite set-point zeroes its gain (the
  device cannot be pulled to an unknown target); a non-finite state sample
  drops its term from the returned force; the force is clipped and never NaN.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from enum import StrEnum
from typing import NamedTuple

import numpy as np

from lbg_net.control.limits import PHANTOM_OMNI, AxisLimits, StylusLimits
from lbg_net.control.paths import Polyline
from lbg_net.errors import ConfigError
from lbg_net.bus.messages import ImpedanceCommand, StylusImpedanceCommand


class AxisImpedance(NamedTuple):
    """Impedance command for one rotary/linear axis, after the device limits (a named
    tuple: two are built per guidance step, possibly per device sample).

    Attributes
    ----------
    stiffness : float
        K_eff (N*m/rad, N/rad at the rim, or N/m -- the units of the gains given).
    damping : float
        B_eff (same units times s).
    setpoint : float
        theta_hat (rad or m).
    setpoint_rate : float
        theta_hat_dot (rad/s or m/s).
    force : float
        Force/torque at the state the law was evaluated at, clipped to force_max.
    saturated : bool
        True if a gain or the force hit its limit.
    """

    stiffness: float
    damping: float
    setpoint: float
    setpoint_rate: float
    force: float
    saturated: bool = False

    @staticmethod
    def zero(setpoint: float = 0.0) -> AxisImpedance:
        """No guidance."""
        sp = float(setpoint) if math.isfinite(setpoint) else 0.0
        return AxisImpedance(0.0, 0.0, sp, 0.0, 0.0, False)

    def render(self, theta: float, theta_dot: float, force_max: float) -> float:
        """Force the device should output at (theta, theta_dot); never NaN."""
        return _impedance_force(self.stiffness, self.damping, theta, self.setpoint,
                                theta_dot, self.setpoint_rate, force_max)[0]


@dataclass(frozen=True)
class PathImpedance:
    """Result of eq. 9/16 for a stylus.

    Attributes
    ----------
    stiffness : float, N/m (after limits)
    damping : float, N*s/m (after limits; 0 unless a damping gain was given)
    target : ndarray (D,), x_d, the closest path point
    force : ndarray (D,), N, clipped to the peak force
    distance : float, |x - x_d| (m)
    segment : int, path segment holding x_d
    saturated : bool, stiffness, damping or force limit hit
    valid : bool, False when x was not finite (then everything is zero)
    """

    stiffness: float
    damping: float
    target: np.ndarray
    force: np.ndarray
    distance: float
    segment: int
    saturated: bool
    valid: bool = True


@dataclass(frozen=True)
class ObstacleScaling:
    """Parameters of the obstacle geometry in eq. 35-38.

    Attributes
    ----------
    lateral_floor : float, m, > 0
        Floor of ``d sin phi`` (eq. 35/37); the steering scale is at most
        ``1 / lateral_floor``.
    range_max : float, m, > lateral_floor
        Sensor range: readings beyond it mean "no obstacle".  The steering
        scale without an obstacle is ``1 / range_max``.
    pedal_without_obstacle : float in [0, 1]
        ``cos phi`` used for the pedal when there is no obstacle (0: no pedal
        guidance away from obstacles, the literal eq. 36).
    """

    lateral_floor: float = 0.05
    range_max: float = 3.0
    pedal_without_obstacle: float = 0.0

    def __post_init__(self) -> None:
        if not (math.isfinite(self.lateral_floor) and self.lateral_floor > 0):
            raise ConfigError(f"must be > 0 (got {self.lateral_floor!r})", key="lateral_floor")
        if not (math.isfinite(self.range_max) and self.range_max > self.lateral_floor):
            raise ConfigError(f"must be finite and > lateral_floor (got {self.range_max!r})",
                              key="range_max")
        if not 0.0 <= self.pedal_without_obstacle <= 1.0:
            raise ConfigError(f"must be in [0, 1] (got {self.pedal_without_obstacle!r})",
                              key="pedal_without_obstacle")

    def obstacle_valid(self, d: float, phi: float) -> bool:
        return (math.isfinite(d) and math.isfinite(phi) and 0.0 <= d <= self.range_max)

    def steering_scale(self, d: float, phi: float) -> float:
        """1 / max(d |sin phi|, lateral_floor) (eq. 35/37), 1/range_max with no obstacle."""
        if not self.obstacle_valid(d, phi):
            return 1.0 / self.range_max
        lateral = d * math.sin(min(abs(phi), math.pi / 2))
        return 1.0 / max(lateral, self.lateral_floor)

    def pedal_scale(self, speed: float, d: float, phi: float) -> float:
        """|v| max(cos phi, 0) (eq. 36/38); 0 for |v| = 0 or a non-finite speed."""
        if not (math.isfinite(speed) and speed > 0.0):
            return 0.0
        if not self.obstacle_valid(d, phi):
            return speed * self.pedal_without_obstacle
        return speed * max(math.cos(phi), 0.0)


_finite = math.isfinite


def _impedance_force(k: float, b: float, theta: float, theta_hat: float, theta_dot: float,
                     theta_hat_dot: float, force_max: float) -> tuple[float, bool]:
    """Clipped -k e - b e_dot; terms with non-finite inputs are dropped."""
    f = 0.0
    if k != 0.0 and _finite(theta) and _finite(theta_hat):
        f -= k * (theta - theta_hat)
    if b != 0.0 and _finite(theta_dot) and _finite(theta_hat_dot):
        f -= b * (theta_dot - theta_hat_dot)
    if not math.isfinite(f):
        return 0.0, True
    clipped = min(max(f, -force_max), force_max)
    return clipped, clipped != f


def _axis(theta: float, theta_hat: float, theta_dot: float, theta_hat_dot: float,
          k_raw: float, b_raw: float, limits: AxisLimits) -> AxisImpedance:
    """Apply set-point validity and the axis limits to raw effective gains."""
    theta, theta_hat = float(theta), float(theta_hat)
    theta_dot, theta_hat_dot = float(theta_dot), float(theta_hat_dot)
    k_raw, b_raw = float(k_raw), float(b_raw)
    if not _finite(k_raw):
        k_raw = 0.0
    if not _finite(b_raw):
        b_raw = 0.0
    if not _finite(theta_hat):
        k_raw, theta_hat = 0.0, 0.0
    if not _finite(theta_hat_dot):
        b_raw, theta_hat_dot = 0.0, 0.0
    k = limits.clamp_stiffness(k_raw)
    b = limits.clamp_damping(b_raw)
    force, force_sat = _impedance_force(k, b, theta, theta_hat, theta_dot, theta_hat_dot,
                                        limits.force_max)
    saturated = force_sat or k != max(k_raw, 0.0) or b != max(b_raw, 0.0)
    return AxisImpedance(k, b, theta_hat, theta_hat_dot, force, saturated)


def vic(theta: float, theta_hat: float, theta_dot: float, theta_hat_dot: float,
        k: float, b: float, limits: AxisLimits) -> AxisImpedance:
    """Variable impedance control, eq. 24: f = -K (theta - theta_hat) - B (theta_dot - theta_hat_dot)."""
    return _axis(theta, theta_hat, theta_dot, theta_hat_dot, k, b, limits)


def sg_vic_steering(theta_s: float, theta_s_hat: float, k_lbg: float, d: float, phi: float,
                    limits: AxisLimits, scaling: ObstacleScaling = ObstacleScaling(),
                    theta_s_hat_dot: float = 0.0) -> AxisImpedance:
    """SG-VIC steering, eq. 35: f_s = -K_LbG / (d sin phi) (theta_s - theta_hat_s).

    ``k_lbg`` has the units of the axis stiffness times metres; ``d`` in m,
    ``phi`` in rad (0 = obstacle straight ahead).  No damping term; the
    set-point rate is passed through for the command only.
    """
    k_raw = float(k_lbg) * scaling.steering_scale(float(d), float(phi))
    return _axis(theta_s, theta_s_hat, 0.0, theta_s_hat_dot, k_raw, 0.0, limits)


def sg_vic_pedal(theta_p: float, theta_p_hat: float, k_lbg: float, speed: float, d: float,
                 phi: float, limits: AxisLimits, scaling: ObstacleScaling = ObstacleScaling(),
                 theta_p_hat_dot: float = 0.0) -> AxisImpedance:
    """SG-VIC pedal, eq. 36: f_p = -K_LbG |v| cos phi (theta_p - theta_hat_p).

    ``speed`` is |v| (m/s) relative to the obstacle (use :func:`speed_of` for
    a vector); ``k_lbg`` has the units of the axis stiffness per (m/s).
    """
    k_raw = float(k_lbg) * scaling.pedal_scale(float(speed), float(d), float(phi))
    return _axis(theta_p, theta_p_hat, 0.0, theta_p_hat_dot, k_raw, 0.0, limits)


def mg_vic_steering(theta_s: float, theta_s_hat: float, theta_s_dot: float,
                    theta_s_hat_dot: float, k_lbg: float, b_lbg: float, d: float, phi: float,
                    limits: AxisLimits,
                    scaling: ObstacleScaling = ObstacleScaling()) -> AxisImpedance:
    """MG-VIC steering, eq. 37: eq. 35 plus -B_LbG / (d sin phi) (theta_s_dot - theta_hat_s_dot)."""
    scale = scaling.steering_scale(float(d), float(phi))
    return _axis(theta_s, theta_s_hat, theta_s_dot, theta_s_hat_dot,
                 float(k_lbg) * scale, float(b_lbg) * scale, limits)


def mg_vic_pedal(theta_p: float, theta_p_hat: float, theta_p_dot: float, theta_p_hat_dot: float,
                 k_lbg: float, b_lbg: float, speed: float, d: float, phi: float,
                 limits: AxisLimits,
                 scaling: ObstacleScaling = ObstacleScaling()) -> AxisImpedance:
    """MG-VIC pedal, eq. 38: eq. 36 plus -B_LbG |v| cos phi (theta_p_dot - theta_hat_p_dot)."""
    scale = scaling.pedal_scale(float(speed), float(d), float(phi))
    return _axis(theta_p, theta_p_hat, theta_p_dot, theta_p_hat_dot,
                 float(k_lbg) * scale, float(b_lbg) * scale, limits)


def speed_of(velocity: float | np.ndarray) -> float:
    """|v| of a scalar or vector velocity; NaN if any component is non-finite."""
    v = np.asarray(velocity, dtype=float).reshape(-1)
    if not np.all(np.isfinite(v)):
        return math.nan
    return float(np.linalg.norm(v))


def path_guidance(x: np.ndarray, path: Polyline, k: float,
                  limits: StylusLimits = PHANTOM_OMNI, velocity: np.ndarray | None = None,
                  b: float = 0.0) -> PathImpedance:
    """Path guidance, eq. 9 / 16: f = -K (x - x_d), x_d the closest point of ``path``.

    The thesis law has no damping; ``b`` > 0 with ``velocity`` adds -B x_dot
    (the form :class:`lbg_net.bus.messages.StylusImpedanceCommand` renders).

    Parameters
    ----------
    x : array-like (D,), tool position (m)
    path : Polyline, reference path
    k : float, stiffness K_V / K_LbG (N/m), clipped to ``[0, limits.k_max]``
    limits : StylusLimits, default Phantom Omni (222 N/m, 3.3 N peak)
    velocity : array-like (D,) or None, tool velocity (m/s) for the damping term
    b : float, damping (N*s/m), clipped to ``[0, limits.b_max]``
    """
    q = np.asarray(x, dtype=float).reshape(-1)
    if q.shape[0] != path.dim or not np.all(np.isfinite(q)):
        zero = np.zeros(path.dim)
        return PathImpedance(0.0, 0.0, path.points[0].copy(), zero, 0.0, 0, False, valid=False)
    k_raw = float(k) if math.isfinite(float(k)) else 0.0
    b_raw = float(b) if math.isfinite(float(b)) else 0.0
    k_eff = limits.clamp_stiffness(k_raw)
    b_eff = limits.clamp_damping(b_raw)
    cp = path.closest(q)
    raw_force = -k_eff * (q - cp.point)
    if b_eff > 0.0 and velocity is not None:
        v = np.asarray(velocity, dtype=float).reshape(-1)
        if v.shape == q.shape and np.all(np.isfinite(v)):
            raw_force = raw_force - b_eff * v
    force = limits.clamp_force(raw_force)
    saturated = (k_eff != max(k_raw, 0.0) or b_eff != max(b_raw, 0.0)
                 or not np.array_equal(force, raw_force))
    return PathImpedance(k_eff, b_eff, cp.point, force, cp.distance, cp.segment, saturated)


def axis_command(imp: AxisImpedance, axis: str, force_limit: float, *, seq: int,
                 stamp_s: float, valid_until_s: float):
    """The :class:`lbg_net.bus.messages.ImpedanceCommand` for ``imp`` (``axis``: steer / pedal).

    Gains must be in the message's units (N*m/rad, N*m*s/rad, torque limit in N*m).
    """
    return ImpedanceCommand(seq=seq, stamp_s=stamp_s, axis=axis, stiffness=imp.stiffness,
                            damping=imp.damping, setpoint_rad=imp.setpoint,
                            setpoint_rate_rad_s=imp.setpoint_rate, force_limit=force_limit,
                            valid_until_s=valid_until_s)


def stylus_command(res: PathImpedance, path_piece: np.ndarray, limits: StylusLimits, *,
                   seq: int, stamp_s: float, valid_until_s: float):
    """The :class:`lbg_net.bus.messages.StylusImpedanceCommand` for a path-guidance result.

    ``path_piece`` is (n, 3), e.g. :meth:`Polyline.local_piece`; an invalid
    result sends zero gains.
    """
    piece = np.asarray(path_piece, dtype=float).reshape(-1, 3)
    k, b = (res.stiffness, res.damping) if res.valid else (0.0, 0.0)
    return StylusImpedanceCommand(seq=seq, stamp_s=stamp_s, stiffness=k, damping=b,
                                  force_limit=limits.force_peak, valid_until_s=valid_until_s,
                                  path_m=tuple(float(v) for v in piece.reshape(-1)))


class VicMode(StrEnum):
    """Guidance modes of ch. 4 (wheel and pedal)."""

    NONE = "none"  # no guidance (NG)
    VIC = "vic"  # eq. 24 without obstacle scaling
    SG_VIC = "sg_vic"  # eq. 35, 36
    MG_VIC = "mg_vic"  # eq. 37, 38


@dataclass(frozen=True)
class AxisReading:
    """State of, or reference for, one axis: angle (rad) and rate (rad/s)."""

    angle: float
    rate: float = 0.0


@dataclass(frozen=True)
class ObstacleView:
    """What the robot's ultrasonic sensor sees: distance d (m) and angle φ (rad) to the
    nearest obstacle; ``valid`` False when it saw nothing (``distance_m`` is then not an
    obstacle, whatever it holds)."""

    distance_m: float = math.nan
    angle_rad: float = 0.0
    valid: bool = False


@dataclass(frozen=True)
class WheelPedalObservation:
    """What the ch. 4 laws observe at one step: both axes, the obstacle, the robot's
    speed |v| (m/s)."""

    steering: AxisReading
    pedal: AxisReading
    obstacle: ObstacleView = ObstacleView()
    speed_m_s: float = 0.0


@dataclass(frozen=True)
class WheelPedalReference:
    """The set-points the laws pull towards (θ̂, θ̂̇ of each axis, e.g. from HMM-GMR)."""

    steering: AxisReading = AxisReading(0.0)
    pedal: AxisReading = AxisReading(0.0)


@dataclass(frozen=True)
class AxisGains:
    """Learned gains of one axis: K_LbG and B_LbG in the axis's units (B ignored by SG-VIC)."""

    stiffness: float
    damping: float = 0.0


@dataclass(frozen=True)
class WheelPedalImpedance:
    steering: AxisImpedance
    pedal: AxisImpedance


def wheel_pedal_guidance(mode: VicMode | str, obs: WheelPedalObservation, ref: WheelPedalReference,
                         steer_gains: AxisGains, pedal_gains: AxisGains,
                         steering_limits: AxisLimits, pedal_limits: AxisLimits,
                         scaling: ObstacleScaling = ObstacleScaling()) -> WheelPedalImpedance:
    """Both ch. 4 axes for one mode.

    The gains come from the similarity (eq. 25/26), scaled per axis by the caller.
    ``VIC`` applies eq. 24 without obstacle scaling. An obstacle view that saw nothing
    (``valid`` False) is the laws' "no obstacle" case (d = NaN).
    """
    mode = VicMode(mode)
    s, p, rs, rp = obs.steering, obs.pedal, ref.steering, ref.pedal
    d = obs.obstacle.distance_m if obs.obstacle.valid else math.nan
    phi, v = obs.obstacle.angle_rad, obs.speed_m_s
    ks, bs, kp, bp = steer_gains.stiffness, steer_gains.damping, pedal_gains.stiffness, pedal_gains.damping
    if mode is VicMode.NONE:
        return WheelPedalImpedance(AxisImpedance.zero(rs.angle), AxisImpedance.zero(rp.angle))
    if mode is VicMode.VIC:
        return WheelPedalImpedance(vic(s.angle, rs.angle, s.rate, rs.rate, ks, bs, steering_limits),
                                   vic(p.angle, rp.angle, p.rate, rp.rate, kp, bp, pedal_limits))
    if mode is VicMode.SG_VIC:
        return WheelPedalImpedance(
            sg_vic_steering(s.angle, rs.angle, ks, d, phi, steering_limits, scaling, rs.rate),
            sg_vic_pedal(p.angle, rp.angle, kp, v, d, phi, pedal_limits, scaling, rp.rate))
    return WheelPedalImpedance(
        mg_vic_steering(s.angle, rs.angle, s.rate, rs.rate, ks, bs, d, phi, steering_limits, scaling),
        mg_vic_pedal(p.angle, rp.angle, p.rate, rp.rate, kp, bp, v, d, phi, pedal_limits, scaling))
