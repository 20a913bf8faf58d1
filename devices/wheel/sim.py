"""Simulated haptic wheel and pedal: the mechanics of
:class:`lbg_net.sim.world.wheel_pedal.WheelPedalPlant` behind the wheel/pedal role.

By default the service's Python loop renders and steps it. After
:meth:`use_compiled_servo` renderer and plant run compiled on their own thread
(:mod:`lbg_net.devices.wheel.sim_servo`) from :meth:`open` to :meth:`close`; the
service then writes commands into :attr:`command_slots` and reads samples."""

from __future__ import annotations

from lbg_net.control.servo.config import CompiledServoOwner, ServoConfig
from lbg_net.devices.wheel.base import WheelPedalDevice, WheelPedalSample
from lbg_net.sim.world.wheel_pedal import SimWheelPedalParams, WheelPedalPlant


class SimWheelPedal(CompiledServoOwner, WheelPedalDevice):
    Params = SimWheelPedalParams

    @classmethod
    def torque_maxima(cls, params: SimWheelPedalParams) -> tuple[float, float]:
        return params.steer_torque_max_nm, params.pedal_torque_max_nm

    def __init__(self, params: SimWheelPedalParams = SimWheelPedalParams()):
        self.params = params
        self.plant = WheelPedalPlant(params)
        self.steer_limits = self.plant.steer_limits
        self.pedal_limits = self.plant.pedal_limits
        self.last_torques = (0.0, 0.0)
        #: (steer, pedal) tank levels (J, NaN: no tank) the compiled loop reported
        self.last_tank_j = (float("nan"), float("nan"))
        self._last = WheelPedalSample(*self.plant.reading())

    # -- compiled servo ----------------------------------------------------------
    def use_compiled_servo(self, config: ServoConfig) -> bool:
        """Render and step in compiled code on a thread of its own from :meth:`open` on."""
        from lbg_net.devices.wheel.sim_servo import SimWheelPedalServo

        self.servo_loop = SimWheelPedalServo(self.plant, config)
        return True

    @property
    def command_slots(self) -> dict:
        """Per axis, where commands enter the compiled loop (``set_command``/``clear``)."""
        return self.servo_loop.slots

    def close(self) -> None:
        if self.servo_loop is not None:
            for slot in self.servo_loop.slots.values():
                slot.clear()
            self.servo_loop.stop()   # its last cycle writes zero torque
        super().close()

    # -- the role ----------------------------------------------------------------
    def read(self) -> WheelPedalSample:
        if self.servo_loop is not None and self.servo_loop.thread.running:
            self._last, self.last_torques = self.servo_loop.read()
            self.last_tank_j = self.servo_loop.tank_j
            # the plant object mirrors the last sample (the loop owns the live state)
            pl, r = self.plant, self._last
            pl.steer, pl.steer_rate, pl.pedal, pl.pedal_rate = r.steer_rad, r.steer_rate_rad_s, r.pedal_rad, r.pedal_rate_rad_s
        else:
            self._last = WheelPedalSample(*self.plant.reading())
        return self._last

    def _write_torque(self, steer_nm: float, pedal_nm: float) -> None:
        self.plant.apply_guidance(steer_nm, pedal_nm)

    def apply_human(self, steer_torque_nm: float, pedal_force_n: float,
                    hand_gains: tuple[float, float] = (0.0, 0.0), foot_gains: tuple[float, float] = (0.0, 0.0)) -> None:
        """The (simulated) operator's hand torque on the wheel and foot force on the pedal
        at the last sample read. Under the compiled servo the limbs' (stiffness,
        damping) gains keep them following the wheel and pedal until the next call (the
        Python loop calls this every cycle and ignores them)."""
        if self.servo_loop is None:
            self.plant.apply_human(steer_torque_nm, pedal_force_n)
        else:
            self.servo_loop.set_limb(steer_torque_nm, pedal_force_n, self._last, hand_gains, foot_gains)

    def step(self, dt: float) -> None:
        if self.servo_loop is None:   # the compiled loop steps the plant itself
            self.plant.step(dt)
