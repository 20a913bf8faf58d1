"""Echo service (for benchmarks and tests): answers each wheel state with an
impedance command that carries the state's timestamp, from the Zenoh callback."""

from __future__ import annotations

from dataclasses import dataclass

from lbg_net.bus.messages import IMPEDANCE_STEER, WHEEL_STATE, ImpedanceCommand
from lbg_net.bus.runtime import Service


@dataclass(frozen=True)
class EchoParams:
    rate_hz: float = 10.0


class EchoService(Service):
    KIND = "echo"
    Params = EchoParams

    def setup(self) -> None:
        self.pub = self.bus.publisher(IMPEDANCE_STEER)
        self.bus.subscriber(WHEEL_STATE, self._on_state)

    def _on_state(self, s) -> None:
        self.pub.put(ImpedanceCommand(
            seq=s.seq, stamp_s=s.stamp_s, axis="steer", stiffness=0.0, damping=0.0,
            setpoint_rad=s.steer_rad, setpoint_rate_rad_s=s.steer_rate_rad_s,
            force_limit=0.0, valid_until_s=s.stamp_s,
        ))
