"""The thesis's pretest recipe for the lower end of a similarity range (eq. 10, 17; ch. 4).

The thesis chose GS_min (ch. 2), MS_min (ch. 3) and the ch. 4 range "based on the
results of a pretest user study ... to minimize [gesture / motion] recognition error
rate". Here the pretest is a cohort of simulated people of both skill levels with
their own ids and seeds (each chapter asserts it is disjoint from every study arm
and every training set), run unguided through the same scoring pipeline as the study.

**Window recognition error.** Every pretest window (the inference window, n = 5
samples at 50 Hz) carries the skill level of the person who performed it: expert
or novice (resident in ch. 3), known to the experimenter before the study (the
pretest cohort was recruited by skill); no model and no law reads it at run time.
A threshold t calls a window *novice* when its similarity S < t and *expert*
otherwise. The error at t is the balanced error rate

    E(t) = ½ · [ #{expert windows with S < t} / N_expert
               + #{novice windows with S ≥ t} / N_novice ],

the mean of the two per-class error rates. Balanced, not pooled, because the two
classes give different numbers of windows (a novice is slower, so yields more
windows; cohorts differ in size): the pooled rate would move the threshold towards
the larger class, while the balanced rate is the Bayes error with equal priors and
does not depend on how many windows each group happened to give.

**The threshold.** Candidates are every midpoint between consecutive distinct
pooled scores (E is piecewise constant between them, so a midpoint reaches every
attainable value), plus one below the smallest and one above the largest score.
The argmin is taken; on a tie (a flat stretch of minimal error, common when the
classes separate) the middle tied candidate is returned (the lower of the two
middle ones for an even count): a candidate itself, so its error is the minimum
even when the tied candidates lie in separate stretches, and within one stretch
the middle of it, leaning towards neither class. The range
is then [t, S_max] with S_max as printed (0): eq. 10 / 17 map windows at or below
the threshold, where the recognition calls the motion a novice's, to K_max.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np


@dataclass(frozen=True)
class ThresholdCurve:
    """The balanced window recognition error against the candidate thresholds."""

    thresholds: np.ndarray          # (m,) ascending candidates
    error: np.ndarray               # (m,) balanced error rate E(t)
    expert_error: np.ndarray        # (m,) share of expert windows with S < t
    novice_error: np.ndarray        # (m,) share of novice windows with S >= t
    threshold: float                # the argmin (the middle tied candidate)
    min_error: float
    n_expert: int
    n_novice: int

    def to_dict(self, max_points: int = 400) -> dict:
        """JSON-able: the argmin, its error, the class sizes and the curve (thinned evenly to
        at most ``max_points`` points; the argmin is always kept)."""
        m = len(self.thresholds)
        keep = np.unique(np.r_[np.linspace(0, m - 1, min(m, max_points)).round().astype(int),
                               int(np.searchsorted(self.thresholds, self.threshold))].clip(0, m - 1))
        return {
            "definition": "balanced window recognition error: mean of P(expert window S < t) and "
                          "P(novice window S >= t); t = argmin (middle tied candidate) over all midpoints",
            "threshold": float(self.threshold),
            "min_error": float(self.min_error),
            "expert_error_at_threshold": float(_rate(self.thresholds, self.expert_error, self.threshold)),
            "novice_error_at_threshold": float(_rate(self.thresholds, self.novice_error, self.threshold)),
            "n_expert_windows": self.n_expert,
            "n_novice_windows": self.n_novice,
            "curve": {"threshold": [float(x) for x in self.thresholds[keep]],
                      "error": [float(x) for x in self.error[keep]]},
        }


def _rate(thresholds: np.ndarray, values: np.ndarray, t: float) -> float:
    i = int(np.argmin(np.abs(thresholds - t)))
    return float(values[i])


def _clean(scores, name: str) -> np.ndarray:
    s = np.asarray(scores, dtype=float).ravel()
    if s.size == 0:
        raise ValueError(f"recognition_threshold: no {name} windows (the pretest cohort gave no {name} "
                         "scores: add pretest people or check that their runs give windows)")
    if np.isnan(s).any():
        raise ValueError(f"recognition_threshold: {int(np.isnan(s).sum())} NaN {name} scores")
    return s


def error_curve(expert_scores, novice_scores, thresholds) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(balanced error, expert error, novice error) at each of ``thresholds`` (see module)."""
    e = np.sort(_clean(expert_scores, "expert"))
    n = np.sort(_clean(novice_scores, "novice"))
    t = np.asarray(thresholds, dtype=float)
    expert_err = np.searchsorted(e, t, side="left") / e.size      # expert S < t: called novice
    novice_err = 1.0 - np.searchsorted(n, t, side="left") / n.size  # novice S >= t: called expert
    return 0.5 * (expert_err + novice_err), expert_err, novice_err


