"""Virtual X-rays: digitally reconstructed radiographs (DRR) of the bone volume (3.4.5).

A DRR pixel is the Beer-Lambert transmission along a parallel ray:

    line_integral = integral of density dl        (kg/m^2)
    intensity     = exp(-mu_m * line_integral)    (I / I0, 1 = no bone)

``mu_m`` is a mass attenuation coefficient (m^2/kg); the default 0.02 m^2/kg
is that of bone at roughly 60-70 keV, a typical C-arm energy.

Views
-----
* ``"front"``: rays along model +y, image ``[x index, z index]``;
* ``"side"``: rays along +x, image ``[y index, z index]``;
* ``"top"``: rays along +z, image ``[x index, y index]``;

(sums of the voxel grid: exact line integrals of the voxelised volume, image
pixels are the voxels, no flips -- a viewer may flip rows for display), and

* any orientation from Euler angles: the camera frame is ``R = Rotation.from_euler(seq, angles)``;
  rays run along ``R e_z``, image rows along ``R e_x``, columns along ``R e_y``
  (angles 0 = the top view).  The volume is resampled on a camera-aligned grid
  with ``scipy.ndimage.affine_transform`` (trilinear) in depth chunks and summed
  along the rays.  The image covers the volume's bounding sphere.

Every radiograph maps model points to continuous pixel coordinates
(:meth:`Radiograph.project`), so the drill tip, the drill line and the planned
path can be drawn on it; integer coordinates are pixel centres.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy import ndimage
from scipy.spatial.transform import Rotation

from lbg_net.sim.drilling._errors import DrillingInputError
from lbg_net.sim.drilling.volume import BoneVolume

BONE_MASS_ATTENUATION_M2_PER_KG = 0.02

# (ray axis, image row axis, image column axis) of the axis-aligned views
_AXIS_VIEWS = {"front": (1, 0, 2), "side": (0, 1, 2), "top": (2, 0, 1)}
_CHUNK_SAMPLES = 4_000_000  # resampled voxels per affine_transform call (~16 MB float32)


@dataclass(frozen=True)
class Radiograph:
    """One DRR and its projection geometry.

    Attributes
    ----------
    line_integral : ndarray (H, W)
        Density line integrals (kg/m^2).
    intensity : ndarray (H, W)
        Transmission exp(-mu_m * line_integral) in (0, 1].
    view : str
        ``"front"``, ``"side"``, ``"top"`` or ``"euler"``.
    row_axis, col_axis, ray_axis : ndarray (3,)
        Unit vectors (model frame) of image rows, columns and the ray direction.
    pixel_size : ndarray (2,)
        Pixel size along rows and columns (m).
    anchor : ndarray (3,)
        Model point that projects to pixel coordinates ``anchor_pixel``.
    anchor_pixel : ndarray (2,)
    """

    line_integral: np.ndarray
    intensity: np.ndarray
    view: str
    row_axis: np.ndarray
    col_axis: np.ndarray
    ray_axis: np.ndarray
    pixel_size: np.ndarray
    anchor: np.ndarray
    anchor_pixel: np.ndarray

    def project(self, points) -> np.ndarray:
        """Continuous pixel coordinates (row, col) of model points.

        Parameters
        ----------
        points : array-like (3,) or (N, 3), metres

        Returns
        -------
        ndarray (2,) or (N, 2); integer values are pixel centres of ``line_integral``.
        """
        p = np.asarray(points, dtype=float)
        if p.shape[-1:] != (3,) or not np.all(np.isfinite(p)):
            raise DrillingInputError(f"must be finite points of shape (..., 3) (got {p.shape})",
                                     key="points")
        rel = p - self.anchor
        rows = rel @ self.row_axis / self.pixel_size[0]
        cols = rel @ self.col_axis / self.pixel_size[1]
        return np.stack([rows, cols], axis=-1) + self.anchor_pixel


def radiograph(
    volume: BoneVolume,
    view: str = "front",
    *,
    euler: tuple[float, float, float] | None = None,
    seq: str = "xyz",
    pixel_size: float | None = None,
    mass_attenuation: float = BONE_MASS_ATTENUATION_M2_PER_KG,
) -> Radiograph:
    """DRR of ``volume`` from a named view or Euler angles.

    Parameters
    ----------
    volume : BoneVolume
    view : {"front", "side", "top", "euler"}
        ``"euler"`` (or giving ``euler``) uses the rotation below.
    euler : 3 angles (rad), optional
        Camera orientation, passed to ``scipy.spatial.transform.Rotation.from_euler(seq, euler)``.
    seq : str
        Euler axis sequence (scipy convention: lower case extrinsic, upper case intrinsic).
    pixel_size : float, optional
        Euler views only: pixel size and ray step (m); default the smallest voxel side.
    mass_attenuation : float
        mu_m (m^2/kg), >= 0.
    """
    if not (np.isfinite(mass_attenuation) and mass_attenuation >= 0):
        raise DrillingInputError(f"must be finite and >= 0 (got {mass_attenuation!r})",
                                 key="mass_attenuation")
    if euler is not None or view == "euler":
        if euler is None:
            raise DrillingInputError("view 'euler' needs euler=(a, b, c)", key="euler")
        line, geometry = _euler_view(volume, euler, seq, pixel_size)
        name = "euler"
    elif view in _AXIS_VIEWS:
        line, geometry = _axis_view(volume, view)
        name = view
    else:
        raise DrillingInputError(
            f"unknown view {view!r} (expected front, side, top or euler)", key="view")
    intensity = np.exp(-mass_attenuation * line)
    return Radiograph(line, intensity, name, *geometry)


def standard_views(volume: BoneVolume, **kwargs) -> dict[str, Radiograph]:
    """The three views of the thesis's X-ray panel: front, side, top."""
    return {v: radiograph(volume, v, **kwargs) for v in ("front", "side", "top")}


