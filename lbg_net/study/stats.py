"""Statistics of the user studies: ANOVAs, sphericity and post-hoc tests (thesis Tables 1-4, 6, 7).

numpy and ``scipy.stats`` only; formulas, assumptions and the cross-check
tolerances against pingouin and statsmodels are in docs/statistics.md.

* :func:`one_way_anova` -- between-subject designs (ch. 3 Table 6).
* :func:`rm_anova` -- one within-subject factor, subjects x modes (ch. 2 Tables 1, 2;
  ch. 4 Table 7), with Greenhouse-Geisser and Huynh-Feldt corrected p and Mauchly's test.
* :func:`rm_anova_two_way` -- two within-subject factors, e.g. guidance mode x task
  complexity (ch. 2 Table 3), each effect with its own error term, epsilons and Mauchly test.
* :func:`simple_effects` -- the effect of one factor at each level of the other
  (ch. 2 Table 4: TC at each HG mode, F(1, n-1)), Holm- or Bonferroni-adjusted.
* :func:`mauchly_test`, :func:`greenhouse_geisser_epsilon`, :func:`huynh_feldt_epsilon`.
* :func:`pairwise_paired_t`, :func:`pairwise_independent_t` -- Bonferroni or Holm.
* :func:`tukey_hsd` -- Tukey HSD, Tukey-Kramer for unequal group sizes (ch. 3);
  :func:`tukey_kramer` is the older name (non-finite values dropped).
* :func:`holm`, :func:`bonferroni` -- family-wise p adjustments.
* :func:`within_cells` -- long-format (subject, level, level, value) -> (n, a, b) array,
  rejecting unbalanced designs with the subject and the missing cell named.
* :func:`mean_se` -- mean and standard error (ddof = 1).

Bad input to the strict functions (two-way, simple effects, Tukey, Mauchly, the
adjustments) raises ``ValueError`` naming the factor, level or subject.  The older
one-factor functions keep listwise deletion of non-finite values.
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Hashable, Sequence
from dataclasses import dataclass, field

import numpy as np
from scipy import stats as sps

#: fewest subjects a repeated-measures ANOVA can run with (error df (n-1)(k-1) >= 1)
MIN_SUBJECTS_REPEATED = 2

CORRECTIONS = ("bonferroni", "holm")


@dataclass(frozen=True)
class SphericityResult:
    """Mauchly's test of sphericity of one within-subject effect.

    ``w`` in (0, 1] (1 = spherical), ``chi2`` on ``df`` degrees of freedom, ``p``
    with R's second-order correction (``mauchly.test``).  An effect with one
    degree of freedom is spherical by definition: w = 1, chi2 = 0, df = 0, p = 1.
    """

    w: float
    chi2: float
    df: int
    p: float

    def spherical(self, alpha: float = 0.05) -> bool:
        return bool(self.p > alpha)


@dataclass(frozen=True)
class AnovaResult:
    """One F test.

    Attributes
    ----------
    f, p : float
    df_effect, df_error : int
        F(df_effect, df_error).
    ss_effect, ss_error : float
        Sums of squares of the effect and of its error term.
    n : int
        Subjects (repeated measures) or observations (one-way) used.
    design : str
        ``"one-way"`` or ``"repeated-measures"``.
    ss_subjects : float or None
        Between-subject sum of squares (repeated measures only).
    epsilon_gg, p_gg : float or None
        Greenhouse-Geisser epsilon and corrected p (repeated measures only).
    effect : str
        Name of the effect (``"mode"``, ``"task"``, ``"mode x task"``); may be empty.
    epsilon_hf, p_hf : float or None
        Huynh-Feldt epsilon (capped at 1) and corrected p; NaN where the estimator
        is undefined (n - 1 <= df_effect * epsilon_gg).
    mauchly : SphericityResult or None
        None when the contrast covariance is singular (fewer than df_effect + 1 subjects).
    generalized_eta_squared : float or None
        Bakeman's (2005) generalised eta squared (repeated measures only).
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
    effect: str = ""
    epsilon_hf: float | None = None
    p_hf: float | None = None
    mauchly: SphericityResult | None = None
    generalized_eta_squared: float | None = None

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
    """One post-hoc comparison of ``a`` and ``b`` (difference = mean_a - mean_b).

    ``statistic`` is t for the t-tests and the studentized range q for Tukey;
    ``ci_low``/``ci_high`` the simultaneous confidence interval of the difference
    (Tukey only, NaN otherwise).
    """

    a: str
    b: str
    mean_diff: float
    statistic: float
    p: float
    p_adjusted: float
    significant: bool
    method: str
    ci_low: float = float("nan")
    ci_high: float = float("nan")


