"""Guidance service: turns similarity (and the robot's view of obstacles) into
impedance commands for the devices, at 50 Hz, each valid for ``valid_for_s``.

Modes here: ``none`` (zero impedance: the device renders no force) and ``constant``
(fixed stiffness and damping towards fixed set-points). The learned modes
(``sg_vic``, ``mg_vic``, ``hmm``, ``hcrf``) build on the same publishing path.
Commands expire on the device, so a dead guidance service means no force.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

from lbg_net.messages import IMPEDANCE_PEDAL, IMPEDANCE_STEER, ImpedanceCommand
from lbg_net.service import Service


@dataclass(frozen=True)
class AxisGains:
    stiffness: float = 0.0        # N·m/rad
    damping: float = 0.0          # N·m·s/rad
    setpoint_rad: float = 0.0
    force_limit: float = 1.0      # N·m


@dataclass(frozen=True)
class GuidanceParams:
    mode: Literal["none", "constant"] = "none"
    rate_hz: float = 50.0
    valid_for_s: float = 0.1
    steer: AxisGains = AxisGains()
    pedal: AxisGains = AxisGains()


class GuidanceService(Service):
    KIND = "guidance"
    Params = GuidanceParams
    SEGMENT = "guidance"

    def setup(self) -> None:
        self.pubs = {"steer": self.bus.publisher(IMPEDANCE_STEER), "pedal": self.bus.publisher(IMPEDANCE_PEDAL)}

    def axis_command(self, axis: str, now: float) -> ImpedanceCommand:
        p = self.params
        g: AxisGains = getattr(p, axis)
        on = p.mode == "constant"
        return ImpedanceCommand(
            seq=self.next_seq(), stamp_s=now, axis=axis,
            stiffness=g.stiffness if on else 0.0, damping=g.damping if on else 0.0,
            setpoint_rad=g.setpoint_rad, setpoint_rate_rad_s=0.0,
            force_limit=g.force_limit if on else 0.0, valid_until_s=now + p.valid_for_s,
        )

    def step(self, now: float) -> None:
        for axis, pub in self.pubs.items():
            pub.put(self.axis_command(axis, now))