def _axis_view(volume: BoneVolume, view: str):
    ray, row, col = _AXIS_VIEWS[view]
    line = volume.density.sum(axis=ray, dtype=np.float64) * volume.spacing[ray]
    if row > col:  # keep (row, col) order: sum leaves the remaining axes in index order
        line = line.T
    eye = np.eye(3)
    # voxel centre (index 0.5) of axis a sits at pixel coordinate 0
    anchor = volume.voxel_to_model(np.full(3, 0.5))
    geometry = (eye[row], eye[col], eye[ray], volume.spacing[[row, col]].copy(), anchor,
                np.zeros(2))
    return line, geometry


def _euler_view(volume: BoneVolume, euler, seq: str, pixel_size: float | None):
    angles = np.asarray(euler, dtype=float)
    if angles.shape != (3,) or not np.all(np.isfinite(angles)):
        raise DrillingInputError(f"must be 3 finite angles in radians (got {euler!r})",
                                 key="euler")
    try:
        rot = Rotation.from_euler(seq, angles).as_matrix()
    except ValueError as exc:
        raise DrillingInputError(str(exc), key="seq") from None
    step = float(np.min(volume.spacing)) if pixel_size is None else float(pixel_size)
    if not (math.isfinite(step) and step > 0):
        raise DrillingInputError(f"must be > 0 (got {pixel_size!r})", key="pixel_size")
    diameter = float(np.linalg.norm(volume.extent))
    n = math.ceil(diameter / step)
    if n**2 > 16_000_000:
        raise DrillingInputError(f"image of {n}x{n} pixels is too large: raise pixel_size",
                                 key="pixel_size")
    centre = volume.origin + 0.5 * volume.extent
    centre_px = 0.5 * (n - 1)
    # input index = M @ (output index) + offset; the camera axes are R's columns
    cam = rot * step  # columns: row, col, ray steps in model metres
    matrix = cam / volume.spacing[:, None]
    offset0 = (centre - volume.origin) / volume.spacing - 0.5 - matrix @ np.full(3, centre_px)
    density = volume.density.astype(np.float32, copy=False)
    line = np.zeros((n, n), dtype=np.float64)
    depth_chunk = max(1, _CHUNK_SAMPLES // (n * n))
    for start in range(0, n, depth_chunk):
        depth = min(depth_chunk, n - start)
        offset = offset0 + matrix[:, 2] * start
        samples = ndimage.affine_transform(density, matrix, offset=offset,
                                           output_shape=(n, n, depth), order=1,
                                           mode="constant", cval=0.0)
        line += samples.sum(axis=2, dtype=np.float64)
    line *= step
    geometry = (rot[:, 0].copy(), rot[:, 1].copy(), rot[:, 2].copy(), np.array([step, step]),
                centre, np.array([centre_px, centre_px]))
    return line, geometry
