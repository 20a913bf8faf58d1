"""Where numba caches the compiled kernels (servo loops, skill-model kernels); imports
numba only when called, so nothing that runs without compiled code loads it."""

from __future__ import annotations

import os
import tempfile
from pathlib import Path


def _writable(folder: Path) -> bool:
    try:
        folder.mkdir(parents=True, exist_ok=True)
        with tempfile.TemporaryFile(dir=folder):
            return True
    except OSError:
        return False


def ensure_cache_dir(module_file: str) -> str:
    """Where numba caches the kernels of ``module_file``'s package ("" = next to the
    modules); sets ``numba.config.CACHE_DIR`` when that folder is not writable and the
    environment names no cache dir (numba would otherwise refuse to cache without a
    writable home). Call before the kernels' ``cache=True`` decorators run."""
    import numba

    if os.environ.get("NUMBA_CACHE_DIR") or numba.config.CACHE_DIR:
        return numba.config.CACHE_DIR
    if _writable(Path(module_file).resolve().parent / "__pycache__"):
        return ""
    xdg = os.environ.get("XDG_CACHE_HOME") or os.path.join(os.path.expanduser("~"), ".cache")
    for candidate in (Path(xdg) / "lbg_net" / "numba",
                      Path(tempfile.gettempdir()) / f"lbg_net-numba-{os.getuid() if hasattr(os, 'getuid') else 0}"):
        if _writable(candidate):
            numba.config.CACHE_DIR = str(candidate)
            return numba.config.CACHE_DIR
    return ""
