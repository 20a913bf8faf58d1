"""Bone volume: per-voxel density and layer label, voxel spacing in metres.

Index <-> model mapping (thesis section 3.4.6)
----------------------------------------------
With ``a, b, c`` CT slices along x, y, z and a model bounding box of size
``x * y * z``, the thesis maps slice indices ``l, m, n`` to model coordinates

    i = l / a * x,   j = m / b * y,   k = n / c * z,

i.e. ``model = index * spacing`` with ``spacing = box size / slice count``.
We add an ``origin`` (the model position of the box's low corner) so the bone
can sit anywhere in the scene:

    model = origin + index * spacing          (voxel_to_model)
    index = (model - origin) / spacing        (model_to_voxel)

Indices are continuous: integer ``l`` is the *low face* of voxel ``l``, its
centre is ``l + 0.5`` and ``floor(model_to_voxel(p))`` is the voxel holding
``p``.  Array axis 0, 1, 2 is model x, y, z.  A CT stack is axial: slice
``k`` of the stack is ``volume[:, :, k]`` (image rows -> x, columns -> y).

Density is in kg/m^3 (the phantom uses apparent densities); ``density == 0``
means empty (air, or bone that the drill removed).  Labels are the
segmentation and do not change while drilling; removal shows in the density.
"""

from __future__ import annotations

import os
from collections.abc import Sequence
from dataclasses import dataclass
from enum import IntEnum
from pathlib import Path

import numpy as np

from lbg_net.sim.drilling._errors import DrillingInputError


class Layer(IntEnum):
    """Tissue labels; also the HCRF class labels of chapter 3."""

    NONE = 0
    CORTICAL = 1
    CANCELLOUS = 2
    MARROW = 3
    NECROSIS = 4


N_LAYERS = len(Layer)


def _as_vector3(value, key: str, *, positive: bool) -> np.ndarray:
    arr = np.asarray(value, dtype=float)
    if arr.ndim == 0:
        arr = np.full(3, float(arr))
    if arr.shape != (3,) or not np.all(np.isfinite(arr)):
        raise DrillingInputError(f"must be 3 finite numbers (got {value!r})", key=key)
    if positive and np.any(arr <= 0):
        raise DrillingInputError(f"must be > 0 (got {value!r})", key=key)
    return arr


def voxel_to_model(index, spacing, origin=(0.0, 0.0, 0.0)) -> np.ndarray:
    """Model coordinates (m) of continuous voxel indices (section 3.4.6).

    Parameters
    ----------
    index : array-like, shape (..., 3)
        Continuous indices ``(l, m, n)``; ``l + 0.5`` is the centre of voxel ``l``.
    spacing : array-like, shape (3,) or scalar
        Voxel size (m) = bounding-box size / number of slices per axis.
    origin : array-like, shape (3,)
        Model position of the low corner of voxel (0, 0, 0).

    Returns
    -------
    ndarray, shape (..., 3): ``origin + index * spacing``.
    """
    spacing = _as_vector3(spacing, "spacing", positive=True)
    origin = _as_vector3(origin, "origin", positive=False)
    return origin + np.asarray(index, dtype=float) * spacing


def model_to_voxel(point, spacing, origin=(0.0, 0.0, 0.0)) -> np.ndarray:
    """Continuous voxel indices of model points (m); inverse of :func:`voxel_to_model`.

    ``np.floor`` of the result is the index of the voxel holding the point.
    Shapes as in :func:`voxel_to_model`.
    """
    spacing = _as_vector3(spacing, "spacing", positive=True)
    origin = _as_vector3(origin, "origin", positive=False)
    return (np.asarray(point, dtype=float) - origin) / spacing


