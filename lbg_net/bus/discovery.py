"""Where a running setup's hub is: the launcher writes its endpoint to a well-known
runtime file, so command-line tools (``lbg-net list``, ``echo``, ``hz``, ``status``)
find the bus without being told.

One JSON file per launcher, ``<runtime dir>/hub-<pid>-<n>.json`` (``n`` counts the
launchers of one process: a test or a study may run several at once) with the rig, the hub's
endpoint, the setup file and the launcher's pid; the runtime dir is ``$LBG_RUNTIME_DIR``,
else ``$XDG_RUNTIME_DIR/lbg-net``, else ``/tmp/lbg-net-<uid>``. A file whose launcher is
gone (killed with SIGKILL) is ignored and removed by the next reader.
"""

from __future__ import annotations

import itertools
import json
import os
import tempfile
from dataclasses import dataclass
from pathlib import Path

RUNTIME_ENV = "LBG_RUNTIME_DIR"

_LAUNCHERS = itertools.count(1)  # this process's launchers (next() is atomic under the GIL)


def runtime_dir() -> Path:
    if os.environ.get(RUNTIME_ENV):
        return Path(os.environ[RUNTIME_ENV])
    if os.environ.get("XDG_RUNTIME_DIR"):
        return Path(os.environ["XDG_RUNTIME_DIR"]) / "lbg-net"
    return Path(tempfile.gettempdir()) / f"lbg-net-{os.getuid()}"


@dataclass(frozen=True)
class HubInfo:
    rig: str
    endpoint: str
    config: str
    pid: int
    path: Path


def write_hub(rig: str, endpoint: str, config: str | Path) -> Path:
    """Announce this process's hub; returns the file (remove it with :func:`remove_hub`)."""
    folder = runtime_dir()
    folder.mkdir(parents=True, exist_ok=True, mode=0o700)
    path = folder / f"hub-{os.getpid()}-{next(_LAUNCHERS)}.json"
    fd, tmp = tempfile.mkstemp(dir=folder, prefix=path.stem, suffix=".tmp")
    with os.fdopen(fd, "w") as f:
        json.dump({"rig": rig, "endpoint": endpoint, "config": str(config), "pid": os.getpid()}, f)
    os.replace(tmp, path)  # readers never see half a file
    return path


def remove_hub(path: Path) -> None:
    try:
        path.unlink()
    except FileNotFoundError:
        pass


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True


def running_hubs() -> list[HubInfo]:
    """The hubs of launchers still running, newest file first."""
    folder = runtime_dir()
    out = []
    for path in sorted(folder.glob("hub-*.json"), key=lambda p: p.stat().st_mtime, reverse=True) \
            if folder.is_dir() else []:
        try:
            d = json.loads(path.read_text())
            info = HubInfo(str(d["rig"]), str(d["endpoint"]), str(d.get("config", "")), int(d["pid"]), path)
        except (OSError, ValueError, KeyError, TypeError):
            continue  # being written, or not ours
        if _alive(info.pid):
            out.append(info)
        else:
            remove_hub(path)
    return out
