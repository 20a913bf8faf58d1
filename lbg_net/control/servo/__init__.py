"""GIL-free servo rendering: the servo-rate part of a haptic device (read the sample,
render the latest impedance command with its fade and limits, write the force) as
numba-compiled code that never takes the Python GIL.

* :mod:`.machine` — LLVM intrinsics: a memory fence, CLOCK_MONOTONIC and an
  absolute-deadline ``clock_nanosleep`` callable from nopython code;
* :mod:`.block` — the single-writer seqlock that commands and samples cross between
  Python and the servo loop through (Python only swaps commands and reads samples);
* :mod:`.kernels` — the command records, their validation (NaN, out of range, stale
  -> zero force and :data:`FAULT_COMMAND`) and the render laws of
  :mod:`lbg_net.control.render` / :mod:`lbg_net.control.stylus_render`;
* :mod:`.loop` — the fixed-rate loop's timing (absolute deadlines, lateness
  statistics) and :class:`.loop.ServoThread`, the thread that runs a compiled loop;
* :mod:`.config` — :class:`.config.ServoConfig` and the service-side helpers (no numba);
* :mod:`.renderers` — Python front ends with the Python renderers' API.

The Python renderers stay the reference: tests check these kernels against them
sample by sample. Everything compiles on first use and is cached (``cache=True``):
in ``<base>/<source fingerprint>`` (:func:`lbg_net.numba_cache.ensure_cache_dir`: ``NUMBA_CACHE_DIR``, else ``$XDG_CACHE_HOME/lbg_net/numba``, else ``<tmp>/lbg_net-numba-<uid>``; a new folder whenever a library source changes, because numba keys a cached function on its own file only) — an installed package in a read-only site-packages still caches, for any user.
"""

from typing import Literal

from lbg_net.numba_cache import ensure_cache_dir as _ensure_cache_dir


def ensure_cache_dir() -> str:
    """Where numba caches the servo kernels (see :func:`lbg_net.numba_cache.ensure_cache_dir`).
    Must run before the kernels' decorators: :mod:`.machine`, which every kernel module
    imports first, calls it. (This package itself does not import numba: a service running
    the Python servo never loads it.)"""
    return _ensure_cache_dir(__file__)

#: which servo loop a device service runs: the compiled one (this package) or the
#: Python one (:class:`lbg_net.bus.runtime.RateLoop` calling the Python renderers)
ServoKind = Literal["compiled", "python"]
