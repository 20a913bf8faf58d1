"""Where numba caches the compiled kernels (servo loops, skill-model kernels); imports
numba only when called, so nothing that runs without compiled code loads it.

numba keys a cached function on its own source file only: a kernel that calls (and
inlines) a function of another file keeps its stale machine code after that other file
changed (numba issue #6845). So the cache lives in a folder named by a fingerprint of
every library source file (path, size, mtime): any change of the code starts a fresh
cache, and an unchanged install loads the kernels it compiled before.
"""

from __future__ import annotations

import hashlib
import os
import tempfile
from pathlib import Path

#: the packages whose sources hold or feed kernels (this one and the drivers beside it)
_PACKAGE = Path(__file__).resolve().parent
_SOURCE_ROOTS = (_PACKAGE, _PACKAGE.parent / "devices")

_chosen: str | None = None


def _writable(folder: Path) -> bool:
    try:
        folder.mkdir(parents=True, exist_ok=True)
        with tempfile.TemporaryFile(dir=folder):
            return True
    except OSError:
        return False


def source_fingerprint(roots: tuple[Path, ...] = _SOURCE_ROOTS) -> str:
    """16 hex digits naming this build of the sources (every ``*.py`` under ``roots``)."""
    h = hashlib.sha1()
    for root in roots:
        if not root.is_dir():
            continue
        for path in sorted(root.rglob("*.py")):
            st = path.stat()
            h.update(f"{path.relative_to(root.parent)}\0{st.st_size}\0{st.st_mtime_ns}\n".encode())
    return h.hexdigest()[:16]


def _base_dirs() -> list[Path]:
    env = os.environ.get("NUMBA_CACHE_DIR")
    if env:
        return [Path(env)]
    xdg = os.environ.get("XDG_CACHE_HOME") or os.path.join(os.path.expanduser("~"), ".cache")
    uid = os.getuid() if hasattr(os, "getuid") else 0
    return [Path(xdg) / "lbg_net" / "numba", Path(tempfile.gettempdir()) / f"lbg_net-numba-{uid}"]


def ensure_cache_dir(module_file: str = __file__) -> str:
    """Where numba caches the kernels: ``<base>/<source fingerprint>``, ``<base>`` being
    ``NUMBA_CACHE_DIR`` if set, else ``$XDG_CACHE_HOME/lbg_net/numba`` (``~/.cache/...``),
    else ``<tmp>/lbg_net-numba-<uid>`` (the first writable one); "" if none is writable
    (numba then compiles without caching). Sets ``numba.config.CACHE_DIR``; call before
    the kernels' ``cache=True`` decorators run. ``module_file`` is kept for the callers'
    signature: every kernel module shares the one folder."""
    global _chosen
    if _chosen is not None:
        return _chosen
    import numba

    fingerprint = source_fingerprint()
    for base in _base_dirs():
        folder = base / fingerprint
        if _writable(folder):
            numba.config.CACHE_DIR = str(folder)
            _chosen = numba.config.CACHE_DIR
            return _chosen
    _chosen = ""
    return _chosen
