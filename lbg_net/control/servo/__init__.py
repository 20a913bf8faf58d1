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
* :mod:`.renderers` — Python front ends with the Python renderers' API.

The Python renderers stay the reference: tests check these kernels against them
sample by sample. Everything compiles on first use and is cached (``cache=True``,
next to the module or in ``NUMBA_CACHE_DIR``).
"""

from typing import Literal

#: which servo loop a device service runs: the compiled one (this package) or the
#: Python one (:class:`lbg_net.bus.runtime.RateLoop` calling the Python renderers)
ServoKind = Literal["compiled", "python"]
