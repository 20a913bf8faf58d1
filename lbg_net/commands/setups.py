"""Setup files and study protocols by path or by the bare name of a shipped one
(``sim_teleop.yaml`` or ``sim_teleop``: ``lbg_net/configs``; ``ch4_small.yaml``:
``lbg_net/configs/studies``; through importlib.resources)."""

from __future__ import annotations

from importlib import resources
from pathlib import Path

from lbg_net.errors import ConfigError

#: what is shipped where: kind -> folder within lbg_net.configs ("" for the package itself)
FOLDERS = {"setup": "", "study protocol": "studies"}


def _shipped_folder(kind: str):
    folder = resources.files("lbg_net.configs")
    return folder / FOLDERS[kind] if FOLDERS[kind] else folder


def shipped(kind: str = "setup") -> list[str]:
    """The names of the shipped files of ``kind`` (a key of :data:`FOLDERS`)."""
    return sorted(p.name for p in _shipped_folder(kind).iterdir() if p.name.endswith(".yaml"))


def shipped_setups() -> list[str]:
    return shipped("setup")


def find_shipped(name: str, kind: str = "setup") -> str:
    """``name`` if it is a file, else the shipped file of ``kind`` of that name (``.yaml``
    optional); a ConfigError naming the file, the folders searched and the shipped names
    otherwise."""
    if Path(name).is_file():
        return name
    folder = _shipped_folder(kind)
    if "/" not in name and "\\" not in name:
        candidate = name if name.endswith((".yaml", ".yml")) else f"{name}.yaml"
        found = folder / candidate
        if found.is_file():
            return str(found)
    raise ConfigError(f"{kind} file not found: {name} (searched: {Path.cwd()}, {folder}; shipped {kind}s, "
                      f"usable by name: {', '.join(shipped(kind))})")


def find_setup(name: str) -> str:
    """``name`` if it is a file, else the shipped setup of that name; ConfigError naming both otherwise."""
    return find_shipped(name, "setup")


def find_protocol(name: str) -> str:
    """``name`` if it is a file, else the shipped study protocol (configs/studies) of that name."""
    return find_shipped(name, "study protocol")
