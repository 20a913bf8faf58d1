"""Bone volume: index mapping, loading (npy/npz, image slices, DICOM), segmentation."""

from __future__ import annotations

import numpy as np
import pytest

from lbg_net.sim.drilling import (
    BoneVolume,
    DrillingInputError,
    Layer,
    SegmentationParams,
    dice,
    load_ct_slices,
    load_volume,
    make_femur_phantom,
    model_to_voxel,
    segment_bone,
    segment_volume,
    voxel_to_model,
)
from lbg_net.errors import ConfigError


@pytest.fixture(scope="module")
def noisy_phantom():
    vol, geom = make_femur_phantom(noise_std=80.0, random_state=3)
    truth, _ = make_femur_phantom()
    return vol, geom, truth


def test_index_mapping_follows_thesis_formula():
    # Section 3.4.6: i = l / a * x with a slices over a box of size x.
    a, b, c = 40, 50, 60
    box = np.array([0.08, 0.10, 0.03])
    spacing = box / np.array([a, b, c])
    lmn = np.array([[10, 25, 59], [0, 0, 0], [40, 50, 60]])
    expected = lmn / np.array([a, b, c]) * box
    assert np.allclose(voxel_to_model(lmn, spacing), expected)
    assert np.allclose(model_to_voxel(expected, spacing), lmn)


def test_index_mapping_round_trip_with_origin():
    rng = np.random.default_rng(0)
    spacing = np.array([0.5e-3, 0.6e-3, 1.0e-3])
    origin = np.array([-0.01, 0.02, 0.3])
    idx = rng.uniform(0, 100, size=(50, 3))
    assert np.allclose(model_to_voxel(voxel_to_model(idx, spacing, origin), spacing, origin), idx)
    vol = BoneVolume(np.zeros((4, 5, 6)), np.zeros((4, 5, 6), np.uint8), spacing, origin)
    # The voxel holding a point is floor(model_to_voxel(point)).
    centre = vol.voxel_centres([2, 3, 4])
    assert np.array_equal(np.floor(vol.model_to_voxel(centre)), [2, 3, 4])
    assert vol.contains(centre) and not vol.contains(origin - 1e-6)


def test_npz_round_trip(tmp_path):
    vol, _ = make_femur_phantom(spacing=1e-3)
    path = tmp_path / "femur.npz"
    vol.save(path)
    density, labels, spacing, origin = load_volume(path)
    assert np.array_equal(density, vol.density) and np.array_equal(labels, vol.labels)
    assert np.allclose(spacing, vol.spacing) and np.allclose(origin, 0)


def test_npy_needs_spacing(tmp_path):
    path = tmp_path / "d.npy"
    np.save(path, np.ones((3, 3, 3), np.float32))
    with pytest.raises(DrillingInputError) as err:
        load_volume(path)
    assert err.value.key == "spacing"
    density, labels, spacing, _ = load_volume(path, spacing=1e-3)
    assert density.shape == (3, 3, 3) and labels is None and np.allclose(spacing, 1e-3)


@pytest.mark.parametrize(
    "density, key",
    [
        (np.ones((4, 4)), "density"),  # wrong shape
        (np.ones((4, 4, 4), dtype=complex), "density"),  # wrong dtype
        (np.ones((4, 4, 4), dtype=bool), "density"),
        (np.full((4, 4, 4), np.nan), "density"),
        (-np.ones((4, 4, 4)), "density"),
    ],
)
def test_bad_density_names_field(density, key):
    with pytest.raises(DrillingInputError) as err:
        BoneVolume(density, np.zeros((4, 4, 4), np.uint8), 1e-3)
    assert err.value.key == key
    assert isinstance(err.value, ValueError) and isinstance(err.value, ConfigError)


def test_bad_labels_and_spacing():
    d = np.ones((4, 4, 4), np.float32)
    with pytest.raises(DrillingInputError, match="labels"):
        BoneVolume(d, np.zeros((4, 4, 5), np.uint8), 1e-3)
    with pytest.raises(DrillingInputError, match="labels"):
        BoneVolume(d, np.full((4, 4, 4), 7, np.uint8), 1e-3)
    with pytest.raises(DrillingInputError, match="spacing"):
        BoneVolume(d, np.zeros((4, 4, 4), np.uint8), (1e-3, 0.0, 1e-3))


def test_png_slices_stack_and_mismatch(tmp_path):
    import matplotlib.image as mpimg

    rng = np.random.default_rng(1)
    frames = rng.uniform(0, 1, size=(3, 12, 9))
    for k, frame in enumerate(frames):
        mpimg.imsave(tmp_path / f"s{k:02d}.png", frame, cmap="gray", vmin=0, vmax=1)
    volume, spacing = load_ct_slices(tmp_path, spacing=(1e-3, 1e-3, 2e-3))
    assert volume.shape == (12, 9, 3)
    # 8-bit PNG round trip of a grey colormap: luminance equals the frame to 1/255.
    assert np.allclose(volume[:, :, 1], frames[1], atol=2.5 / 255)
    assert np.allclose(spacing, (1e-3, 1e-3, 2e-3))

    mpimg.imsave(tmp_path / "s99.png", rng.uniform(size=(12, 10)), cmap="gray")
    with pytest.raises(DrillingInputError) as err:
        load_ct_slices(tmp_path, spacing=1e-3)
    assert "s99.png" in str(err.value) and err.value.key == "slices"


