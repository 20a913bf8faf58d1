"""Per-layer mechanical, cutting and vibration parameters.

Stiffness: the thesis (3.4.3) only says cortical bone is more than ten times
stronger than cancellous bone [74] and tunes the layers after Brown et al.
[75].  The defaults keep that ratio (900 vs 80 N/m, 11x) and stay inside what
a Phantom Omni renders stably (its passivity bound is about 1 kN/m).

Cutting: a voxel's density falls at ``erosion_per_rad * reference_density``
per radian of drill rotation when the bit fully overlaps it (so the rate
scales with drill speed and time); harder bone erodes slower.

Vibration (3.4.4): stiffer material -> lower frequency, higher amplitude [73].
The numbers are chosen to respect that ordering and to stay well below the
force limit; the thesis gives none.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from lbg_net.sim.drilling._errors import DrillingInputError
from lbg_net.sim.drilling.volume import Layer


@dataclass(frozen=True)
class LayerMaterial:
    """Parameters of one tissue layer.

    Attributes
    ----------
    stiffness : float
        Penalty stiffness (N/m) of the layer at its reference density.
    reference_density : float
        Density (kg/m^3) at which ``stiffness`` applies; a voxel's stiffness
        and material fraction scale with ``density / reference_density``.
    erosion_per_rad : float
        Fraction of ``reference_density`` removed per radian of drill rotation
        from a fully overlapped voxel.
    vibration_hz, vibration_amplitude : float
        Drill vibration (Hz, N) while the layer dominates the contact.
    """

    stiffness: float
    reference_density: float
    erosion_per_rad: float
    vibration_hz: float
    vibration_amplitude: float

    def __post_init__(self) -> None:
        for name in ("stiffness", "reference_density", "erosion_per_rad", "vibration_hz",
                     "vibration_amplitude"):
            value = getattr(self, name)
            if not (np.isfinite(value) and value >= 0):
                raise DrillingInputError(f"must be finite and >= 0 (got {value!r})",
                                         key=f"materials.{name}")
        if self.reference_density <= 0:
            raise DrillingInputError("must be > 0", key="materials.reference_density")


def _default_layers() -> dict[Layer, LayerMaterial]:
    return {
        Layer.CORTICAL: LayerMaterial(900.0, 1850.0, 1 / 150, 90.0, 0.25),
        Layer.CANCELLOUS: LayerMaterial(80.0, 650.0, 1 / 20, 150.0, 0.12),
        Layer.NECROSIS: LayerMaterial(40.0, 300.0, 1 / 15, 180.0, 0.08),
        Layer.MARROW: LayerMaterial(15.0, 300.0, 1 / 5, 220.0, 0.05),
    }


@dataclass(frozen=True)
class Materials:
    """Materials of the four bone layers (NONE is never material).

    The lookup tables are indexed by the uint8 label array of a volume.
    """

    layers: dict[Layer, LayerMaterial] = field(default_factory=_default_layers)

    def __post_init__(self) -> None:
        missing = {Layer.CORTICAL, Layer.CANCELLOUS, Layer.MARROW, Layer.NECROSIS} - set(
            self.layers)
        if missing:
            raise DrillingInputError(f"missing layers {sorted(m.name for m in missing)}",
                                     key="materials")
        if Layer.NONE in self.layers:
            raise DrillingInputError("NONE is empty space and has no material",
                                     key="materials")

    def lut(self, attribute: str) -> np.ndarray:
        """float64 table of ``attribute`` per Layer code (0 for NONE)."""
        table = np.zeros(len(Layer))
        for layer, mat in self.layers.items():
            table[layer] = getattr(mat, attribute)
        return table
