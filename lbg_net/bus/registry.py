"""Name -> class registries, imported lazily (like python-can's interface registry).

A driver or service is registered as ``"module:Class"``, so naming ``evdev`` in a
config imports python-evdev only when that driver is used.
"""

from __future__ import annotations

import importlib
from collections.abc import Mapping

from lbg_net.errors import ConfigError


class LazyRegistry:
    def __init__(self, what: str, entries: Mapping[str, str]):
        self.what = what
        self._entries = dict(entries)

    def names(self) -> list[str]:
        return sorted(self._entries)

    def register(self, name: str, target: str) -> None:
        self._entries[name] = target

    def load(self, name: str, *, file: str | None = None, key: str | None = None) -> type:
        target = self._entries.get(name)
        if target is None:
            raise ConfigError(f"unknown {self.what} {name!r} (known: {', '.join(self.names())})", file=file, key=key)
        module_name, _, attr = target.partition(":")
        module = importlib.import_module(module_name)
        return getattr(module, attr)


#: device role -> registry of its drivers
DRIVERS: dict[str, LazyRegistry] = {
    "wheel_pedal": LazyRegistry(
        "wheel/pedal driver",
        {
            "sim": "lbg_net.devices.wheel.sim:SimWheelPedal",
            "can": "lbg_net.devices.wheel.can:CanWheelPedal",
            "can_sim": "lbg_net.devices.wheel.can:SimEcuWheelPedal",
            "evdev": "lbg_net.devices.wheel.evdev:EvdevWheelPedal",
        },
    ),
    "phantom": LazyRegistry(
        "stylus driver",
        {
            "sim": "lbg_net.devices.phantom.sim:SimStylus",
            "openhaptics": "lbg_net.devices.phantom.openhaptics:OpenHapticsStylus",
        },
    ),
    "dani": LazyRegistry(
        "robot driver",
        {
            "sim": "lbg_net.devices.robot.sim:SimRobotLink",
            "udp": "lbg_net.devices.robot.udp:UdpRobotLink",
        },
    ),
}

SERVICES = LazyRegistry(
    "service kind",
    {
        "wheel_pedal": "lbg_net.services.wheel:WheelPedalService",
        "teleop": "lbg_net.services.teleop:TeleopService",
        "dani": "lbg_net.services.robot:DaniService",
        "guidance": "lbg_net.services.guidance:GuidanceService",
        "inference": "lbg_net.services.inference:InferenceService",
        "phantom": "lbg_net.services.phantom:PhantomService",
        "recorder": "lbg_net.services.recorder:RecorderService",
        "viewer": "lbg_net.services.viewer:ViewerService",
        "echo": "lbg_net.services.echo:EchoService",
        "sim_robot": "lbg_net.services.sim_robot:SimRobotService",
    },
)
