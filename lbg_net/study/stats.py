"""Statistics of the user studies: ANOVA and post-hoc pairwise tests (Tables 1, 6, 7).

* :func:`one_way_anova` -- between-subject designs (ch. 3 Table 6, ch. 4 Table 7).
* :func:`rm_anova` -- repeated measures, subjects x modes (ch. 2 Table 1),
  implemented here with numpy and ``scipy.stats.f``; also reports the
  Greenhouse-Geisser epsilon and corrected p.
* :func:`pairwise_paired_t` -- Bonferroni-corrected paired t-tests (ch. 2, 4).
* :func:`pairwise_independent_t` -- Bonferroni-corrected two-sample t-tests.
* :func:`tukey_kramer` -- Tukey-Kramer HSD (``scipy.stats.tukey_hsd``, which
  handles unequal group sizes) (ch. 3).
* :func:`mean_se` -- mean and standard error (ddof = 1).
"""

from __future__ import annotations

import itertools
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from scipy import stats as sps


@dataclass(frozen=True)
class AnovaResult:
    """One F test.

    Attributes
    ----------
    f, p : float
    df_effect, df_error : int
        F(df_effect, df_error).
    ss_effect, ss_error : float
        Sums of squares of the effect (modes) and of the error term.
    n : int
        Subjects (repeated measures) or observations (one-way) used.
    design : str
        ``"one-way"`` or ``"repeated-measures"``.
    ss_subjects : float or None
        Between-subject sum of squares (repeated measures only).
    epsilon_gg, p_gg : float or None
        Greenhouse-Geisser epsilon and corrected p (repeated measures only).
    """

    f: float
    p: float
    df_effect: int
    df_error: int
    ss_effect: float
    ss_error: float
    n: int
    design: str
    ss_subjects: float | None = None
    epsilon_gg: float | None = None
    p_gg: float | None = None

    @property
    def ms_effect(self) -> float:
        return self.ss_effect / self.df_effect

    @property
    def ms_error(self) -> float:
        return self.ss_error / self.df_error

    @property
    def partial_eta_squared(self) -> float:
        total = self.ss_effect + self.ss_error
        return self.ss_effect / total if total > 0 else float("nan")

    def format(self) -> str:
        """E.g. ``F(2,30) = 6.69, p = 0.004``."""
        return f"F({self.df_effect},{self.df_error}) = {self.f:.2f}, p {format_p(self.p)}"


@dataclass(frozen=True)
class PairwiseResult:
    """One post-hoc comparison of modes ``a`` and ``b`` (difference = mean_a - mean_b)."""

    a: str
    b: str
    mean_diff: float
    statistic: float
    p: float
    p_adjusted: float
    significant: bool
    method: str


def format_p(p: float) -> str:
    """'= 0.040' or '< 0.001' (the thesis's style)."""
    if not np.isfinite(p):
        return "= nan"
    return "< 0.001" if p < 0.001 else f"= {p:.3f}"


def mean_se(x: Sequence[float] | np.ndarray) -> tuple[float, float]:
    """Mean and standard error (sample SD / sqrt(n), ddof = 1) of the finite values.

    SE is NaN for fewer than two values; both are NaN for none.
    """
    a = np.asarray(x, dtype=float).reshape(-1)
    a = a[np.isfinite(a)]
    if a.size == 0:
        return float("nan"), float("nan")
    se = float(np.std(a, ddof=1) / np.sqrt(a.size)) if a.size > 1 else float("nan")
    return float(np.mean(a)), se


def _f_and_p(ms_effect: float, ms_error: float, df1: float, df2: float) -> tuple[float, float]:
    if ms_error > 0:
        f = ms_effect / ms_error
        return float(f), float(sps.f.sf(f, df1, df2))
    if ms_effect > 0:  # no error variance at all but a real effect
        return float("inf"), 0.0
    return float("nan"), float("nan")


def _clean_groups(groups: Sequence[Sequence[float]]) -> list[np.ndarray]:
    out = []
    for g in groups:
        a = np.asarray(g, dtype=float).reshape(-1)
        out.append(a[np.isfinite(a)])
    return out


def one_way_anova(groups: Sequence[Sequence[float] | np.ndarray]) -> AnovaResult:
    """Between-subject one-way ANOVA over k groups (non-finite values dropped).

    Same F and p as ``scipy.stats.f_oneway``; also returns the sums of squares.
    """
    gs = _clean_groups(groups)
    if len(gs) < 2 or any(g.size == 0 for g in gs):
        raise ValueError("need at least two non-empty groups")
    allv = np.concatenate(gs)
    n, k = allv.size, len(gs)
    if n <= k:
        raise ValueError(f"need more observations ({n}) than groups ({k})")
    grand = allv.mean()
    ss_between = float(sum(g.size * (g.mean() - grand) ** 2 for g in gs))
    ss_within = float(sum(((g - g.mean()) ** 2).sum() for g in gs))
    df1, df2 = k - 1, n - k
    f, p = _f_and_p(ss_between / df1, ss_within / df2, df1, df2)
    return AnovaResult(f, p, df1, df2, ss_between, ss_within, n, "one-way")


