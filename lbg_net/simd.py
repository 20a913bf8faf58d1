"""One numpy SIMD dispatch on every x86 host, so a study reproduces bit for bit.

numpy picks its ufunc kernels at import from the CPU's features: on an AVX-512 host
``exp``, ``log``, ``sin``... run AVX-512 (SVML) code whose last bits differ from the
AVX2 code of other hosts. A simulated study amplifies one ulp into another trial end
(measured: the committed ``docs/results/ch2_small`` anova moved from F 2.57 to 2.30 on
an AVX-512 EPYC). Importing :mod:`lbg_net` therefore keeps numpy off its AVX-512
kernels through ``NPY_DISABLE_CPU_FEATURES`` (numpy reads it once, at its import),
unless the caller chose a value: ``NPY_DISABLE_CPU_FEATURES=""`` runs numpy's native
dispatch. Importing numpy before :mod:`lbg_net` also keeps the native dispatch;
:func:`simd_in_use` (recorded in every study manifest) says which one ran. Numba
kernels and OpenBLAS are not affected (OpenBLAS follows ``OPENBLAS_CORETYPE``).
"""

from __future__ import annotations

import os
import sys

#: numpy's AVX-512 dispatch targets (names numpy does not know, or features the CPU
#: lacks, are ignored)
PORTABLE_DISABLE = ("AVX512F AVX512CD AVX512_KNL AVX512_KNM AVX512_SKX AVX512_CLX "
                    "AVX512_CNL AVX512_ICL AVX512_SPR")
ENV = "NPY_DISABLE_CPU_FEATURES"


def pin_portable_simd() -> bool:
    """Set ``NPY_DISABLE_CPU_FEATURES`` to :data:`PORTABLE_DISABLE` unless it is set;
    True when numpy is not imported yet (so the setting takes effect in this process;
    child processes inherit it either way)."""
    os.environ.setdefault(ENV, PORTABLE_DISABLE)
    return "numpy" not in sys.modules


def simd_in_use() -> list[str]:
    """The dispatchable SIMD features numpy uses in this process (e.g. up to ``AVX2``
    under the portable pin, ``AVX512_*`` too under the native dispatch)."""
    from numpy._core._multiarray_umath import __cpu_dispatch__, __cpu_features__

    return [name for name in __cpu_dispatch__ if __cpu_features__.get(name)]
