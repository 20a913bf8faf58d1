"""Numerical core of the chapter 3 femur drilling simulator (pure numpy/scipy).

* :mod:`.volume` -- voxel bone model, loading, thesis 3.4.6 index mapping
* :mod:`.phantom` -- synthetic femur-like phantom with known geometry
* :mod:`.segmentation` -- thresholds + region growing
"""

from lbg_net.drilling._errors import DrillingInputError
from lbg_net.drilling.phantom import FemurGeometry, LayerDensities, make_femur_phantom
from lbg_net.drilling.segmentation import SegmentationParams, dice, segment_bone, segment_volume
from lbg_net.drilling.volume import (
    BoneVolume,
    Layer,
    load_ct_slices,
    load_volume,
    model_to_voxel,
    voxel_to_model,
)

__all__ = [
    "BoneVolume",
    "DrillingInputError",
    "FemurGeometry",
    "Layer",
    "LayerDensities",
    "SegmentationParams",
    "dice",
    "load_ct_slices",
    "load_volume",
    "make_femur_phantom",
    "model_to_voxel",
    "segment_bone",
    "segment_volume",
    "voxel_to_model",
]
