"""Simulated 3-DoF haptic stylus: the mechanics of
:class:`lbg_net.sim.world.stylus.StylusPlant` behind the stylus role.

By default the service's Python loop servos it (:meth:`servo`, :meth:`step`). After
:meth:`use_compiled_servo` it servos itself (``self_servo``): renderer and plant run
compiled on their own thread (:mod:`lbg_net.devices.phantom.sim_servo`) from
:meth:`open` to :meth:`close`, and the service only swaps commands, reads samples and
feeds the simulated operator's limb."""

from __future__ import annotations

import numpy as np

from lbg_net.control.servo.config import CompiledServoOwner, ServoConfig
from lbg_net.devices.phantom.base import ZERO3, StylusDevice, StylusSample
from lbg_net.sim.world.stylus import SimStylusParams, StylusPlant


class SimStylus(CompiledServoOwner, StylusDevice):
    Params = SimStylusParams

    @classmethod
    def force_peak_max(cls, params: SimStylusParams) -> float:
        return params.force_peak_n

    def __init__(self, params: SimStylusParams = SimStylusParams()):
        self.params = params
        self.plant = StylusPlant(params)
        self.limits = self.plant.limits
        self.init_rendering()
        self._last = StylusSample(self.plant.x.copy(), self.plant.v.copy())

    # -- compiled servo ----------------------------------------------------------
    def use_compiled_servo(self, config: ServoConfig) -> bool:
        """Servo in compiled code on a thread of its own from :meth:`open` on."""
        from lbg_net.devices.phantom.sim_servo import SimStylusServo

        self.servo_loop = SimStylusServo(self.plant, config)
        self.renderer = self.servo_loop.slot   # set_command() now goes to the compiled loop
        self.self_servo = True
        return True

    def close(self) -> None:
        if self.servo_loop is None:
            super().close()
            return
        self.renderer.clear()
        self.servo_loop.stop()   # its last cycle writes zero force
        self.plant.write_force(ZERO3)
        self.last_force_n = ZERO3

    @property
    def fault_detail(self) -> str:
        return "" if self.servo_loop is None else self.servo_loop.reason

    # -- the role ----------------------------------------------------------------
    def read(self) -> StylusSample:
        if self.servo_loop is not None and self.servo_loop.thread.running:
            self._last, self.last_force_n = self.servo_loop.read()
            self.compiled_tank_j = self.servo_loop.tank_j
            # the plant object mirrors the last sample (the loop owns the live state)
            self.plant.x, self.plant.v = self._last.position_m.copy(), self._last.velocity_m_s.copy()
            return self._last
        p = self.plant
        self._last = StylusSample(p.x.copy(), p.v.copy(), p.buttons, 0)
        return self._last

    def _write_force(self, force_n: np.ndarray) -> None:
        self.plant.apply_guidance(force_n)

    def apply_human(self, force_n: np.ndarray, arm_stiffness_n_m: float = 0.0, arm_damping_ns_m: float = 0.0) -> None:
        """The (simulated) operator's hand force on the tool (N, (3,)) at the last sample
        read; NaN -> zero. Under the compiled servo the arm's stiffness and damping keep
        the force following the tool's motion until the next call (the Python servo
        calls this every cycle and ignores them)."""
        if self.servo_loop is None:
            self.plant.apply_human(force_n)
            return
        s = self._last
        self.servo_loop.set_limb(np.asarray(force_n, dtype=float).reshape(3), s.position_m, s.velocity_m_s,
                                 arm_stiffness_n_m, arm_damping_ns_m, self.plant.buttons)

    def press(self, buttons: int) -> None:
        self.plant.press(buttons)

    def reset(self, x_m: np.ndarray | None = None) -> None:
        if self.servo_loop is not None and self.servo_loop.thread.running:
            raise RuntimeError("reset the simulated stylus before open(): its compiled servo loop owns the state")
        self.plant.reset(x_m)

    def step(self, dt: float) -> None:
        if self.servo_loop is None:   # the compiled loop steps the plant itself
            self.plant.step(dt)
