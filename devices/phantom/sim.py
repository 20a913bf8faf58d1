"""Simulated 3-DoF haptic stylus: the mechanics of
:class:`lbg_net.sim.world.stylus.StylusPlant` behind the stylus role."""

from __future__ import annotations

import numpy as np

from lbg_net.devices.phantom.base import StylusDevice, StylusSample
from lbg_net.sim.world.stylus import SimStylusParams, StylusPlant


class SimStylus(StylusDevice):
    Params = SimStylusParams

    def __init__(self, params: SimStylusParams = SimStylusParams()):
        self.params = params
        self.plant = StylusPlant(params)
        self.limits = self.plant.limits
        self.init_rendering()

    def read(self) -> StylusSample:
        p = self.plant
        return StylusSample(p.x.copy(), p.v.copy(), p.buttons, 0)

    def _write_force(self, force_n: np.ndarray) -> None:
        self.plant.write_force(force_n)

    def apply_human(self, force_n: np.ndarray) -> None:
        """The (simulated) operator's hand force on the tool (N, (3,)); NaN -> zero."""
        self.plant.apply_human(force_n)

    def press(self, buttons: int) -> None:
        self.plant.press(buttons)

    def reset(self, x_m: np.ndarray | None = None) -> None:
        self.plant.reset(x_m)

    def step(self, dt: float) -> None:
        self.plant.step(dt)