@dataclass(frozen=True)
class TwoWayAnovaResult:
    """Two within-subject factors: the main effects of A and B and the A x B interaction.

    ``cells`` is the (n, a, b) data the test ran on.
    """

    factors: tuple[str, str]
    levels: tuple[tuple[str, ...], tuple[str, ...]]
    n: int
    effects: tuple[AnovaResult, AnovaResult, AnovaResult]
    cells: np.ndarray = field(repr=False, compare=False)

    @property
    def a(self) -> AnovaResult:
        return self.effects[0]

    @property
    def b(self) -> AnovaResult:
        return self.effects[1]

    @property
    def interaction(self) -> AnovaResult:
        return self.effects[2]


@dataclass(frozen=True)
class SimpleEffect:
    """The effect of ``factor`` at one ``level`` of the other factor (``at``)."""

    factor: str
    at: str
    level: str
    anova: AnovaResult
    p_adjusted: float
    correction: str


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


# --------------------------------------------------------------------------- p adjustments


def _check_pvalues(p: Sequence[float] | np.ndarray) -> np.ndarray:
    a = np.asarray(p, dtype=float).reshape(-1)
    for i, v in enumerate(a):
        if not (0.0 <= v <= 1.0):  # also catches NaN
            raise ValueError(f"p value {i} is {float(v)!r}; p values must be in [0, 1]")
    return a


def bonferroni(p: Sequence[float] | np.ndarray) -> np.ndarray:
    """Bonferroni-adjusted p: min(1, m p)."""
    a = _check_pvalues(p)
    return np.minimum(1.0, a * a.size)


def holm(p: Sequence[float] | np.ndarray) -> np.ndarray:
    """Holm (1979) step-down adjusted p, in the input order.

    Sorted ascending p_(1..m): adj_(i) = max_{j <= i} min(1, (m - j + 1) p_(j)).
    Uniformly more powerful than Bonferroni with the same family-wise error control.
    """
    a = _check_pvalues(p)
    m = a.size
    order = np.argsort(a, kind="stable")
    stepped = np.minimum(1.0, np.maximum.accumulate((m - np.arange(m)) * a[order]))
    out = np.empty(m)
    out[order] = stepped
    return out


def _check_correction(correction: str) -> None:
    if correction not in CORRECTIONS:
        raise ValueError(f"unknown correction {correction!r} (known: {', '.join(CORRECTIONS)})")


def adjust(p: Sequence[float] | np.ndarray, correction: str) -> np.ndarray:
    """``holm`` or ``bonferroni``."""
    _check_correction(correction)
    return holm(p) if correction == "holm" else bonferroni(p)


# --------------------------------------------------------------------------- one-way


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


# --------------------------------------------------------------------------- sphericity


def orthonormal_contrasts(k: int) -> np.ndarray:
    """(k, k-1) normalised Helmert contrasts: orthonormal columns, each orthogonal to 1."""
    c = np.zeros((k, k - 1))
    for j in range(1, k):
        c[:j, j - 1] = 1.0
        c[j, j - 1] = -float(j)
        c[:, j - 1] /= math.sqrt(j * (j + 1))
    return c


def _contrast_covariance(y: np.ndarray, contrasts: np.ndarray) -> np.ndarray:
    """Sample covariance (ddof = 1) of the subjects' contrast scores y @ C."""
    scores = y @ contrasts
    return np.atleast_2d(np.cov(scores, rowvar=False))


def _gg_from_cov(m: np.ndarray) -> float:
    d = m.shape[0]
    if d == 1:
        return 1.0
    denom = d * float(np.trace(m @ m))
    if denom <= 0:
        return float("nan")
    # tr(M)^2 / (d tr(M^2)) lies in [1/d, 1]; clip the rounding
    return float(min(max(float(np.trace(m)) ** 2 / denom, 1.0 / d), 1.0))


def _hf_from_gg(gg: float, n: int, d: int) -> float:
    """Huynh-Feldt (1976): (n d eps - 2) / (d (n - 1 - d eps)), capped at 1."""
    if d == 1:
        return 1.0
    den = d * (n - 1 - d * gg)
    if not np.isfinite(gg) or den <= 0:
        return float("nan")
    return float(min((n * d * gg - 2.0) / den, 1.0))


