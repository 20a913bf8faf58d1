"""Name -> class registries, imported lazily (like python-can's interface registry).

A driver or service is registered as ``"module:Class"``, so naming ``evdev`` in a
config imports python-evdev only when that driver is used.
"""

from __future__ import annotations

import importlib
from collections.abc import Mapping

from lbg_net.bus.catalog import RENAMED, SPECS
from lbg_net.errors import ConfigError


class LazyRegistry:
    def __init__(self, what: str, entries: Mapping[str, str], renamed: Mapping[str, str] | None = None):
        self.what = what
        self._entries = dict(entries)
        self._renamed = dict(renamed or {})

    def names(self) -> list[str]:
        return sorted(self._entries)

    def register(self, name: str, target: str) -> None:
        self._entries[name] = target

    def load(self, name: str, *, file: str | None = None, key: str | None = None) -> type:
        target = self._entries.get(name)
        if target is None:
            hint = f"renamed to {self._renamed[name]}; " if name in self._renamed else ""
            raise ConfigError(f"unknown {self.what} {name!r} ({hint}known: {', '.join(self.names())})",
                              file=file, key=key)
        module_name, _, attr = target.partition(":")
        module = importlib.import_module(module_name)
        return getattr(module, attr)


#: device role -> registry of its drivers
DRIVERS: dict[str, LazyRegistry] = {
    s.kind: LazyRegistry(f"{s.kind} driver", s.drivers) for s in SPECS if s.drivers
}

SERVICES = LazyRegistry("service kind", {s.kind: s.target for s in SPECS}, renamed=RENAMED)
