"""Moving-average smoothing of gains (ch. 2.3.4 and 3.3.2: 3 points; ch. 4.2.3: 5 points).

The thesis smooths "previous stiffness gain data" with an n-point moving
average; this is the causal version: the output after a push is the mean of
the last ``window`` accepted samples.  During warm-up (fewer than ``window``
samples) it is the mean of what has been seen so far, so the gain does not
start from an artificial zero.

Non-finite samples are rejected (counted in ``rejected``) and leave the state
unchanged: the filter output is never NaN.  Before any valid sample the output
is ``initial`` (default 0.0: no guidance).
"""

from __future__ import annotations

import math
from collections import deque

import numpy as np

from lbg_net.errors import ConfigError

WINDOW_CH2 = 3
WINDOW_CH3 = 3
WINDOW_CH4 = 5


class MovingAverage:
    """Streaming n-point moving average of scalars or fixed-shape arrays.

    Parameters
    ----------
    window : int, >= 1
    initial : float
        Output before the first valid sample.
    """

    def __init__(self, window: int = WINDOW_CH2, initial: float = 0.0):
        if isinstance(window, bool) or not isinstance(window, (int, np.integer)) or window < 1:
            raise ConfigError(f"must be an integer >= 1 (got {window!r})", key="window")
        self.window = int(window)
        self.initial = float(initial)
        self._buf: deque[float | np.ndarray] = deque(maxlen=self.window)
        self.rejected = 0

    def push(self, x: float | np.ndarray) -> float | np.ndarray:
        """Add one sample and return the smoothed value (float for scalars)."""
        arr = np.asarray(x, dtype=float)
        if np.all(np.isfinite(arr)):
            if self._buf and np.shape(self._buf[0]) != arr.shape:
                raise ValueError(
                    f"sample shape {arr.shape} != filter shape {np.shape(self._buf[0])}")
            # Scalars stay Python floats: the 50 Hz gain path then avoids numpy overhead.
            self._buf.append(float(arr) if arr.ndim == 0 else arr.copy())
        else:
            self.rejected += 1
        return self.value

    @property
    def value(self) -> float | np.ndarray:
        """Current smoothed value without pushing."""
        if not self._buf:
            return self.initial
        # Recompute from the (short) buffer rather than keep a running sum: no drift.
        if isinstance(self._buf[0], float):
            return math.fsum(self._buf) / len(self._buf)
        return np.mean(np.stack(self._buf), axis=0)

    @property
    def count(self) -> int:
        """Number of samples currently averaged (<= window)."""
        return len(self._buf)

    def reset(self) -> None:
        self._buf.clear()
        self.rejected = 0


def moving_average(x: np.ndarray, window: int) -> np.ndarray:
    """Offline causal moving average, the batch equivalent of pushing every sample.

    Parameters
    ----------
    x : array-like, shape (N,) or (N, D), finite
    window : int >= 1

    Returns
    -------
    ndarray, same shape as ``x``: ``y[i] = mean(x[max(0, i-window+1) : i+1])``.
    """
    if window < 1:
        raise ConfigError(f"must be >= 1 (got {window})", key="window")
    a = np.asarray(x, dtype=float)
    csum = np.cumsum(a, axis=0)
    out = csum.copy()
    out[window:] = csum[window:] - csum[:-window]
    counts = np.minimum(np.arange(1, a.shape[0] + 1), window).astype(float)
    return out / counts.reshape((-1,) + (1,) * (a.ndim - 1))