def _mauchly_from_cov(m: np.ndarray, n: int, n_conditions: int) -> SphericityResult | None:
    """Mauchly's W from the contrast covariance; None when it is singular by design (n <= d)."""
    d = m.shape[0]
    if d == 1:
        return SphericityResult(1.0, 0.0, 0, 1.0)
    if n - 1 < d:
        return None
    df_resid = n - 1
    sign, logdet = np.linalg.slogdet(m)
    trace = float(np.trace(m))
    log_w = logdet - d * math.log(trace / d) if sign > 0 and trace > 0 else -math.inf
    rho = 1.0 - (2 * d**2 + d + 2) / (6.0 * d * df_resid)
    chi2 = -df_resid * rho * log_w
    df = d * (d + 1) // 2 - 1
    # second-order term as in R's mauchly.test (which puts the number of conditions in 3 p)
    w2 = ((d + 2) * (d - 1) * (d - 2) * (2 * d**3 + 6 * d**2 + 3 * n_conditions + 2)
          / (288.0 * (df_resid * d * rho) ** 2))
    p1, p2 = sps.chi2.sf(chi2, df), sps.chi2.sf(chi2, df + 4)
    p = float(min(max(p1 + w2 * (p2 - p1), 0.0), 1.0))
    return SphericityResult(float(math.exp(log_w)), float(chi2), int(df), p)


def greenhouse_geisser_epsilon(data: np.ndarray) -> float:
    """Greenhouse-Geisser sphericity epsilon in [1/(k-1), 1] of (n, k) complete data.

    From the double-centred covariance S* of the modes:
    eps = trace(S*)^2 / ((k-1) sum S*_ij^2).  1 for k = 2.
    """
    y = np.asarray(data, dtype=float)
    k = y.shape[1]
    if k == 2:
        return 1.0
    return _gg_from_cov(_contrast_covariance(y, orthonormal_contrasts(k)))


def huynh_feldt_epsilon(data: np.ndarray) -> float:
    """Huynh-Feldt epsilon of (n, k) complete data (capped at 1; NaN when undefined)."""
    y = np.asarray(data, dtype=float)
    return _hf_from_gg(greenhouse_geisser_epsilon(y), y.shape[0], y.shape[1] - 1)


def mauchly_test(data: np.ndarray, factor: str = "mode") -> SphericityResult:
    """Mauchly's test of sphericity of one within-subject factor, (n_subjects, k_levels) data.

    Needs complete data and at least k subjects (else the contrast covariance is
    singular and W is 0 by construction): ``ValueError`` naming ``factor`` otherwise.
    """
    y = _strict_matrix(data, factor)
    n, k = y.shape
    res = _mauchly_from_cov(_contrast_covariance(y, orthonormal_contrasts(k)), n, k)
    if res is None:
        raise ValueError(f"Mauchly's test of factor {factor!r} ({k} levels) needs at least {k} "
                         f"subjects (got {n})")
    return res


def _strict_matrix(data: np.ndarray, factor: str) -> np.ndarray:
    y = np.asarray(data, dtype=float)
    if y.ndim != 2:
        raise ValueError(f"data must be (n_subjects, k_levels of {factor!r}) (got shape {y.shape})")
    bad = np.argwhere(~np.isfinite(y))
    if bad.size:
        i, j = bad[0]
        raise ValueError(f"subject {i}, {factor} level {j}: value is {float(y[i, j])!r} (need finite data)")
    if y.shape[1] < 2:
        raise ValueError(f"factor {factor!r} has {y.shape[1]} level(s); need >= 2")
    if y.shape[0] < MIN_SUBJECTS_REPEATED:
        raise ValueError(f"factor {factor!r}: need >= {MIN_SUBJECTS_REPEATED} subjects "
                         f"(got {y.shape[0]})")
    return y


# --------------------------------------------------------------------------- repeated measures


