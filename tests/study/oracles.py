"""Shared fixtures for the statistics cross-checks: designs as numpy arrays and as the
long pandas frames pingouin and statsmodels take."""

from __future__ import annotations

import numpy as np
import pandas as pd

#: relative tolerance of every cross-check against pingouin / statsmodels (docs/statistics.md)
RTOL = 1e-9
#: absolute floor for quantities that can be ~0 (p values, effect sizes)
ATOL = 1e-12


def two_way_design(seed: int, n: int, a: int, b: int, effect_a: float = 0.4,
                   interaction: float = 0.0, scale_b: tuple[float, ...] | None = None) -> np.ndarray:
    """(n, a, b) data: subject offsets, a main effect of A, an optional A x B interaction
    and per-level noise scales of B (unequal variances make sphericity fail)."""
    rng = np.random.default_rng(seed)
    scales = np.asarray(scale_b if scale_b is not None else np.ones(b))
    y = rng.normal(size=(n, a, b)) * scales[None, None, :]
    y += rng.normal(0, 2.0, size=(n, 1, 1))  # subjects differ in overall level
    y += effect_a * np.arange(a)[None, :, None]
    y += interaction * np.outer(np.arange(a), np.arange(b))[None]
    return y


def long_frame(y: np.ndarray, names=("A", "B")) -> pd.DataFrame:
    """(n, a, b) or (n, k) array -> long frame with columns s, <names>, y."""
    if y.ndim == 2:
        y = y[:, :, None]
    rows = [{"s": f"s{i:02d}", names[0]: f"a{j}", names[1]: f"b{k}", "y": float(y[i, j, k])}
            for i in range(y.shape[0]) for j in range(y.shape[1]) for k in range(y.shape[2])]
    return pd.DataFrame(rows)
