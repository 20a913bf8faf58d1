"""The 1 kHz drilling step: contact force, removal, vibration, guidance, heat, kinematics.

One call of :meth:`DrillingSim.step` is one haptic frame (thesis 3.3, 1000 Hz):

1. kinematics: velocity and acceleration of the tip by finite differences
   (the feature vector of the chapter 3 skill models is position, velocity,
   acceleration and rendering force);
2. contact: penalty force ``f_HR`` of the bit against the voxels
   (:mod:`.contact`), read from the sub-block around the tip only;
3. removal: if the drill spins, the overlapped voxels lose density;
4. vibration: per-layer sinusoid while drilling in contact (3.4.4);
5. guidance: ``f_LbG = -K (x - x_d)`` toward the closest point of the planned
   path (eq. 16), ``K`` given by the caller (eq. 17 via
   :func:`.guidance.gain_from_similarity` or a gain schedule);
6. display force ``f_HR + f_LbG + vibration`` scaled to the device force
   limit (default: Phantom Omni 3.3 N), never NaN;
7. temperature and necrosis timers (3.4.7).

Units: metres, seconds, rad/s for the drill speed (rpm * pi / 30), N, kg, deg C.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from lbg_net.control.limits import PHANTOM_OMNI_PEAK_FORCE_N, clamp_force_vector
from lbg_net.control.paths import Polyline
from lbg_net.sim.drilling._errors import DrillingInputError
from lbg_net.sim.drilling.contact import Contact, VoxelContact
from lbg_net.control.drilling import guidance_force
from lbg_net.sim.drilling.materials import Materials
from lbg_net.sim.drilling.thermal import (
    THESIS_NECROSIS_THRESHOLDS,
    BoneThermalModel,
    NecrosisEvent,
    NecrosisMonitor,
    NecrosisThreshold,
    ThermalParams,
)
from lbg_net.sim.drilling.volume import BoneVolume, Layer

# A drill bit of 3 mm diameter, common for femoral head core decompression pilot holes.
DEFAULT_BIT_RADIUS_M = 1.5e-3


@dataclass(frozen=True)
class DrillingConfig:
    """Simulator parameters.

    Attributes
    ----------
    bit_radius_m : float
        Radius r of the spherical bit at the tip (m).
    force_limit_n : float
        Largest displayed force magnitude (N); Phantom Omni peak by default.
    materials : Materials
        Per-layer stiffness, erosion and vibration.
    thermal : ThermalParams
    necrosis_thresholds : tuple of NecrosisThreshold
    """

    bit_radius_m: float = DEFAULT_BIT_RADIUS_M
    force_limit_n: float = PHANTOM_OMNI_PEAK_FORCE_N
    materials: Materials = field(default_factory=Materials)
    thermal: ThermalParams = field(default_factory=ThermalParams)
    necrosis_thresholds: tuple[NecrosisThreshold, ...] = THESIS_NECROSIS_THRESHOLDS

    def __post_init__(self) -> None:
        if not (np.isfinite(self.bit_radius_m) and self.bit_radius_m > 0):
            raise DrillingInputError(f"must be > 0 (got {self.bit_radius_m!r})",
                                     key="bit_radius_m")
        if not (np.isfinite(self.force_limit_n) and self.force_limit_n >= 0):
            raise DrillingInputError(f"must be finite and >= 0 (got {self.force_limit_n!r})",
                                     key="force_limit_n")


@dataclass(frozen=True)
class DrillStepResult:
    """Everything one haptic frame produced.

    Attributes
    ----------
    time_s : float
        Simulation time at the end of the step.
    position, velocity, acceleration : ndarray (3,)
        Tip kinematics (m, m/s, m/s^2), finite differences of the positions given.
    force : ndarray (3,)
        Force to display (N): rendering + guidance + vibration, ``|force| <= force_limit_n``.
    rendering_force : ndarray (3,)
        Bone contact force f_HR (N), before the limit.
    guidance_force : ndarray (3,)
        f_LbG (N), before the limit.
    vibration : ndarray (3,)
        Drill vibration force (N), before the limit.
    clamped : bool
        Whether the force limit scaled the sum down.
    removed_mass : float
        Bone mass removed in this step (kg).
    temperature : float
        Site temperature (deg C) at the end of the step.
    layer_in_contact : Layer
        Layer with the largest share of the material under the bit (NONE: no contact).
    layer_at_tip : Layer
        Segmentation label of the voxel at the tip centre, removed or not.
    penetration : float
        Equivalent penetration depth (m).
    closest_point : ndarray (3,) or None
        x_d on the planned path (None without a path).
    necrosis_events : tuple of NecrosisEvent
        Thresholds that fired in this step.
    """

    time_s: float
    position: np.ndarray
    velocity: np.ndarray
    acceleration: np.ndarray
    force: np.ndarray
    rendering_force: np.ndarray
    guidance_force: np.ndarray
    vibration: np.ndarray
    clamped: bool
    removed_mass: float
    temperature: float
    layer_in_contact: Layer
    layer_at_tip: Layer
    penetration: float
    closest_point: np.ndarray | None
    necrosis_events: tuple[NecrosisEvent, ...]

    @property
    def features(self) -> np.ndarray:
        """Chapter 3 skill-model observation: position, velocity, acceleration, rendering force.

        Shape (12,).
        """
        return np.concatenate((self.position, self.velocity, self.acceleration,
                               self.rendering_force))


class DrillingSim:
    """Femur drilling simulator core (no I/O, no threads).

    Parameters
    ----------
    volume : BoneVolume
        Modified in place as bone is removed (pass ``volume.copy()`` to keep the original).
    planned_path : array-like (N, 3), optional
        Reference drill path in model coordinates (m); every vertex must lie in
        the volume's bounding box.
    config : DrillingConfig, optional
    """

    def __init__(self, volume: BoneVolume, planned_path=None, config: DrillingConfig | None = None):
        if not isinstance(volume, BoneVolume):
            raise DrillingInputError(f"must be a BoneVolume (got {type(volume).__name__})",
                                     key="volume")
        if not np.any((volume.labels != Layer.NONE) & (volume.density > 0)):
            raise DrillingInputError("empty segmentation: no bone voxel with density > 0",
                                     key="volume.labels")
        self.volume = volume
        self.config = config or DrillingConfig()
        self.path = _check_path(planned_path, volume)
        self.contact_model = VoxelContact(volume, self.config.bit_radius_m, self.config.materials)
        self.thermal = BoneThermalModel(self.config.thermal)
        self.necrosis = NecrosisMonitor(self.config.necrosis_thresholds)
        self._vib_hz = self.config.materials.lut("vibration_hz")
        self._vib_amp = self.config.materials.lut("vibration_amplitude")
        self.reset()

    def reset(self) -> None:
        """Restart time, kinematics, temperature and necrosis timers (not the removed bone)."""
        self.time_s = 0.0
        self.removed_mass_total = 0.0
        self._position: np.ndarray | None = None
        self._velocity = np.zeros(3)
        self._phase = 0.0
        self.thermal.reset()
        self.necrosis.reset()

    @property
    def temperature(self) -> float:
        return self.thermal.temperature_c

    def step(
        self,
        tool_position,
        dt: float,
        drill_speed: float,
        *,
        guidance_gain: float = 0.0,
        drill_axis=None,
    ) -> DrillStepResult:
        """Advance one haptic frame.

        Parameters
        ----------
        tool_position : array-like (3,)
            Tip (bit centre) position in model coordinates (m).
        dt : float
            Frame duration (s), > 0 (1e-3 at 1 kHz).
        drill_speed : float
            Drill rotation speed (rad/s), >= 0; 0 = drill button released (no cutting,
            no vibration, no heating).
        guidance_gain : float
            K_LbG (N/m), >= 0; needs a planned path when > 0.
        drill_axis : array-like (3,), optional
            Drill direction; vibration acts along it (default: the contact normal).
        """
        p = _vector3(tool_position, "tool_position")
        dt = _scalar(dt, "dt", positive=True)
        drill_speed = _scalar(drill_speed, "drill_speed")
        guidance_gain = _scalar(guidance_gain, "guidance_gain")
        if guidance_gain > 0 and self.path is None:
            raise DrillingInputError("guidance needs a planned path", key="planned_path")

        velocity = np.zeros(3) if self._position is None else (p - self._position) / dt
        acceleration = np.zeros(3) if self._position is None else (velocity - self._velocity) / dt
        self._position, self._velocity = p, velocity
        self.time_s += dt

        contact = self.contact_model.probe(p)
        removed = self.contact_model.erode(contact, drill_speed, dt)
        self.removed_mass_total += removed
        vibration = self._vibration(contact, drill_speed, dt, drill_axis)

        if self.path is not None:
            closest = self.path.closest(p).point
            f_guide = guidance_force(p, guidance_gain, closest)
        else:
            closest, f_guide = None, np.zeros(3)

        force, clamped = _clamp(contact.force + f_guide + vibration, self.config.force_limit_n)

        f_hr = contact.force
        contact_force = math.sqrt(float(f_hr @ f_hr))
        temperature = self.thermal.step(contact_force, drill_speed, dt)
        events = tuple(self.necrosis.update(temperature, dt, self.time_s))
        return DrillStepResult(
            time_s=self.time_s,
            position=p,
            velocity=velocity,
            acceleration=acceleration,
            force=force,
            rendering_force=contact.force,
            guidance_force=f_guide,
            vibration=vibration,
            clamped=clamped,
            removed_mass=removed,
            temperature=temperature,
            layer_in_contact=contact.layer,
            layer_at_tip=self.contact_model.label_at(p),
            penetration=contact.penetration,
            closest_point=closest,
            necrosis_events=events,
        )

    def _vibration(self, contact: Contact, drill_speed: float, dt: float, axis) -> np.ndarray:
        if not contact.in_contact or drill_speed <= 0.0:
            return np.zeros(3)
        # A phase accumulator keeps the sinusoid continuous when the layer (frequency) changes.
        self._phase = (self._phase + 2.0 * math.pi * self._vib_hz[contact.layer] * dt) % (
            2.0 * math.pi)
        direction = contact.normal if axis is None else _unit(_vector3(axis, "drill_axis"))
        return self._vib_amp[contact.layer] * math.sin(self._phase) * direction


def _clamp(total: np.ndarray, limit: float) -> tuple[np.ndarray, bool]:
    """Scale ``total`` to ``|f| <= limit``; anything non-finite becomes zero (never NaN)."""
    norm = math.sqrt(float(total @ total))
    if not math.isfinite(norm):
        return clamp_force_vector(total, limit), True  # zero vector
    if norm > limit:
        return total * (limit / norm), True
    return total, False


def _check_path(planned_path, volume: BoneVolume) -> Polyline | None:
    if planned_path is None:
        return None
    pts = np.asarray(planned_path, dtype=float)
    if pts.ndim != 2 or pts.shape[1] != 3 or pts.shape[0] < 2:
        raise DrillingInputError(f"must have shape (N >= 2, 3) (got {pts.shape})",
                                 key="planned_path")
    if not np.all(np.isfinite(pts)):
        raise DrillingInputError("must be finite", key="planned_path")
    outside = ~volume.contains(pts)
    if outside.any():
        i = int(np.flatnonzero(outside)[0])
        lo, hi = volume.origin, volume.origin + volume.extent
        raise DrillingInputError(
            f"vertex {i} {pts[i].tolist()} lies outside the volume box "
            f"{lo.tolist()}..{hi.tolist()}",
            key="planned_path",
        )
    return Polyline(pts)


def _vector3(value, key: str) -> np.ndarray:
    try:
        arr = np.array(value, dtype=float).reshape(-1)
    except (TypeError, ValueError):
        raise DrillingInputError(f"must be 3 finite numbers (got {value!r})", key=key) from None
    if arr.shape != (3,) or not (math.isfinite(arr[0]) and math.isfinite(arr[1])
                                 and math.isfinite(arr[2])):
        raise DrillingInputError(f"must be 3 finite numbers (got {value!r})", key=key)
    return arr


def _scalar(value, key: str, *, positive: bool = False) -> float:
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise DrillingInputError(f"must be a number (got {value!r})", key=key) from None
    if not math.isfinite(v) or v < 0 or (positive and v == 0):
        raise DrillingInputError(f"must be finite and {'> 0' if positive else '>= 0'} "
                                 f"(got {value!r})", key=key)
    return v


def _unit(v: np.ndarray) -> np.ndarray:
    n = float(np.linalg.norm(v))
    if n == 0.0:
        raise DrillingInputError("must not be the zero vector", key="drill_axis")
    return v / n