def _within_effect(ss: float, ss_err: float, df1: int, df2: int, n: int, cov: np.ndarray,
                   n_conditions: int, effect: str, ss_subjects: float,
                   ss_all_errors: float) -> AnovaResult:
    """F test of one within-subject effect with its sphericity corrections."""
    f, p = _f_and_p(ss / df1, ss_err / df2, df1, df2)
    gg = _gg_from_cov(cov)
    hf = _hf_from_gg(gg, n, df1)

    def corrected(eps: float) -> float:
        if not np.isfinite(f):  # inf (no error variance) stays p = 0, nan stays nan
            return p
        return float(sps.f.sf(f, eps * df1, eps * df2)) if np.isfinite(eps) else float("nan")

    total = ss + ss_all_errors
    return AnovaResult(f, p, df1, df2, ss, ss_err, n, "repeated-measures", ss_subjects=ss_subjects,
                       epsilon_gg=gg, p_gg=corrected(gg), effect=effect, epsilon_hf=hf,
                       p_hf=corrected(hf), mauchly=_mauchly_from_cov(cov, n, n_conditions),
                       generalized_eta_squared=ss / total if total > 0 else float("nan"))


def rm_anova(data: np.ndarray, factor: str = "") -> AnovaResult:
    """One-factor repeated-measures ANOVA.

    Parameters
    ----------
    data : array-like, shape (n_subjects, k_modes)
        One value per subject and mode.  Subjects with any non-finite value
        are dropped (listwise deletion); ``n`` in the result says how many remain.
    factor : str
        Name of the factor (kept in ``effect``).

    The total sum of squares splits into modes + subjects + error:
    SS_modes = n sum_j (mean_j - G)^2, SS_subjects = k sum_i (mean_i - G)^2,
    SS_error = SS_total - SS_modes - SS_subjects, F(k-1, (n-1)(k-1)).
    """
    y = np.asarray(data, dtype=float)
    if y.ndim != 2:
        raise ValueError(f"data must be (n_subjects, k_modes) (got shape {y.shape})")
    y = y[np.all(np.isfinite(y), axis=1)]
    n, k = y.shape
    if n < MIN_SUBJECTS_REPEATED or k < 2:
        raise ValueError(f"need >= 2 complete subjects and >= 2 modes (got {n} x {k})")
    grand = y.mean()
    ss_total = float(((y - grand) ** 2).sum())
    ss_modes = float(n * ((y.mean(axis=0) - grand) ** 2).sum())
    ss_subjects = float(k * ((y.mean(axis=1) - grand) ** 2).sum())
    ss_error = max(ss_total - ss_modes - ss_subjects, 0.0)
    cov = _contrast_covariance(y, orthonormal_contrasts(k))
    return _within_effect(ss_modes, ss_error, k - 1, (n - 1) * (k - 1), n, cov, k, factor,
                          ss_subjects, ss_subjects + ss_error)


def _check_cells(y: np.ndarray, factors: tuple[str, str],
                 levels: tuple[tuple[str, ...], tuple[str, ...]]) -> None:
    if y.ndim != 3:
        raise ValueError(f"data must be (n_subjects, levels of {factors[0]!r}, levels of "
                         f"{factors[1]!r}) (got shape {y.shape})")
    for axis, (name, lv) in enumerate(zip(factors, levels)):
        if len(lv) != y.shape[axis + 1]:
            raise ValueError(f"factor {name!r}: {len(lv)} level names for {y.shape[axis + 1]} levels")
        if len(lv) < 2:
            raise ValueError(f"factor {name!r} has {len(lv)} level(s) ({', '.join(lv)}); a "
                             f"within-subject factor needs >= 2")
    bad = np.argwhere(~np.isfinite(y))
    if bad.size:
        i, j, k = bad[0]
        raise ValueError(f"subject {i}, {factors[0]}={levels[0][j]}, {factors[1]}={levels[1][k]}: "
                         f"value is {float(y[i, j, k])!r} (need one finite value per subject and cell)")
    if y.shape[0] < MIN_SUBJECTS_REPEATED:
        raise ValueError(f"a {factors[0]} x {factors[1]} repeated-measures ANOVA needs >= "
                         f"{MIN_SUBJECTS_REPEATED} subjects (got {y.shape[0]})")


def _level_names(names: Sequence[Hashable] | None, count: int) -> tuple[str, ...]:
    return tuple(str(x) for x in names) if names is not None else tuple(str(i) for i in range(count))