def rm_anova(data: np.ndarray) -> AnovaResult:
    """One-factor repeated-measures ANOVA.

    Parameters
    ----------
    data : array-like, shape (n_subjects, k_modes)
        One value per subject and mode.  Subjects with any non-finite value
        are dropped (listwise deletion); ``n`` in the result says how many remain.

    The total sum of squares splits into modes + subjects + error:
    SS_modes = n sum_j (mean_j - G)^2, SS_subjects = k sum_i (mean_i - G)^2,
    SS_error = SS_total - SS_modes - SS_subjects, F(k-1, (n-1)(k-1)).
    """
    y = np.asarray(data, dtype=float)
    if y.ndim != 2:
        raise ValueError(f"data must be (n_subjects, k_modes) (got shape {y.shape})")
    y = y[np.all(np.isfinite(y), axis=1)]
    n, k = y.shape
    if n < 2 or k < 2:
        raise ValueError(f"need >= 2 complete subjects and >= 2 modes (got {n} x {k})")
    grand = y.mean()
    ss_total = float(((y - grand) ** 2).sum())
    ss_modes = float(n * ((y.mean(axis=0) - grand) ** 2).sum())
    ss_subjects = float(k * ((y.mean(axis=1) - grand) ** 2).sum())
    ss_error = max(ss_total - ss_modes - ss_subjects, 0.0)
    df1, df2 = k - 1, (n - 1) * (k - 1)
    f, p = _f_and_p(ss_modes / df1, ss_error / df2, df1, df2)
    eps = greenhouse_geisser_epsilon(y)
    p_gg = float(sps.f.sf(f, eps * df1, eps * df2)) if np.isfinite(f) and np.isfinite(eps) else p
    return AnovaResult(f, p, df1, df2, ss_modes, ss_error, n, "repeated-measures",
                       ss_subjects=ss_subjects, epsilon_gg=eps, p_gg=p_gg)


def greenhouse_geisser_epsilon(data: np.ndarray) -> float:
    """Greenhouse-Geisser sphericity epsilon in [1/(k-1), 1] of (n, k) complete data.

    From the double-centred covariance S* of the modes:
    eps = trace(S*)^2 / ((k-1) sum S*_ij^2).  1 for k = 2.
    """
    y = np.asarray(data, dtype=float)
    k = y.shape[1]
    if k == 2:
        return 1.0
    cov = np.cov(y, rowvar=False)
    c = np.eye(k) - np.full((k, k), 1.0 / k)
    sc = c @ cov @ c
    denom = (k - 1) * float((sc**2).sum())
    if denom <= 0:
        return float("nan")
    return float(min(max(np.trace(sc) ** 2 / denom, 1.0 / (k - 1)), 1.0))


def _labels(k: int, labels: Sequence[str] | None) -> list[str]:
    if labels is None:
        return [str(i) for i in range(k)]
    if len(labels) != k:
        raise ValueError(f"{len(labels)} labels for {k} modes")
    return [str(x) for x in labels]


def pairwise_paired_t(data: np.ndarray, labels: Sequence[str] | None = None,
                      alpha: float = 0.05) -> list[PairwiseResult]:
    """Bonferroni-corrected paired t-tests between every pair of modes.

    ``data`` is (n_subjects, k_modes); incomplete subjects are dropped.
    p_adjusted = min(1, p * k(k-1)/2).
    """
    y = np.asarray(data, dtype=float)
    y = y[np.all(np.isfinite(y), axis=1)]
    k = y.shape[1]
    names = _labels(k, labels)
    pairs = list(itertools.combinations(range(k), 2))
    out = []
    for i, j in pairs:
        res = sps.ttest_rel(y[:, i], y[:, j])
        p_adj = min(1.0, float(res.pvalue) * len(pairs))
        out.append(PairwiseResult(names[i], names[j], float(np.mean(y[:, i] - y[:, j])),
                                  float(res.statistic), float(res.pvalue), p_adj,
                                  bool(p_adj < alpha), "paired t, Bonferroni"))
    return out


def pairwise_independent_t(groups: Sequence[Sequence[float] | np.ndarray],
                           labels: Sequence[str] | None = None, alpha: float = 0.05,
                           equal_var: bool = True) -> list[PairwiseResult]:
    """Bonferroni-corrected two-sample t-tests between every pair of groups."""
    gs = _clean_groups(groups)
    names = _labels(len(gs), labels)
    pairs = list(itertools.combinations(range(len(gs)), 2))
    out = []
    for i, j in pairs:
        res = sps.ttest_ind(gs[i], gs[j], equal_var=equal_var)
        p_adj = min(1.0, float(res.pvalue) * len(pairs))
        out.append(PairwiseResult(names[i], names[j], float(gs[i].mean() - gs[j].mean()),
                                  float(res.statistic), float(res.pvalue), p_adj,
                                  bool(p_adj < alpha), "two-sample t, Bonferroni"))
    return out


def tukey_kramer(groups: Sequence[Sequence[float] | np.ndarray],
                 labels: Sequence[str] | None = None, alpha: float = 0.05
                 ) -> list[PairwiseResult]:
    """Tukey-Kramer HSD between every pair of groups (``scipy.stats.tukey_hsd``).

    ``p`` and ``p_adjusted`` are both the family-wise adjusted p of the test;
    ``statistic`` is scipy's (the difference of the group means).
    """
    gs = _clean_groups(groups)
    names = _labels(len(gs), labels)
    res = sps.tukey_hsd(*gs)
    out = []
    for i, j in itertools.combinations(range(len(gs)), 2):
        p = float(res.pvalue[i, j])
        out.append(PairwiseResult(names[i], names[j], float(gs[i].mean() - gs[j].mean()),
                                  float(res.statistic[i, j]), p, p, bool(p < alpha),
                                  "Tukey-Kramer"))
    return out
