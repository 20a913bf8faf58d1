"""The choice between a model's compiled step and its NumPy reference step.

:class:`~lbg_net.models.streaming.StreamingScorer` and :class:`~lbg_net.models.hmm_gmr.HMMGMR`
take ``backend="numba"`` (default: :mod:`lbg_net.models.kernels`) or ``"numpy"``. Both
backends keep the same per-stream state, so it may be switched between steps. This
module does not import numba: a NumPy-only user never loads it.
"""

from __future__ import annotations

BACKENDS = ("numba", "numpy")


class Backend:
    """``backend`` attribute of a class whose ``_compiled_args()`` returns (kernel, constants):
    setting "numba" imports the kernels (compiles them, or loads them from the cache) and
    stores that pair in ``_kernel``; "numpy" sets ``_kernel`` to None."""

    @property
    def backend(self) -> str:
        """``"numba"`` or ``"numpy"``; settable, also between steps."""
        return self._backend

    @backend.setter
    def backend(self, backend: str) -> None:
        if backend not in BACKENDS:
            raise ValueError(f"backend must be one of {BACKENDS}, got {backend!r}")
        self._kernel = self._compiled_args() if backend == "numba" else None
        self._backend = backend

    def _compiled_args(self):
        raise NotImplementedError