@dataclass(eq=False, repr=False)  # arrays: no element-wise == or giant reprs
class BoneVolume:
    """A voxel bone model.

    Parameters
    ----------
    density : ndarray, shape (nx, ny, nz), float32 or float64, finite, >= 0
        kg/m^3.  Drilling lowers it in place.
    labels : ndarray, shape (nx, ny, nz), integer in [0, 4]
        :class:`Layer` of each voxel (stored as uint8).
    spacing : array-like, shape (3,)
        Voxel size in metres.
    origin : array-like, shape (3,)
        Model position (m) of the low corner of voxel (0, 0, 0).
    """

    density: np.ndarray
    labels: np.ndarray
    spacing: np.ndarray
    origin: np.ndarray

    def __init__(self, density, labels, spacing, origin=(0.0, 0.0, 0.0)):
        self.density = validate_density(density)
        self.labels = validate_labels(labels, self.density.shape)
        self.spacing = _as_vector3(spacing, "spacing", positive=True)
        self.origin = _as_vector3(origin, "origin", positive=False)

    def __repr__(self) -> str:
        return (f"BoneVolume(shape={self.shape}, dtype={self.density.dtype}, "
                f"spacing={self.spacing.tolist()}, origin={self.origin.tolist()})")

    @property
    def shape(self) -> tuple[int, int, int]:
        return self.density.shape  # type: ignore[return-value]

    @property
    def extent(self) -> np.ndarray:
        """Bounding-box size (m), shape (3,)."""
        return self.spacing * np.asarray(self.shape, dtype=float)

    @property
    def voxel_volume(self) -> float:
        """Volume of one voxel (m^3)."""
        return float(np.prod(self.spacing))

    def total_mass(self) -> float:
        """Mass of all remaining material (kg), summed in float64."""
        return float(np.sum(self.density, dtype=np.float64)) * self.voxel_volume

    def voxel_to_model(self, index) -> np.ndarray:
        return voxel_to_model(index, self.spacing, self.origin)

    def model_to_voxel(self, point) -> np.ndarray:
        return model_to_voxel(point, self.spacing, self.origin)

    def voxel_centres(self, index) -> np.ndarray:
        """Model coordinates of the centres of integer voxel indices, shape (..., 3)."""
        return self.voxel_to_model(np.asarray(index, dtype=float) + 0.5)

    def contains(self, points) -> np.ndarray:
        """Whether model points (shape (..., 3)) lie inside the bounding box."""
        idx = self.model_to_voxel(points)
        return np.all((idx >= 0) & (idx <= np.asarray(self.shape)), axis=-1)

    def label_at(self, point) -> Layer:
        """Segmentation label of the voxel holding ``point``; NONE outside the box."""
        idx = np.floor(self.model_to_voxel(point)).astype(int)
        if np.any(idx < 0) or np.any(idx >= np.asarray(self.shape)):
            return Layer.NONE
        return Layer(int(self.labels[tuple(idx)]))

    def copy(self) -> BoneVolume:
        return BoneVolume(self.density.copy(), self.labels.copy(), self.spacing, self.origin)

    def save(self, path: str | os.PathLike) -> None:
        """Write an ``.npz`` that :func:`load_volume` reads back."""
        np.savez_compressed(
            path, density=self.density, labels=self.labels, spacing=self.spacing,
            origin=self.origin,
        )


def validate_density(density) -> np.ndarray:
    """Check a density volume: 3-D, real float or integer, finite, >= 0.

    Integer volumes are converted to float32; float volumes keep their dtype.
    """
    arr = np.asarray(density)
    if arr.ndim != 3 or min(arr.shape, default=0) < 1:
        raise DrillingInputError(
            f"must be a non-empty 3-D array (nx, ny, nz) (got shape {arr.shape})", key="density"
        )
    if arr.dtype.kind in "iu":
        arr = arr.astype(np.float32)
    elif arr.dtype not in (np.float32, np.float64):
        raise DrillingInputError(
            f"must be float32, float64 or integer (got dtype {arr.dtype})", key="density"
        )
    if not np.all(np.isfinite(arr)):
        raise DrillingInputError("must be finite (found NaN or inf)", key="density")
    if np.any(arr < 0):
        raise DrillingInputError("must be >= 0 (found negative values)", key="density")
    return np.ascontiguousarray(arr)


def validate_labels(labels, shape: tuple[int, ...]) -> np.ndarray:
    arr = np.asarray(labels)
    if arr.shape != tuple(shape):
        raise DrillingInputError(
            f"shape {arr.shape} does not match density shape {tuple(shape)}", key="labels"
        )
    if arr.dtype.kind not in "iu":
        raise DrillingInputError(f"must be an integer array (got dtype {arr.dtype})", key="labels")
    if arr.size and (arr.min() < 0 or arr.max() >= N_LAYERS):
        raise DrillingInputError(
            f"values must be Layer codes 0..{N_LAYERS - 1} (got {arr.min()}..{arr.max()})",
            key="labels",
        )
    return np.ascontiguousarray(arr, dtype=np.uint8)


