"""Semi-automatic bone segmentation: thresholds + region growing (thesis 3.4.1).

Steps (all vectorised with scipy.ndimage):

1. optional Gaussian smoothing of the intensities (``smoothing_sigma`` voxels);
2. threshold: ``>= cortical`` -> cortical, ``>= cancellous`` -> cancellous,
   the rest is "low" (air, soft tissue, marrow, necrosis);
3. region growing from the volume border through low voxels: whatever it
   reaches is outside the bone (NONE) -- this also absorbs noise specks in the
   background that a third threshold would call marrow;
4. the low voxels the border cannot reach are enclosed by bone: the connected
   regions holding a necrosis seed are NECROSIS, the rest MARROW.  A threshold
   cannot separate necrosis from marrow in the femoral head; the seed (the
   "semi" of semi-automatic) brings the geometry in.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np
from scipy import ndimage

from lbg_net.sim.drilling._errors import DrillingInputError
from lbg_net.sim.drilling.volume import BoneVolume, Layer, validate_density

# 6-connectivity: region growing must not leak through diagonal gaps of a thin cortex.
_FACE_CONNECTED = ndimage.generate_binary_structure(3, 1)


@dataclass(frozen=True)
class SegmentationParams:
    """Thresholds (in the intensity units of the input) and seeds.

    Parameters
    ----------
    cortical : float
        Intensities ``>= cortical`` are cortical bone.
    cancellous : float
        Intensities in ``[cancellous, cortical)`` are cancellous bone; below it, low.
    necrosis_seeds : sequence of (i, j, k) voxel indices
        Seeds of the necrotic regions (empty: no necrosis label).
    smoothing_sigma : float
        Gaussian pre-filter width in voxels (0 = none).
    """

    cortical: float = 1250.0
    cancellous: float = 475.0
    necrosis_seeds: Sequence[tuple[int, int, int]] = field(default_factory=tuple)
    smoothing_sigma: float = 0.0

    def __post_init__(self) -> None:
        for name in ("cortical", "cancellous", "smoothing_sigma"):
            if not np.isfinite(getattr(self, name)):
                raise DrillingInputError(f"must be finite (got {getattr(self, name)!r})",
                                         key=f"thresholds.{name}")
        if not self.cancellous < self.cortical:
            raise DrillingInputError(
                f"cancellous threshold {self.cancellous} must be < cortical {self.cortical}",
                key="thresholds.cancellous",
            )
        if self.smoothing_sigma < 0:
            raise DrillingInputError("must be >= 0", key="thresholds.smoothing_sigma")


def segment_bone(intensity: np.ndarray, params: SegmentationParams) -> np.ndarray:
    """Label a CT intensity volume.

    Parameters
    ----------
    intensity : ndarray, shape (nx, ny, nz)
    params : SegmentationParams

    Returns
    -------
    labels : ndarray uint8, shape (nx, ny, nz), :class:`Layer` codes.

    Raises
    ------
    DrillingInputError
        Bad volume, seeds outside the volume or not in an enclosed low region,
        or an empty segmentation (no voxel reaches the cancellous threshold).
    """
    arr = np.asarray(intensity)
    if arr.ndim != 3 or min(arr.shape, default=0) < 1:
        raise DrillingInputError(f"must be a non-empty 3-D array (got shape {arr.shape})",
                                 key="intensity")
    if arr.dtype.kind not in "iuf" or not np.all(np.isfinite(arr)):
        raise DrillingInputError(f"must be finite real numbers (dtype {arr.dtype})",
                                 key="intensity")
    work = arr.astype(np.float32)
    if params.smoothing_sigma > 0:
        work = ndimage.gaussian_filter(work, params.smoothing_sigma)

    bone = work >= params.cancellous
    if not bone.any():
        raise DrillingInputError(
            f"empty segmentation: no voxel >= {params.cancellous} (intensity range "
            f"{float(arr.min()):.4g}..{float(arr.max()):.4g})",
            key="thresholds.cancellous",
        )
    labels = np.full(arr.shape, Layer.MARROW, dtype=np.uint8)
    labels[bone] = Layer.CANCELLOUS
    labels[work >= params.cortical] = Layer.CORTICAL

    regions, _ = ndimage.label(~bone, structure=_FACE_CONNECTED)
    outside = np.unique(_border_values(regions))
    outside = outside[outside > 0]
    labels[np.isin(regions, outside)] = Layer.NONE

    for seed in params.necrosis_seeds:
        idx = _check_seed(seed, arr.shape)
        region = regions[idx]
        if region == 0 or region in outside:
            raise DrillingInputError(
                f"seed {tuple(idx)} is not inside an enclosed low-density region "
                f"(label there: {Layer(labels[idx]).name})",
                key="necrosis_seeds",
            )
        labels[regions == region] = Layer.NECROSIS
    return labels


def segment_volume(density: np.ndarray, spacing, params: SegmentationParams,
                   origin=(0.0, 0.0, 0.0)) -> BoneVolume:
    """:func:`segment_bone` on a density volume, wrapped as a :class:`BoneVolume`.

    Voxels labelled NONE get density 0 (air/soft tissue is not drillable bone).
    """
    density = validate_density(density).copy()
    labels = segment_bone(density, params)
    density[labels == Layer.NONE] = 0
    return BoneVolume(density, labels, spacing, origin)


def dice(a: np.ndarray, b: np.ndarray) -> float:
    """Dice overlap 2|A & B| / (|A| + |B|) of two boolean masks (1.0 when both empty)."""
    a = np.asarray(a, dtype=bool)
    b = np.asarray(b, dtype=bool)
    total = a.sum() + b.sum()
    return 1.0 if total == 0 else float(2.0 * np.logical_and(a, b).sum() / total)


def _border_values(regions: np.ndarray) -> np.ndarray:
    faces = [regions[0], regions[-1], regions[:, 0], regions[:, -1], regions[:, :, 0],
             regions[:, :, -1]]
    return np.concatenate([f.ravel() for f in faces])


def _check_seed(seed, shape) -> tuple[int, int, int]:
    idx = np.asarray(seed)
    if idx.shape != (3,) or idx.dtype.kind not in "iu":
        raise DrillingInputError(f"seed must be 3 integer voxel indices (got {seed!r})",
                                 key="necrosis_seeds")
    if np.any(idx < 0) or np.any(idx >= np.asarray(shape)):
        raise DrillingInputError(f"seed {tuple(int(v) for v in idx)} outside volume {shape}",
                                 key="necrosis_seeds")
    return tuple(int(v) for v in idx)