def recognition_threshold(expert_scores, novice_scores) -> tuple[float, ThresholdCurve]:
    """The threshold minimising the balanced window recognition error (module docstring).

    ``expert_scores`` and ``novice_scores``: the similarity of every pretest window of
    each class. ±inf scores are allowed (a window a model cannot explain scores -inf: it is
    below every finite threshold); NaN or an empty class raises ``ValueError``."""
    e = _clean(expert_scores, "expert")
    n = _clean(novice_scores, "novice")
    pooled = np.unique(np.r_[e, n])
    finite = pooled[np.isfinite(pooled)]
    if finite.size == 0:
        raise ValueError("recognition_threshold: no finite score in either class")
    span = max(float(finite[-1] - finite[0]), 1.0)
    mids = 0.5 * (finite[:-1] + finite[1:])
    candidates = np.r_[finite[0] - 0.01 * span, mids, finite[-1] + 0.01 * span]
    err, ee, ne = error_curve(e, n, candidates)
    best = float(err.min())
    tied = candidates[np.isclose(err, best, rtol=0.0, atol=1e-12)]
    threshold = float(tied[(len(tied) - 1) // 2])  # the middle tied candidate (lower of two)
    curve = ThresholdCurve(candidates, err, ee, ne, threshold, best, int(e.size), int(n.size))
    return threshold, curve


def bayes_threshold_gaussian(mu_e: float, sd_e: float, mu_n: float, sd_n: float) -> float:
    """The equal-prior Bayes boundary between N(mu_n, sd_n²) (below) and N(mu_e, sd_e²)
    (above): the root of the two densities' equality between the means."""
    if math.isclose(sd_e, sd_n):
        return 0.5 * (mu_e + mu_n)
    a = 1 / sd_n**2 - 1 / sd_e**2
    b = 2 * (mu_e / sd_e**2 - mu_n / sd_n**2)
    c = mu_n**2 / sd_n**2 - mu_e**2 / sd_e**2 + 2 * math.log(sd_n / sd_e)
    roots = np.roots([a, b, c]).real
    lo, hi = sorted((mu_n, mu_e))
    inside = [r for r in roots if lo <= r <= hi]
    return float(inside[0] if inside else roots[np.argmin(np.abs(roots - 0.5 * (lo + hi)))])


def plot_curves(curves: dict[str, ThresholdCurve], path: str | Path, title: str = "") -> Path:
    """Balanced error (and both per-class errors) against the threshold, one panel per curve,
    the argmin marked (Agg canvas, no pyplot)."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=(5 * max(1, len(curves)), 3.6), dpi=100)
    FigureCanvasAgg(fig)
    for i, (name, c) in enumerate(curves.items()):
        ax = fig.add_subplot(1, max(1, len(curves)), i + 1)
        ax.plot(c.thresholds, c.error, label="balanced error", color="k")
        ax.plot(c.thresholds, c.expert_error, label="expert windows called novice", lw=0.8, ls="--")
        ax.plot(c.thresholds, c.novice_error, label="novice windows called expert", lw=0.8, ls=":")
        ax.axvline(c.threshold, color="r", lw=0.8)
        ax.plot([c.threshold], [c.min_error], marker="*", markersize=12, color="r")
        ax.set_xlabel("threshold t (similarity)")
        ax.set_ylabel("error rate")
        ax.set_title(f"{name}: t = {c.threshold:.4g}, error {100 * c.min_error:.1f} % "
                     f"({c.n_expert} / {c.n_novice} windows)", fontsize=8)
        ax.set_ylim(-0.02, 1.02)
        if i == 0:
            ax.legend(fontsize=7)
    if title:
        fig.suptitle(title, fontsize=9)
    fig.tight_layout()
    path = Path(path)
    fig.savefig(path)
    return path


def check_cohort_disjoint(cohort: dict[str, set], others: dict[str, set], *, file: str | None = None,
                          key: str) -> None:
    """Raise :class:`~lbg_net.errors.ConfigError` naming ``key`` if an id of the pretest ``cohort``
    (kind -> ids, e.g. ``{"seeds": {...}, "people": {...}}``) is also an id of another group
    (``others``: "<group>/<kind>" -> ids)."""
    from lbg_net.errors import ConfigError

    for where, ids in others.items():
        kind = where.rsplit("/", 1)[-1]
        shared = sorted(cohort.get(kind, set()) & ids, key=str)
        if shared:
            group = where.rsplit("/", 1)[0]
            raise ConfigError(f"the pretest cohort shares {len(shared)} {kind} with {group} "
                              f"(e.g. {', '.join(map(str, shared[:3]))}): the pretest must be other people "
                              "with their own seeds", file=file, key=key)


__all__ = ["ThresholdCurve", "bayes_threshold_gaussian", "check_cohort_disjoint", "error_curve", "plot_curves",
           "recognition_threshold"]