def test_image_slices_need_spacing(tmp_path):
    import matplotlib.image as mpimg

    mpimg.imsave(tmp_path / "a.png", np.zeros((4, 4)), cmap="gray")
    with pytest.raises(DrillingInputError, match="spacing"):
        load_ct_slices(tmp_path)


def test_dicom_without_pydicom_is_clear(tmp_path, monkeypatch):
    import sys

    monkeypatch.setitem(sys.modules, "pydicom", None)  # makes `import pydicom` fail
    f = tmp_path / "slice1.dcm"
    f.write_bytes(b"\0" * 256)
    with pytest.raises(DrillingInputError, match="pydicom"):
        load_ct_slices([f])


def _write_ct_slice(path, pixels, z_mm, instance):
    from pydicom.dataset import Dataset, FileMetaDataset
    from pydicom.uid import CTImageStorage, ExplicitVRLittleEndian, generate_uid

    meta = FileMetaDataset()
    meta.MediaStorageSOPClassUID = CTImageStorage
    meta.MediaStorageSOPInstanceUID = generate_uid()
    meta.TransferSyntaxUID = ExplicitVRLittleEndian
    ds = Dataset()
    ds.file_meta = meta
    ds.SOPClassUID = CTImageStorage
    ds.SOPInstanceUID = meta.MediaStorageSOPInstanceUID
    ds.Modality = "CT"
    ds.Rows, ds.Columns = pixels.shape
    ds.SamplesPerPixel = 1
    ds.PhotometricInterpretation = "MONOCHROME2"
    ds.BitsAllocated = ds.BitsStored = 16
    ds.HighBit = 15
    ds.PixelRepresentation = 1
    ds.RescaleSlope = 2.0
    ds.RescaleIntercept = -1024.0
    ds.PixelSpacing = [0.6, 0.7]
    ds.SliceThickness = 1.25
    ds.ImagePositionPatient = [0.0, 0.0, z_mm]
    ds.InstanceNumber = instance
    ds.PixelData = pixels.astype("<i2").tobytes()
    ds.save_as(path, enforce_file_format=True)


def test_dicom_slices_sorted_rescaled_and_spaced(tmp_path):
    pytest.importorskip("pydicom")
    rng = np.random.default_rng(5)
    raw = rng.integers(0, 1500, size=(3, 6, 5))
    # written out of order: the stack must follow ImagePositionPatient z
    for k in (2, 0, 1):
        _write_ct_slice(tmp_path / f"img{(5 - k):03d}.dcm", raw[k], z_mm=10.0 + 1.25 * k,
                        instance=k + 1)
    volume, spacing = load_ct_slices(tmp_path)
    assert volume.shape == (6, 5, 3)
    for k in range(3):
        assert np.array_equal(volume[:, :, k], raw[k] * 2.0 - 1024.0)  # Hounsfield units
    assert np.allclose(spacing, [0.6e-3, 0.7e-3, 1.25e-3])


def test_dicom_slices_of_mismatched_size(tmp_path):
    pytest.importorskip("pydicom")
    # name order differs from z order: the error must name the odd file, not its neighbour
    _write_ct_slice(tmp_path / "a.dcm", np.zeros((6, 5)), 0.0, 1)
    _write_ct_slice(tmp_path / "b.dcm", np.zeros((6, 4)), 2.0, 3)
    _write_ct_slice(tmp_path / "c.dcm", np.zeros((6, 5)), 1.0, 2)
    with pytest.raises(DrillingInputError) as err:
        load_ct_slices(tmp_path)
    assert err.value.file.endswith("b.dcm") and err.value.key == "slices"


def test_segmentation_recovers_noisy_phantom_layers(noisy_phantom):
    vol, geom, truth = noisy_phantom
    seed = tuple(int(v) for v in np.floor(vol.model_to_voxel(geom.necrosis_centre)))
    labels = segment_bone(vol.density, SegmentationParams(necrosis_seeds=[seed]))
    for layer in Layer:
        score = dice(labels == layer, truth.labels == layer)
        assert score > 0.9, f"{layer.name}: Dice {score:.3f}"


def test_threshold_alone_cannot_find_necrosis(noisy_phantom):
    # Without a seed the necrotic head region is (wrongly) marrow: geometry is needed.
    vol, _, truth = noisy_phantom
    labels = segment_bone(vol.density, SegmentationParams())
    assert not np.any(labels == Layer.NECROSIS)
    assert np.mean(labels[truth.labels == Layer.NECROSIS] == Layer.MARROW) > 0.9


def test_segment_volume_clears_background(noisy_phantom):
    vol, _geom, _ = noisy_phantom
    seg = segment_volume(vol.density, vol.spacing, SegmentationParams())
    assert np.all(seg.density[seg.labels == Layer.NONE] == 0)
    assert seg.total_mass() > 0


def test_empty_segmentation_and_bad_seed(noisy_phantom):
    with pytest.raises(DrillingInputError) as err:
        segment_bone(np.full((8, 8, 8), 10.0), SegmentationParams())
    assert err.value.key == "thresholds.cancellous" and "empty" in str(err.value)
    vol, _, _ = noisy_phantom
    with pytest.raises(DrillingInputError, match="necrosis_seeds"):
        segment_bone(vol.density, SegmentationParams(necrosis_seeds=[(0, 0, 0)]))  # outside bone
    with pytest.raises(DrillingInputError, match="necrosis_seeds"):
        segment_bone(vol.density, SegmentationParams(necrosis_seeds=[(999, 0, 0)]))
    with pytest.raises(DrillingInputError, match="thresholds.cancellous"):
        SegmentationParams(cortical=100.0, cancellous=200.0)
