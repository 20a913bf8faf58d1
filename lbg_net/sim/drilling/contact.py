"""Drill-bit / voxel contact: penalty force and voxel removal on a small sub-block.

The bit is a sphere of radius ``r`` at the tool tip.  Each voxel ``i`` in the
block around it gets an overlap weight from the distance ``d_i`` of its
centre to the tip, a one-voxel linear ramp (a cheap partial-volume estimate
that keeps the force continuous as the bit moves):

    w_i = clip((r - d_i) / h + 1/2, 0, 1),     h = largest voxel side.

Material fraction ``phi_i = rho_i / rho_ref(layer_i)`` (0 for NONE and for
removed voxels).  From the weighted voxels:

* overlapped material volume ``V = sum w_i phi_i dV`` -> penetration ``delta``:
  the depth of a spherical cap of that volume (a flat surface cut by the
  sphere), ``V = pi delta^2 (3r - delta) / 3``, solved in closed form;
* normal ``n``: from the density-weighted centroid ``c`` of the overlapped
  voxels to the tip, ``n = (p - c) / |p - c|``;
* stiffness ``k = sum w_i phi_i k(layer_i) / sum w_i phi_i`` (per-layer
  stiffness scaled by relative density);
* force ``F = k * delta * g * n``.  ``g`` fades the force when the bone
  surrounds the bit evenly (deep in a hole or embedded): there ``p - c`` is
  tiny and its direction is noise.  For a flat contact ``|p - c|`` equals the
  cap's centroid distance ``d_cap(delta)`` and ``g = 1``; ``g`` is
  ``|p - c| / max(d_cap(delta), 0.15 r)`` clipped to 1, so the half-space law
  is exact up to ``delta ~ 1.44 r`` and the force goes continuously to zero as the
  contact becomes symmetric.

Only the block of voxels whose centres lie within ``r + h/2`` of the tip is
read or written (a numpy view), so one probe costs O((r/h)^3), independent
of the volume size.  :func:`probe_full_volume` evaluates the same formulas on
the whole volume; it is the O(N^3) baseline for the benchmark and the tests.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from lbg_net.sim.drilling.materials import Materials
from lbg_net.sim.drilling.volume import BoneVolume, Layer

_ASYMMETRY_FLOOR = 0.15  # in units of r; see the module docstring


@dataclass(frozen=True)
class Contact:
    """Result of one probe.

    Attributes
    ----------
    force : ndarray (3,)
        Penalty force on the tool (N), unclamped.
    penetration : float
        Equivalent cap depth delta (m), 0 without contact.
    normal : ndarray (3,)
        Unit contact normal (zeros when undefined).
    stiffness : float
        Effective stiffness k (N/m).
    layer : Layer
        Layer holding the largest share of the overlapped material (NONE: no contact).
    block : tuple of slices
        The sub-block of the volume that was read.
    weights : ndarray
        Overlap weights w of the block (for erosion).
    """

    force: np.ndarray
    penetration: float
    normal: np.ndarray
    stiffness: float
    layer: Layer
    block: tuple[slice, slice, slice]
    weights: np.ndarray

    @property
    def in_contact(self) -> bool:
        return self.layer is not Layer.NONE


class VoxelContact:
    """Probe and erode a :class:`BoneVolume` with a spherical bit of radius ``radius`` (m).

    Labels are read-only here; densities only ever decrease (by :meth:`erode`).
    """

    def __init__(self, volume: BoneVolume, radius: float, materials: Materials):
        self.volume = volume
        self.radius = float(radius)
        self.materials = materials
        self.ramp = float(np.max(volume.spacing))
        reach = self.radius + 0.5 * self.ramp
        self._reach_idx = [reach / float(s) for s in volume.spacing]
        self._origin = [float(v) for v in volume.origin]
        self._spacing = [float(v) for v in volume.spacing]
        self._shape = [int(n) for n in volume.shape]
        # voxel-centre coordinates per axis: a block's offsets are a slice minus p
        self._centres = [volume.origin[a] + (np.arange(volume.shape[a]) + 0.5) * volume.spacing[a]
                         for a in range(3)]
        ref = materials.lut("reference_density")
        self._inv_ref = np.divide(1.0, ref, out=np.zeros_like(ref), where=ref > 0)
        self._stiffness = materials.lut("stiffness")
        # density removed per radian from a fully overlapped voxel, per layer
        self._erosion = materials.lut("erosion_per_rad") * ref
        self._voxel_volume = volume.voxel_volume
        self._sphere_volume = 4.0 / 3.0 * math.pi * self.radius**3
        # Segmented volumes hold no density in NONE voxels; only raw ones need the mask.
        self._mask_none = bool(np.any(volume.density[volume.labels == Layer.NONE] > 0))

    def block_of(self, p) -> tuple[tuple[slice, slice, slice], list[np.ndarray]]:
        """Sub-block slices around ``p`` and the voxel-centre offsets (centre - p) per axis."""
        slices = []
        offsets = []
        for a in range(3):
            pa = float(p[a])
            rel = (pa - self._origin[a]) / self._spacing[a] - 0.5  # index in centre units
            n = self._shape[a]
            lo = min(n, max(0, math.floor(rel - self._reach_idx[a]) + 1))
            hi = max(lo, min(n, math.ceil(rel + self._reach_idx[a])))
            slices.append(slice(lo, hi))
            offsets.append(self._centres[a][lo:hi] - pa)
        return (slices[0], slices[1], slices[2]), offsets

    def label_at(self, p) -> Layer:
        """Segmentation label of the voxel holding ``p`` (NONE outside the volume)."""
        idx = []
        for a in range(3):
            i = math.floor((float(p[a]) - self._origin[a]) / self._spacing[a])
            if i < 0 or i >= self._shape[a]:
                return Layer.NONE
            idx.append(i)
        return Layer(int(self.volume.labels[idx[0], idx[1], idx[2]]))

    def probe(self, p) -> Contact:
        """Contact of the bit at tip position ``p`` (m, shape (3,)); reads one sub-block."""
        block, offsets = self.block_of(p)
        return self._contact(block, offsets)

    def probe_full_volume(self, p) -> Contact:
        """Same as :meth:`probe` over every voxel of the volume (O(N^3) baseline)."""
        block = tuple(slice(0, n) for n in self._shape)
        offsets = [self._centres[a] - float(p[a]) for a in range(3)]
        return self._contact(block, offsets)

    def _contact(self, block, offsets) -> Contact:
        cx, cy, cz = offsets
        if cx.size == 0 or cy.size == 0 or cz.size == 0:
            return _no_contact(block)
        inv_h = 1.0 / self.ramp
        w = np.sqrt((cx * cx)[:, None, None] + (cy * cy)[None, :, None] + (cz * cz)[None, None, :])
        w *= -inv_h  # w = clip((r - d) / h + 1/2, 0, 1), in place
        w += self.radius * inv_h + 0.5
        np.minimum(w, 1.0, out=w)
        np.maximum(w, 0.0, out=w)
        rho = self.volume.density[block]
        lab = self.volume.labels[block]
        wrho = w * rho
        if self._mask_none:
            wrho *= lab != Layer.NONE
        wphi = wrho * self._inv_ref[lab]
        material = float(wphi.sum())
        if material <= 0.0:
            return _no_contact(block, w)
        stiffness = float(np.vdot(wphi, self._stiffness[lab])) / material
        share = np.bincount(lab.ravel(), weights=wphi.ravel(), minlength=len(Layer))
        layer = Layer(int(np.argmax(share)))

        # p - c = -(density-weighted mean of the centre offsets)
        mass = float(wrho.sum())
        plane = wrho.sum(axis=0)
        away = np.array([float(wrho.sum(axis=(1, 2)) @ cx), float(plane.sum(axis=1) @ cy),
                         float(plane.sum(axis=0) @ cz)])
        away *= -1.0 / mass
        offset = math.sqrt(float(away @ away))

        fraction = material * self._voxel_volume / self._sphere_volume
        u = cap_depth_from_fraction(fraction)  # delta / r in [0, 2]
        delta = u * self.radius
        d_cap = self.radius * 3.0 * (2.0 - u) ** 2 / (4.0 * (3.0 - u))
        if offset > 0.0:
            g = min(1.0, offset / max(d_cap, _ASYMMETRY_FLOOR * self.radius))
            normal = away / offset
        else:
            g = 0.0
            normal = np.zeros(3)
        force = (stiffness * delta * g) * normal
        return Contact(force, delta, normal, stiffness, layer, block, w)

    def erode(self, contact: Contact, drill_speed: float, dt: float) -> float:
        """Lower the densities under the bit; returns the removed mass (kg).

        ``drill_speed`` in rad/s.  Each overlapped voxel loses
        ``min(rho_i, erosion_rate(layer_i) * drill_speed * dt * w_i)``; the
        returned mass is the float64 sum of the actual per-voxel decrements
        (after rounding to the volume's dtype) times the voxel volume, so it
        matches the change of :meth:`BoneVolume.total_mass`.
        """
        if not contact.in_contact or drill_speed <= 0.0 or dt <= 0.0:
            return 0.0
        block = contact.block
        rho = self.volume.density[block]  # view: written in place
        cut = self._erosion[self.volume.labels[block]]
        cut *= drill_speed * dt
        cut *= contact.weights
        before = rho.copy()
        np.minimum(cut, rho, out=cut)
        np.subtract(rho, cut, out=rho, casting="same_kind")
        np.maximum(rho, 0, out=rho)  # float rounding must never leave a negative density
        return float(np.subtract(before, rho, dtype=np.float64).sum()) * self._voxel_volume


def cap_depth_from_fraction(fraction: float) -> float:
    """Depth ``u = delta / r`` of a spherical cap holding ``fraction`` of the sphere's volume.

    Solves ``u^2 (3 - u) / 4 = fraction`` on ``[0, 2]`` (trigonometric root of the cubic).
    """
    f = min(1.0, max(0.0, fraction))
    phi = math.acos(1.0 - 2.0 * f)
    return min(2.0, max(0.0, 1.0 + 2.0 * math.cos(phi / 3.0 + 4.0 * math.pi / 3.0)))


def _no_contact(block, w=None) -> Contact:
    return Contact(np.zeros(3), 0.0, np.zeros(3), 0.0, Layer.NONE, block,
                   w if w is not None else np.zeros((0, 0, 0)))