def rm_anova_two_way(data: np.ndarray, factors: tuple[str, str] = ("A", "B"),
                     levels: tuple[Sequence[str] | None, Sequence[str] | None] = (None, None)
                     ) -> TwoWayAnovaResult:
    """Two-way repeated-measures ANOVA, both factors within subject.

    Parameters
    ----------
    data : array-like, shape (n_subjects, a_levels, b_levels)
        One finite value per subject and cell (average repeated trials first;
        :func:`within_cells` builds this from long data).
    factors : names of A and B, e.g. ``("mode", "task")``.
    levels : level names of A and B (default 0, 1, ...).

    Each effect is tested against its own subject interaction:
    A against A x S, F(a-1, (a-1)(n-1)); B against B x S; A x B against A x B x S,
    F((a-1)(b-1), (a-1)(b-1)(n-1)).  Epsilons and Mauchly's test come from the
    covariance of each effect's orthonormal contrasts (for A x B the Kronecker
    product of A's and B's), as in R, SPSS and pingouin.
    """
    y = np.asarray(data, dtype=float)
    names = (str(factors[0]), str(factors[1]))
    lv = (_level_names(levels[0], y.shape[1] if y.ndim == 3 else 0),
          _level_names(levels[1], y.shape[2] if y.ndim == 3 else 0))
    _check_cells(y, names, lv)
    n, a, b = y.shape
    g = y.mean()
    m_s = y.mean(axis=(1, 2))
    m_a, m_b = y.mean(axis=(0, 2)), y.mean(axis=(0, 1))
    m_as, m_bs, m_ab = y.mean(axis=2), y.mean(axis=1), y.mean(axis=0)
    ss_s = float(a * b * ((m_s - g) ** 2).sum())
    ss_a = float(n * b * ((m_a - g) ** 2).sum())
    ss_b = float(n * a * ((m_b - g) ** 2).sum())
    ss_ab = float(n * ((m_ab - m_a[:, None] - m_b[None, :] + g) ** 2).sum())
    ss_as = float(b * ((m_as - m_s[:, None] - m_a[None, :] + g) ** 2).sum())
    ss_bs = float(a * ((m_bs - m_s[:, None] - m_b[None, :] + g) ** 2).sum())
    resid = (y - m_as[:, :, None] - m_bs[:, None, :] - m_ab[None] + m_s[:, None, None]
             + m_a[None, :, None] + m_b[None, None, :] - g)
    ss_abs = float((resid**2).sum())
    ss_errors = ss_s + ss_as + ss_bs + ss_abs
    ca, cb = orthonormal_contrasts(a), orthonormal_contrasts(b)
    flat = y.reshape(n, a * b)  # column index j * b + k
    covs = (_contrast_covariance(m_as, ca), _contrast_covariance(m_bs, cb),
            _contrast_covariance(flat, np.kron(ca, cb)))
    specs = ((ss_a, ss_as, a - 1, names[0]), (ss_b, ss_bs, b - 1, names[1]),
             (ss_ab, ss_abs, (a - 1) * (b - 1), f"{names[0]} x {names[1]}"))
    effects = tuple(
        # Mauchly's chi-square uses the a*b conditions for every effect (R's mauchly.test, afex)
        _within_effect(ss, err, df1, df1 * (n - 1), n, cov, a * b, label, ss_s, ss_errors)
        for (ss, err, df1, label), cov in zip(specs, covs)
    )
    return TwoWayAnovaResult(names, lv, n, effects, y.copy())


def simple_effects(data: np.ndarray, factors: tuple[str, str] = ("A", "B"),
                   levels: tuple[Sequence[str] | None, Sequence[str] | None] = (None, None),
                   of: int = 1, correction: str = "holm") -> tuple[SimpleEffect, ...]:
    """The effect of factor ``of`` (0 = A, 1 = B) at each level of the other factor.

    One one-way repeated-measures ANOVA per level, F(k-1, (n-1)(k-1)) (F(1, n-1) =
    paired t^2 for two levels, as in ch. 2 Table 4), p adjusted over the levels
    with ``correction`` (holm or bonferroni).  Same input checks as
    :func:`rm_anova_two_way`.
    """
    if of not in (0, 1):
        raise ValueError(f"of must be 0 ({factors[0]!r}) or 1 ({factors[1]!r}), got {of!r}")
    res = rm_anova_two_way(data, factors, levels)
    other = 1 - of
    y = res.cells if of == 1 else res.cells.transpose(0, 2, 1)
    tests = [rm_anova(y[:, j, :], factor=res.factors[of]) for j in range(y.shape[1])]
    p = np.array([t.p for t in tests])
    padj = adjust(p, correction) if np.all(np.isfinite(p)) else np.full(p.size, np.nan)
    return tuple(SimpleEffect(res.factors[of], res.factors[other], res.levels[other][j], t,
                              float(padj[j]), correction) for j, t in enumerate(tests))


