"""The numba cache folder is named by the library sources: a change of any source file
(even one a kernel only inlines from) gives a fresh cache, an unchanged tree the same."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

from lbg_net.numba_cache import source_fingerprint


def _tree(tmp_path: Path) -> tuple[Path, ...]:
    (tmp_path / "pkg" / "sub").mkdir(parents=True)
    (tmp_path / "pkg" / "kernels.py").write_text("def f(): return 1\n")
    (tmp_path / "pkg" / "sub" / "callee.py").write_text("def g(): return 2\n")
    (tmp_path / "drivers").mkdir()
    (tmp_path / "drivers" / "loop.py").write_text("x = 1\n")
    return tmp_path / "pkg", tmp_path / "drivers"


def test_fingerprint_is_stable_and_changes_with_any_source(tmp_path):
    roots = _tree(tmp_path)
    first = source_fingerprint(roots)
    assert source_fingerprint(roots) == first and len(first) == 16
    callee = tmp_path / "pkg" / "sub" / "callee.py"
    stat = callee.stat()
    callee.write_text("def g(): return 3\n")            # same size, new content
    os.utime(callee, ns=(stat.st_atime_ns, stat.st_mtime_ns + 1_000_000))
    second = source_fingerprint(roots)
    assert second != first
    (tmp_path / "drivers" / "new.py").write_text("")
    assert source_fingerprint(roots) not in (first, second)
    (tmp_path / "pkg" / "notes.txt").write_text("not a source")
    assert source_fingerprint(roots) == source_fingerprint(roots)


def test_the_cache_folder_is_the_fingerprint_under_numba_cache_dir(tmp_path):
    code = ("import numba; from lbg_net.numba_cache import ensure_cache_dir, source_fingerprint;"
            "d = ensure_cache_dir(); print(d); print(source_fingerprint()); print(numba.config.CACHE_DIR)")
    out = subprocess.run([sys.executable, "-c", code], env={**os.environ, "NUMBA_CACHE_DIR": str(tmp_path)},
                         capture_output=True, text=True, timeout=120, check=True).stdout.split()
    chosen, fingerprint, configured = out
    assert chosen == configured == str(tmp_path / fingerprint)
    assert (tmp_path / fingerprint).is_dir()
