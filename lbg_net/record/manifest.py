"""The session manifest stored in a recording's MCAP metadata (``lbg.session``):
what was run (setup file text, recorder params), with which software, which
model files (with their SHA-256), the obstacle world, who operated, and notes.

MCAP metadata maps strings to strings; structured values are JSON.
"""

from __future__ import annotations

import hashlib
import json
import platform
import socket
import sys
import time
from dataclasses import dataclass, field
from importlib.metadata import PackageNotFoundError, version
from pathlib import Path
from typing import Any

from lbg_net.bus.config import load_yaml
from lbg_net.errors import ConfigError

MODEL_SUFFIXES = (".npz", ".json")


@dataclass(frozen=True)
class SessionInfo:
    """Who and what a recording is about (all optional). ``label`` is the class of
    the demonstration (e.g. ``expert``) when the recording is used as training data."""

    operator: str = ""
    subject: str = ""
    notes: str = ""
    label: str = ""
    setup_file: Path | None = None
    world: Path | None = None
    models: tuple[Path, ...] = ()
    extra: dict[str, str] = field(default_factory=dict)


def _version(dist: str) -> str:
    try:
        return version(dist)
    except PackageNotFoundError:
        return "not installed"


def _sha256(path: Path) -> str:
    h = hashlib.sha256()
    with path.open("rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


def _walk(node: Any, trail: tuple[str, ...] = ()):
    """(key path, value) of every scalar in nested YAML data."""
    if isinstance(node, dict):
        for k, v in node.items():
            yield from _walk(v, trail + (str(k),))
    elif isinstance(node, list):
        for i, v in enumerate(node):
            yield from _walk(v, trail + (str(i),))
    else:
        yield trail, node


def find_in_setup(setup: Any, base: Path) -> tuple[list[Path], Path | None]:
    """Model files (values under a key containing ``model``) and the first ``world``
    file named anywhere in a setup, resolved like the config loader does."""
    models: list[Path] = []
    world = None
    for trail, value in _walk(setup):
        if not isinstance(value, str):
            continue
        names = [t for t in trail if not t.isdigit()]
        last = names[-1] if names else ""
        path = Path(value).expanduser()
        path = path if path.is_absolute() else base / path
        if "model" in last and value.endswith(MODEL_SUFFIXES):
            models.append(path)
        elif last == "world" and world is None:
            world = path
    return models, world


def build_manifest(
    info: SessionInfo, *, rig: str, keys: tuple[str, ...], params: dict[str, Any]
) -> dict[str, str]:
    """The ``lbg.session`` metadata record."""
    setup_text = ""
    models = list(info.models)
    world = info.world
    if info.setup_file is not None:
        try:
            setup_text = info.setup_file.read_text()
        except OSError as exc:
            raise ConfigError(
                f"cannot read setup file: {exc.strerror}", file=str(info.setup_file)
            ) from None
        found_models, found_world = find_in_setup(
            load_yaml(info.setup_file), info.setup_file.resolve().parent
        )
        models += [m for m in found_models if m not in models]
        world = world or found_world
    model_rows = [
        {
            "path": str(m),
            "sha256": _sha256(m) if m.is_file() else "missing",
            "bytes": m.stat().st_size if m.is_file() else 0,
        }
        for m in models
    ]
    world_data = load_yaml(world) if world is not None and world.is_file() else None
    manifest = {
        "rig": rig,
        "keys": json.dumps(list(keys)),
        "operator": info.operator,
        "subject": info.subject,
        "notes": info.notes,
        "label": info.label,
        "started_utc": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()),
        "host": socket.gethostname(),
        "software": json.dumps(
            {
                "lbg_net": _version("lbg-net"),
                "python": sys.version.split()[0],
                "platform": platform.platform(),
                "eclipse-zenoh": _version("eclipse-zenoh"),
                "mcap": _version("mcap"),
                "msgpack": _version("msgpack"),
            },
            sort_keys=True,
        ),
        "setup_file": str(info.setup_file) if info.setup_file else "",
        "setup_yaml": setup_text,
        "models": json.dumps(model_rows),
        "world_file": str(world) if world else "",
        "world": json.dumps(world_data) if world_data is not None else "",
        "recorder_params": json.dumps(params, default=str, sort_keys=True),
    }
    manifest.update(info.extra)
    return manifest
