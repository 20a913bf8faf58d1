"""Wheel and pedal guidance (chapter 4): inference output + obstacle -> impedance
commands, shared by the guidance service and the lock-step simulations.

Modes: ``none`` (zero impedance), ``constant`` (fixed gains to fixed set-points),
``sg_vic`` (eq. 35-36: stiffness only) and ``mg_vic`` (eq. 37-38: stiffness and
damping), with the learned gains K_LbG, B_LbG and the HMM-GMR set-points from the
inference engine. Stale or missing inference output means no guidance: the
commands then carry zero gains (and expire on the device anyway).

The learned gain is one number (eq. 25/26); steering and pedal scale it by
``steer_gain_scale`` / ``pedal_gain_scale`` because eq. 35 divides it by a distance
(m) while eq. 36 multiplies it by a speed (m/s).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Literal

from lbg_net.bus.config import check_range
from lbg_net.errors import ConfigError
from lbg_net.control.laws import (AxisGains, AxisImpedance, AxisReading, ObstacleScaling, WheelPedalObservation,
                                  WheelPedalReference, axis_command, wheel_pedal_guidance)
from lbg_net.control.limits import AxisLimits
from lbg_net.guidance.inference import InferenceOutput
from lbg_net.bus.messages import ImpedanceCommand

Mode = Literal["none", "constant", "sg_vic", "mg_vic"]


@dataclass(frozen=True)
class ConstantAxis:
    stiffness: float = 0.0        # N·m/rad
    damping: float = 0.0          # N·m·s/rad
    setpoint_rad: float = 0.0

    def __post_init__(self) -> None:
        check_range(self, 0.0, 1e5, "stiffness")
        check_range(self, 0.0, 1e4, "damping")
        check_range(self, -10.0, 10.0, "setpoint_rad")


@dataclass(frozen=True)
class ObstacleScalingConfig:
    lateral_floor_m: float = 0.1
    range_max_m: float = 3.0
    pedal_without_obstacle: float = 0.0

    def __post_init__(self) -> None:
        check_range(self, 0.0, 100.0, "lateral_floor_m", above=True)
        check_range(self, self.lateral_floor_m, 100.0, "range_max_m", above=True)
        check_range(self, 0.0, 1.0, "pedal_without_obstacle")

    def build(self) -> ObstacleScaling:
        return ObstacleScaling(self.lateral_floor_m, self.range_max_m, self.pedal_without_obstacle)


@dataclass(frozen=True)
class WheelGuidanceConfig:
    mode: Mode = "none"
    valid_for_s: float = 0.1
    steer_gain_scale: float = 1.0
    #: ``rule``: resolved by a study's pre-registration (lbg_net.study.ch4: at the robot's top
    #: speed a top-speed pedal error asks the pedal torque limit); a running guidance needs a number
    pedal_gain_scale: float | Literal["rule"] = 1.0
    steer_torque_limit_nm: float = 2.0
    pedal_torque_limit_nm: float = 1.5
    steer_stiffness_max: float = 20.0
    pedal_stiffness_max: float = 20.0
    steer_damping_max: float = 2.0
    pedal_damping_max: float = 2.0
    obstacle: ObstacleScalingConfig = ObstacleScalingConfig()
    steer: ConstantAxis = ConstantAxis()
    pedal: ConstantAxis = ConstantAxis()

    def __post_init__(self) -> None:
        # a command outlives its sender by valid_for_s: bounded, so a dead guidance service means no force soon
        check_range(self, 1e-3, 1.0, "valid_for_s")
        check_range(self, 0.0, 100.0, "steer_torque_limit_nm", "pedal_torque_limit_nm")
        check_range(self, 0.0, 1e5, "steer_stiffness_max", "pedal_stiffness_max")
        check_range(self, 0.0, 1e4, "steer_damping_max", "pedal_damping_max")
        check_range(self, 0.0, math.inf, "steer_gain_scale")
        if self.pedal_gain_scale != "rule":
            check_range(self, 0.0, math.inf, "pedal_gain_scale")


class WheelGuidance:
    def __init__(self, cfg: WheelGuidanceConfig):
        if cfg.pedal_gain_scale == "rule":
            raise ConfigError("'rule' is resolved by a study's pre-registration (lbg-net experiment); "
                              "a running guidance needs a number", key="pedal_gain_scale")
        self.cfg = cfg
        self.scaling = cfg.obstacle.build()
        self.steer_limits = AxisLimits(cfg.steer_stiffness_max, cfg.steer_damping_max, cfg.steer_torque_limit_nm)
        self.pedal_limits = AxisLimits(cfg.pedal_stiffness_max, cfg.pedal_damping_max, cfg.pedal_torque_limit_nm)
        self._last_key: tuple | None = None
        self._last_impedances: tuple[AxisImpedance, AxisImpedance] = (AxisImpedance.zero(), AxisImpedance.zero())

    def impedances(self, out: InferenceOutput | None, obs: WheelPedalObservation
                   ) -> tuple[AxisImpedance, AxisImpedance]:
        """(steer, pedal) impedances for the current observation."""
        c = self.cfg
        if c.mode == "none":
            return AxisImpedance.zero(), AxisImpedance.zero()
        if c.mode == "constant":
            return (AxisImpedance(c.steer.stiffness, c.steer.damping, c.steer.setpoint_rad, 0.0, 0.0, False),
                    AxisImpedance(c.pedal.stiffness, c.pedal.damping, c.pedal.setpoint_rad, 0.0, 0.0, False))
        if out is None or "steer" not in out.setpoints or "pedal" not in out.setpoints:
            return AxisImpedance.zero(), AxisImpedance.zero()
        ref = WheelPedalReference(AxisReading(*out.setpoints["steer"]), AxisReading(*out.setpoints["pedal"]))
        steer = AxisGains(out.stiffness * c.steer_gain_scale, out.damping * c.steer_gain_scale)
        pedal = AxisGains(out.stiffness * c.pedal_gain_scale, out.damping * c.pedal_gain_scale)
        imp = wheel_pedal_guidance(c.mode, obs, ref, steer, pedal, self.steer_limits, self.pedal_limits,
                                   self.scaling)
        return imp.steering, imp.pedal

    def commands(self, now: float, seq: int, out: InferenceOutput | None, obs: WheelPedalObservation
                 ) -> tuple[ImpedanceCommand, ImpedanceCommand]:
        # A command's gains and set-points depend on the inference output and the robot's view
        # of the obstacle, not on the device state (which only the expected-force figure of
        # AxisImpedance uses; the device renders against its own state), so a guidance
        # service answering every device sample recomputes the laws only when those change.
        key = (out, obs.obstacle, obs.speed_m_s)
        if key != self._last_key:
            self._last_key = key
            self._last_impedances = self.impedances(out, obs)
        s, p = self._last_impedances
        until = now + self.cfg.valid_for_s
        return (axis_command(s, "steer", self.cfg.steer_torque_limit_nm, seq=seq, stamp_s=now, valid_until_s=until),
                axis_command(p, "pedal", self.cfg.pedal_torque_limit_nm, seq=seq, stamp_s=now, valid_until_s=until))
