"""Simulated haptic wheel and pedal: the mechanics of
:class:`lbg_net.sim.world.wheel_pedal.WheelPedalPlant` behind the wheel/pedal role."""

from __future__ import annotations

from lbg_net.devices.wheel.base import WheelPedalDevice, WheelPedalSample
from lbg_net.sim.world.wheel_pedal import SimWheelPedalParams, WheelPedalPlant


class SimWheelPedal(WheelPedalDevice):
    Params = SimWheelPedalParams

    def __init__(self, params: SimWheelPedalParams = SimWheelPedalParams()):
        self.params = params
        self.plant = WheelPedalPlant(params)
        self.steer_limits = self.plant.steer_limits
        self.pedal_limits = self.plant.pedal_limits

    def read(self) -> WheelPedalSample:
        return WheelPedalSample(*self.plant.reading())

    def _write_torque(self, steer_nm: float, pedal_nm: float) -> None:
        self.plant.write_torque(steer_nm, pedal_nm)

    def apply_human(self, steer_torque_nm: float, pedal_force_n: float) -> None:
        """The (simulated) operator's hand torque on the wheel and foot force on the pedal."""
        self.plant.apply_human(steer_torque_nm, pedal_force_n)

    def step(self, dt: float) -> None:
        self.plant.step(dt)
