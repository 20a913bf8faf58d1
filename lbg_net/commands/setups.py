"""Setup files by path or by the bare name of a shipped one (``sim_teleop.yaml`` or
``sim_teleop``: ``lbg_net/configs``, through importlib.resources)."""

from __future__ import annotations

from importlib import resources
from pathlib import Path

from lbg_net.errors import ConfigError


def shipped_setups() -> list[str]:
    return sorted(p.name for p in resources.files("lbg_net.configs").iterdir() if p.name.endswith(".yaml"))


def find_setup(name: str) -> str:
    """``name`` if it is a file, else the shipped setup of that name; ConfigError naming both otherwise."""
    if Path(name).is_file():
        return name
    if "/" not in name and "\\" not in name:
        candidate = name if name.endswith((".yaml", ".yml")) else f"{name}.yaml"
        shipped = resources.files("lbg_net.configs") / candidate
        if shipped.is_file():
            return str(shipped)
    raise ConfigError(f"setup file not found: {name} (shipped setups, usable by name: {', '.join(shipped_setups())})")
