"""Numerical core of the chapter 3 femur drilling simulator (pure numpy/scipy).

* :mod:`.volume` -- voxel bone model, loading, thesis 3.4.6 index mapping
* :mod:`.phantom` -- synthetic femur-like phantom with known geometry
* :mod:`.segmentation` -- thresholds + region growing
* :mod:`.materials`, :mod:`.contact` -- per-layer parameters; bit/voxel force and removal
* :mod:`.thermal` -- bone temperature and necrosis thresholds
* :mod:`.guidance` -- eq. 16/17 guidance force
* :mod:`.sim` -- the 1 kHz :class:`DrillingSim` step
* :mod:`.xray` -- digitally reconstructed radiographs
"""

from lbg_net.sim.drilling._errors import DrillingInputError
from lbg_net.sim.drilling.contact import Contact, VoxelContact, cap_depth_from_fraction
from lbg_net.control.drilling import gain_from_similarity, guidance_force
from lbg_net.sim.drilling.materials import LayerMaterial, Materials
from lbg_net.sim.drilling.phantom import FemurGeometry, LayerDensities, make_femur_phantom
from lbg_net.sim.drilling.segmentation import SegmentationParams, dice, segment_bone, segment_volume
from lbg_net.sim.drilling.sim import DrillingConfig, DrillingSim, DrillStepResult
from lbg_net.sim.drilling.thermal import (
    THESIS_NECROSIS_THRESHOLDS,
    BoneThermalModel,
    NecrosisEvent,
    NecrosisMonitor,
    NecrosisThreshold,
    ThermalParams,
)
from lbg_net.sim.drilling.volume import (
    BoneVolume,
    Layer,
    load_ct_slices,
    load_volume,
    model_to_voxel,
    voxel_to_model,
)
from lbg_net.sim.drilling.xray import Radiograph, radiograph, standard_views

__all__ = [
    "THESIS_NECROSIS_THRESHOLDS",
    "BoneThermalModel",
    "BoneVolume",
    "Contact",
    "DrillStepResult",
    "DrillingConfig",
    "DrillingInputError",
    "DrillingSim",
    "FemurGeometry",
    "Layer",
    "LayerDensities",
    "LayerMaterial",
    "Materials",
    "NecrosisEvent",
    "NecrosisMonitor",
    "NecrosisThreshold",
    "Radiograph",
    "SegmentationParams",
    "ThermalParams",
    "VoxelContact",
    "cap_depth_from_fraction",
    "dice",
    "gain_from_similarity",
    "guidance_force",
    "load_ct_slices",
    "load_volume",
    "make_femur_phantom",
    "model_to_voxel",
    "radiograph",
    "segment_bone",
    "segment_volume",
    "standard_views",
    "voxel_to_model",
]
