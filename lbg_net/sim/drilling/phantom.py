"""Synthetic femur-like phantom with known geometry (for tests, demos, benchmarks).

Geometry (model frame, metres, femur long axis = z):

* shaft: a cylinder along z (outer radius ``shaft_radius``) with a cortical
  wall ``cortical_thickness`` thick, cancellous inside, and a marrow cavity
  (radius ``marrow_radius``) between ``marrow_z``;
* head: a sphere (``head_radius``, ``head_centre``) over the top of the shaft,
  offset 5 mm laterally from its axis (no separate neck), cortical shell of
  the same thickness, cancellous core;
* necrosis: a sphere (``necrosis_radius``) inside the head at
  ``necrosis_centre`` -- separated from the marrow by cancellous bone, so a
  threshold alone cannot tell them apart but region growing from a seed can
  (the situation described in thesis section 3.4.1).

Voxels are labelled by their centres (no partial volume), so the label map is
the exact ground truth of the sampled geometry.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from lbg_net.sim.drilling.volume import BoneVolume, Layer


@dataclass(frozen=True)
class LayerDensities:
    """Nominal apparent densities (kg/m^3) used to fill the phantom."""

    cortical: float = 1850.0
    cancellous: float = 650.0
    marrow: float = 300.0
    necrosis: float = 300.0  # like marrow on purpose: only geometry separates them

    def of(self, layer: Layer) -> float:
        return {
            Layer.NONE: 0.0,
            Layer.CORTICAL: self.cortical,
            Layer.CANCELLOUS: self.cancellous,
            Layer.MARROW: self.marrow,
            Layer.NECROSIS: self.necrosis,
        }[Layer(layer)]


@dataclass(frozen=True)
class FemurGeometry:
    """Known phantom geometry (m).  Defaults: a small adult-like proximal femur."""

    size: tuple[float, float, float] = (0.040, 0.040, 0.082)
    shaft_axis_xy: tuple[float, float] = (0.017, 0.020)
    shaft_radius: float = 0.011
    shaft_z: tuple[float, float] = (0.003, 0.060)
    marrow_radius: float = 0.0055
    marrow_z: tuple[float, float] = (0.008, 0.042)
    cortical_thickness: float = 0.003
    head_centre: tuple[float, float, float] = (0.022, 0.020, 0.062)
    head_radius: float = 0.015
    necrosis_centre: tuple[float, float, float] = (0.025, 0.020, 0.066)
    necrosis_radius: float = 0.005
    densities: LayerDensities = field(default_factory=LayerDensities)

    def labels_at(self, points: np.ndarray) -> np.ndarray:
        """Layer of model points, shape (..., 3) -> (...,) uint8 (the painting order below)."""
        x, y, z = points[..., 0], points[..., 1], points[..., 2]
        ax, ay = self.shaft_axis_xy
        r_shaft = np.hypot(x - ax, y - ay)
        in_shaft_z = (z >= self.shaft_z[0]) & (z <= self.shaft_z[1])
        r_head = np.linalg.norm(points - np.asarray(self.head_centre), axis=-1)
        t = self.cortical_thickness
        # Shaft end caps are cortical too: shrink the inner cylinder in z by t.
        inner_shaft_z = (z >= self.shaft_z[0] + t) & (z <= self.shaft_z[1])
        outer = (in_shaft_z & (r_shaft <= self.shaft_radius)) | (r_head <= self.head_radius)
        inner = (inner_shaft_z & (r_shaft <= self.shaft_radius - t)) | (
            r_head <= self.head_radius - t
        )
        marrow = (r_shaft <= self.marrow_radius) & (z >= self.marrow_z[0]) & (
            z <= self.marrow_z[1]
        )
        necrosis = (
            np.linalg.norm(points - np.asarray(self.necrosis_centre), axis=-1)
            <= self.necrosis_radius
        )
        labels = np.zeros(points.shape[:-1], dtype=np.uint8)
        labels[outer] = Layer.CORTICAL
        labels[inner] = Layer.CANCELLOUS
        labels[marrow] = Layer.MARROW
        labels[necrosis] = Layer.NECROSIS
        return labels

    def head_line_integral(self, impact_centre: np.ndarray, direction: np.ndarray) -> np.ndarray:
        """Analytic density line integral (kg/m^2) of the head's nested spheres.

        Valid for rays that cross only the head (not the shaft).  ``impact_centre``
        is a point on each ray, shape (N, 3); ``direction`` a unit vector (3,).
        Nested shells add up: cortical sphere, minus (cortical - cancellous) over
        the inner sphere, plus (necrosis - cancellous) over the necrosis sphere.
        """
        d = self.densities
        t = self.cortical_thickness
        return (
            d.cortical * sphere_chord(impact_centre, direction, self.head_centre, self.head_radius)
            + (d.cancellous - d.cortical)
            * sphere_chord(impact_centre, direction, self.head_centre, self.head_radius - t)
            + (d.necrosis - d.cancellous)
            * sphere_chord(impact_centre, direction, self.necrosis_centre, self.necrosis_radius)
        )


def sphere_chord(points: np.ndarray, direction: np.ndarray, centre, radius: float) -> np.ndarray:
    """Chord length (m) of lines through ``points`` (N, 3) along unit ``direction`` in a sphere."""
    rel = np.asarray(points, dtype=float) - np.asarray(centre, dtype=float)
    along = rel @ np.asarray(direction, dtype=float)
    b2 = np.einsum("ij,ij->i", rel, rel) - along**2
    return 2.0 * np.sqrt(np.clip(radius**2 - b2, 0.0, None))


def make_femur_phantom(
    spacing: float = 0.5e-3,
    *,
    geometry: FemurGeometry | None = None,
    noise_std: float = 0.0,
    dtype=np.float32,
    random_state: int | np.random.Generator | None = None,
) -> tuple[BoneVolume, FemurGeometry]:
    """Voxelise :class:`FemurGeometry` at ``spacing`` (m).

    ``noise_std`` (kg/m^3) adds Gaussian noise to the densities of every voxel
    (clipped at 0), as a stand-in for CT noise; labels stay the ground truth.

    Returns
    -------
    volume : BoneVolume, origin at (0, 0, 0)
    geometry : FemurGeometry actually used
    """
    geometry = geometry or FemurGeometry()
    shape = tuple(round(s / spacing) for s in geometry.size)
    axes = [(np.arange(n) + 0.5) * spacing for n in shape]
    grid = np.stack(np.meshgrid(*axes, indexing="ij"), axis=-1)
    labels = geometry.labels_at(grid)
    lut = np.array([geometry.densities.of(layer) for layer in Layer], dtype=np.float64)
    density = lut[labels]
    if noise_std > 0:
        rng = np.random.default_rng(random_state)
        density = np.clip(density + rng.normal(0.0, noise_std, size=density.shape), 0.0, None)
    return BoneVolume(density.astype(dtype), labels, spacing), geometry