def within_cells(subjects: Sequence[Hashable], a: Sequence[Hashable], b: Sequence[Hashable],
                 values: Sequence[float], factors: tuple[str, str] = ("A", "B"),
                 levels: tuple[Sequence[str] | None, Sequence[str] | None] = (None, None)
                 ) -> tuple[tuple[str, ...], tuple[tuple[str, ...], tuple[str, ...]], np.ndarray]:
    """Long format -> (subject names, (levels of A, levels of B), (n, a, b) array).

    Exactly one finite value per subject and cell is required; a missing or
    duplicated cell, a non-finite value or a level outside ``levels`` raises
    ``ValueError`` naming the subject, factor and level.  Level order is
    ``levels`` or first appearance.
    """
    cols = [list(subjects), list(a), list(b), list(values)]
    if len({len(c) for c in cols}) != 1:
        raise ValueError(f"subjects, {factors[0]}, {factors[1]} and values differ in length: "
                         f"{[len(c) for c in cols]}")
    subj = tuple(dict.fromkeys(str(s) for s in cols[0]))
    lv = tuple(tuple(str(x) for x in given) if given is not None else
               tuple(dict.fromkeys(str(x) for x in col)) for given, col in zip(levels, cols[1:3]))
    index = [{s: i for i, s in enumerate(subj)}] + [{x: i for i, x in enumerate(t)} for t in lv]
    y = np.full((len(subj), len(lv[0]), len(lv[1])), np.nan)
    seen = np.zeros(y.shape, dtype=bool)
    for s, x, z, v in zip(*cols):
        s, x, z = str(s), str(x), str(z)
        for name, level, known in ((factors[0], x, index[1]), (factors[1], z, index[2])):
            if level not in known:
                raise ValueError(f"subject {s!r}: unknown {name} level {level!r} "
                                 f"(levels: {', '.join(known)})")
        cell = (index[0][s], index[1][x], index[2][z])
        where = f"subject {s!r}, {factors[0]}={x}, {factors[1]}={z}"
        if seen[cell]:
            raise ValueError(f"{where}: more than one value (average repeated trials first)")
        fv = float(v)
        if not math.isfinite(fv):
            raise ValueError(f"{where}: value is {fv!r} (need finite data)")
        seen[cell], y[cell] = True, fv
    missing = np.argwhere(~seen)
    if missing.size:
        i, j, k = missing[0]
        raise ValueError(f"unbalanced within-subject design: subject {subj[i]!r} has no value for "
                         f"{factors[0]}={lv[0][j]}, {factors[1]}={lv[1][k]} "
                         f"({len(missing)} missing cell(s) in all)")
    return subj, (lv[0], lv[1]), y


# --------------------------------------------------------------------------- pairwise tests


def _labels(k: int, labels: Sequence[str] | None) -> list[str]:
    if labels is None:
        return [str(i) for i in range(k)]
    if len(labels) != k:
        raise ValueError(f"{len(labels)} labels for {k} modes")
    return [str(x) for x in labels]


def _method(test: str, correction: str) -> str:
    _check_correction(correction)
    return f"{test}, {correction.capitalize()}"


def _adjusted_pairs(names: list[str], pairs: list[tuple[int, int]], diffs: list[float],
                    results: list, correction: str, alpha: float, method: str) -> list[PairwiseResult]:
    p = np.array([float(r.pvalue) for r in results])
    finite = np.isfinite(p)
    padj = np.full(p.size, np.nan)
    if finite.any():  # a constant pair has no p; adjust over the testable ones
        padj[finite] = adjust(p[finite], correction)
    return [PairwiseResult(names[i], names[j], d, float(r.statistic), float(pv), float(pa),
                           bool(pa < alpha), method)
            for (i, j), d, r, pv, pa in zip(pairs, diffs, results, p, padj)]