def load_volume(
    path: str | os.PathLike, *, spacing=None, origin=None,
) -> tuple[np.ndarray, np.ndarray | None, np.ndarray, np.ndarray]:
    """Read a density volume from ``.npy`` or ``.npz``.

    ``.npz`` keys: ``density`` (required), ``labels``, ``spacing``, ``origin``
    (optional).  Explicit ``spacing`` / ``origin`` arguments override the file.
    A volume without spacing (plain ``.npy`` and no argument) is an error.

    Returns
    -------
    density : ndarray (nx, ny, nz); labels : ndarray or None; spacing, origin : ndarray (3,)

    Use ``BoneVolume(density, labels, spacing, origin)`` when labels are
    present, else :func:`lbg_net.sim.drilling.segmentation.segment_bone` first.
    """
    p = Path(path)
    if not p.is_file():
        raise DrillingInputError("file not found", file=str(p))
    labels = None
    file_spacing = file_origin = None
    suffix = p.suffix.lower()
    try:
        if suffix == ".npy":
            density = np.load(p, allow_pickle=False)
        elif suffix == ".npz":
            with np.load(p, allow_pickle=False) as data:
                if "density" not in data:
                    raise DrillingInputError(
                        f"missing array (has {sorted(data.files)})", file=str(p), key="density"
                    )
                density = data["density"]
                labels = data.get("labels", None)
                file_spacing = data.get("spacing", None)
                file_origin = data.get("origin", None)
        else:
            raise DrillingInputError(f"expected .npy or .npz (got {p.suffix!r})", file=str(p))
    except (ValueError, OSError) as exc:
        if isinstance(exc, DrillingInputError):
            raise
        raise DrillingInputError(f"cannot read NumPy volume: {exc}", file=str(p)) from exc
    spacing = spacing if spacing is not None else file_spacing
    if spacing is None:
        raise DrillingInputError("voxel spacing (m) is required: pass spacing=", file=str(p),
                                 key="spacing")
    origin = origin if origin is not None else (file_origin if file_origin is not None else 0.0)
    try:
        density = validate_density(density)
        if labels is not None:
            labels = validate_labels(labels, density.shape)
        spacing = _as_vector3(spacing, "spacing", positive=True)
        origin = _as_vector3(origin, "origin", positive=False)
    except DrillingInputError as exc:
        raise DrillingInputError(exc.reason, file=str(p), key=exc.key) from None
    return density, labels, spacing, origin


_IMAGE_SUFFIXES = {".png", ".jpg", ".jpeg", ".tif", ".tiff", ".bmp"}
_DICOM_SUFFIXES = {".dcm", ".dicom", ""}


def load_ct_slices(
    paths: Sequence[str | os.PathLike] | str | os.PathLike,
    *,
    spacing=None,
) -> tuple[np.ndarray, np.ndarray]:
    """Stack axial CT slices into an intensity volume (slice k -> ``volume[:, :, k]``).

    Parameters
    ----------
    paths : directory, or sequence of files
        DICOM files (``.dcm`` or no suffix; needs ``pydicom``, imported lazily)
        or image files (PNG etc. via ``matplotlib.image``; colour is converted
        to luminance).  A directory is read in sorted name order; DICOM slices
        are then ordered by ``ImagePositionPatient`` z (else ``InstanceNumber``).
    spacing : array-like (3,), optional
        Voxel size (m).  Required for images; for DICOM it defaults to
        ``PixelSpacing`` and the slice-position step (or ``SliceThickness``).

    Returns
    -------
    intensity : ndarray float32 (rows, cols, n_slices)
        DICOM: Hounsfield units (RescaleSlope/Intercept applied); images: pixel values.
    spacing : ndarray (3,)
    """
    files = _list_slice_files(paths)
    kinds = {"dicom" if f.suffix.lower() in _DICOM_SUFFIXES else "image" for f in files}
    if len(kinds) != 1:
        raise DrillingInputError("mix of DICOM and image files", key="slices")
    if kinds == {"image"}:
        slices = [_read_image_slice(f) for f in files]
        if spacing is None:
            raise DrillingInputError("image slices carry no spacing: pass spacing=", key="spacing")
        file_spacing = None
    else:
        files, slices, file_spacing = _read_dicom_slices(files)  # files now in z order
    shape0 = slices[0].shape
    for f, s in zip(files, slices):
        if s.shape != shape0:
            raise DrillingInputError(
                f"slice size {s.shape} differs from the first slice {shape0} ({files[0].name})",
                file=str(f), key="slices",
            )
    volume = np.stack(slices, axis=2).astype(np.float32)
    spacing = _as_vector3(spacing if spacing is not None else file_spacing, "spacing",
                          positive=True)
    return volume, spacing