def pairwise_paired_t(data: np.ndarray, labels: Sequence[str] | None = None,
                      alpha: float = 0.05, correction: str = "bonferroni") -> list[PairwiseResult]:
    """Paired t-tests between every pair of modes, Bonferroni- or Holm-adjusted.

    ``data`` is (n_subjects, k_modes); incomplete subjects are dropped.
    Bonferroni: p_adjusted = min(1, p * k(k-1)/2); Holm: :func:`holm`.
    """
    method = _method("paired t", correction)
    y = np.asarray(data, dtype=float)
    y = y[np.all(np.isfinite(y), axis=1)]
    k = y.shape[1]
    names = _labels(k, labels)
    pairs = list(itertools.combinations(range(k), 2))
    results = [sps.ttest_rel(y[:, i], y[:, j]) for i, j in pairs]
    diffs = [float(np.mean(y[:, i] - y[:, j])) for i, j in pairs]
    return _adjusted_pairs(names, pairs, diffs, results, correction, alpha, method)


def pairwise_independent_t(groups: Sequence[Sequence[float] | np.ndarray],
                           labels: Sequence[str] | None = None, alpha: float = 0.05,
                           equal_var: bool = True, correction: str = "bonferroni"
                           ) -> list[PairwiseResult]:
    """Two-sample t-tests between every pair of groups, Bonferroni- or Holm-adjusted."""
    method = _method("two-sample t", correction)
    gs = _clean_groups(groups)
    names = _labels(len(gs), labels)
    pairs = list(itertools.combinations(range(len(gs)), 2))
    results = [sps.ttest_ind(gs[i], gs[j], equal_var=equal_var) for i, j in pairs]
    diffs = [float(gs[i].mean() - gs[j].mean()) for i, j in pairs]
    return _adjusted_pairs(names, pairs, diffs, results, correction, alpha, method)


def tukey_hsd(groups: Sequence[Sequence[float] | np.ndarray],
              labels: Sequence[str] | None = None, alpha: float = 0.05,
              method: str | None = None) -> list[PairwiseResult]:
    """Tukey's HSD between every pair of independent groups; Tukey-Kramer for unequal sizes.

    With MS_W the pooled within-group variance on df = N - k:
    SE_ij = sqrt(MS_W / 2 (1/n_i + 1/n_j)), q = |mean_i - mean_j| / SE_ij,
    p = P(Q_{k, df} > q) (``scipy.stats.studentized_range``), and the simultaneous
    (1 - alpha) interval diff +- q_crit SE_ij.  ``p`` and ``p_adjusted`` are both
    the family-wise p.  Every group needs finite values; ``ValueError`` names the
    group otherwise.
    """
    names = _labels(len(groups), labels)
    gs = []
    for name, g in zip(names, groups):
        a = np.asarray(g, dtype=float).reshape(-1)
        if a.size == 0:
            raise ValueError(f"group {name!r} is empty")
        if not np.all(np.isfinite(a)):
            raise ValueError(f"group {name!r} has a non-finite value ({float(a[~np.isfinite(a)][0])!r})")
        gs.append(a)
    k = len(gs)
    if k < 2:
        raise ValueError(f"Tukey's HSD needs >= 2 groups (got {k})")
    sizes = np.array([g.size for g in gs])
    df = int(sizes.sum() - k)
    if df < 1:
        raise ValueError(f"Tukey's HSD needs more observations ({sizes.sum()}) than groups ({k})")
    ms_w = float(sum(((g - g.mean()) ** 2).sum() for g in gs)) / df
    label = method or ("Tukey HSD" if np.all(sizes == sizes[0]) else "Tukey-Kramer")
    q_crit = float(sps.studentized_range.ppf(1.0 - alpha, k, df))
    out = []
    for i, j in itertools.combinations(range(k), 2):
        diff = float(gs[i].mean() - gs[j].mean())
        se = math.sqrt(ms_w / 2.0 * (1.0 / sizes[i] + 1.0 / sizes[j]))
        if se > 0:
            q = abs(diff) / se
            p = float(min(sps.studentized_range.sf(q, k, df), 1.0))
        else:
            q, p = (math.inf, 0.0) if diff != 0 else (math.nan, math.nan)
        out.append(PairwiseResult(names[i], names[j], diff, q, p, p, bool(p < alpha), label,
                                  diff - q_crit * se, diff + q_crit * se))
    return out


def tukey_kramer(groups: Sequence[Sequence[float] | np.ndarray],
                 labels: Sequence[str] | None = None, alpha: float = 0.05
                 ) -> list[PairwiseResult]:
    """:func:`tukey_hsd` after dropping non-finite values, labelled ``Tukey-Kramer``."""
    return tukey_hsd(_clean_groups(groups), labels, alpha, method="Tukey-Kramer")