def _list_slice_files(paths) -> list[Path]:
    if isinstance(paths, (str, os.PathLike)):
        root = Path(paths)
        if not root.is_dir():
            raise DrillingInputError("not a directory of slices", file=str(root), key="slices")
        files = sorted(
            f for f in root.iterdir()
            if f.is_file() and f.suffix.lower() in _IMAGE_SUFFIXES | _DICOM_SUFFIXES
        )
    else:
        files = [Path(f) for f in paths]
    if not files:
        raise DrillingInputError("no slice files given", key="slices")
    for f in files:
        if not f.is_file():
            raise DrillingInputError("slice file not found", file=str(f), key="slices")
    return files


def _read_image_slice(path: Path) -> np.ndarray:
    import matplotlib.image as mpimg

    try:
        img = np.asarray(mpimg.imread(path), dtype=np.float64)
    except (OSError, ValueError, SyntaxError) as exc:
        raise DrillingInputError(f"cannot read image: {exc}", file=str(path), key="slices") from exc
    if img.ndim == 3:  # RGB(A) -> luminance (Rec. 601), alpha dropped
        img = img[..., :3] @ np.array([0.299, 0.587, 0.114])
    if img.ndim != 2:
        raise DrillingInputError(f"expected a 2-D image (got shape {img.shape})", file=str(path),
                                 key="slices")
    return img


def _read_dicom_slices(
    files: list[Path],
) -> tuple[list[Path], list[np.ndarray], np.ndarray | None]:
    try:
        import pydicom
    except ImportError as exc:
        raise DrillingInputError(
            "reading DICOM slices needs pydicom: pip install 'lbg-net[dicom]' (or pydicom)",
            key="slices",
        ) from exc
    datasets = []
    for f in files:
        try:
            datasets.append((f, pydicom.dcmread(f)))
        except Exception as exc:  # pydicom raises many types for a corrupt file
            raise DrillingInputError(f"cannot read DICOM: {exc}", file=str(f),
                                     key="slices") from exc

    def slice_key(item):
        ds = item[1]
        pos = getattr(ds, "ImagePositionPatient", None)
        return float(pos[2]) if pos is not None else float(getattr(ds, "InstanceNumber", 0))

    datasets.sort(key=slice_key)
    slices = []
    for f, ds in datasets:
        try:
            pix = ds.pixel_array.astype(np.float64)
        except Exception as exc:  # missing pixel data or unsupported transfer syntax
            raise DrillingInputError(f"no readable pixel data: {exc}", file=str(f),
                                     key="slices") from exc
        slope = float(getattr(ds, "RescaleSlope", 1.0))
        intercept = float(getattr(ds, "RescaleIntercept", 0.0))
        slices.append(pix * slope + intercept)
    spacing = None
    first = datasets[0][1]
    if hasattr(first, "PixelSpacing"):
        row, col = (float(v) for v in first.PixelSpacing)
        if len(datasets) > 1 and hasattr(first, "ImagePositionPatient"):
            step = abs(slice_key(datasets[1]) - slice_key(datasets[0]))
        else:
            step = float(getattr(first, "SliceThickness", 0.0))
        if step > 0:
            spacing = np.array([row, col, step]) * 1e-3  # DICOM lengths are mm
    return [f for f, _ in datasets], slices, spacing
