"""Study reports: thesis-style tables, raw-trial CSV and bar charts with error bars.

Input is per-trial records, either a list of dicts or a dict of columns,
with a subject column, a mode column and one column per metric, e.g.::

    [{"subject": "s01", "mode": "MG-VIC", "collisions": 3, "time_s": 48.1}, ...]

Trials of the same subject and mode are averaged first (one value per
subject and mode), so repeated trials do not count as extra subjects.  Means
and standard errors are then taken across subjects, as in Figs. 3, 12, 20-22.

* ``design="repeated"`` (ch. 2, Table 1): repeated-measures ANOVA over the
  subjects that have every mode, Bonferroni paired t-tests.
* ``design="between"`` (ch. 3 Table 6, ch. 4 Table 7): one-way ANOVA,
  Bonferroni two-sample t-tests or ``posthoc="tukey"`` (Tukey-Kramer).

matplotlib is imported only when a chart is drawn, and only its Agg canvas is
used (no pyplot, no global backend switch).
"""

from __future__ import annotations

import csv
import math
import re
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from enum import StrEnum
from pathlib import Path
from typing import Any

import numpy as np

from lbg_net.study.stats import (
    AnovaResult,
    PairwiseResult,
    format_p,
    mean_se,
    one_way_anova,
    pairwise_independent_t,
    pairwise_paired_t,
    rm_anova,
    tukey_kramer,
)

Records = Sequence[Mapping[str, Any]] | Mapping[str, Sequence[Any]]


class Design(StrEnum):
    REPEATED = "repeated"
    BETWEEN = "between"


class PostHoc(StrEnum):
    BONFERRONI = "bonferroni"
    TUKEY = "tukey"


@dataclass(frozen=True)
class ModeStats:
    """Mean and SE of one metric in one mode, across ``n`` subjects."""

    mode: str
    mean: float
    se: float
    n: int


@dataclass(frozen=True)
class MetricSummary:
    """Everything one table row and one chart need."""

    metric: str
    modes: tuple[ModeStats, ...]
    anova: AnovaResult | None
    pairs: tuple[PairwiseResult, ...]
    note: str = ""

    @property
    def significant_pairs(self) -> tuple[PairwiseResult, ...]:
        return tuple(p for p in self.pairs if p.significant)


def to_rows(records: Records) -> list[dict[str, Any]]:
    """Records as a list of dicts (a dict of equal-length columns is transposed)."""
    if isinstance(records, Mapping):
        cols = {k: list(v) for k, v in records.items()}
        lengths = {len(v) for v in cols.values()}
        if len(lengths) > 1:
            raise ValueError(f"columns have different lengths: {sorted(lengths)}")
        n = lengths.pop() if lengths else 0
        return [{k: cols[k][i] for k in cols} for i in range(n)]
    return [dict(r) for r in records]


def _columns_of(rows: Sequence[Mapping[str, Any]], first: Sequence[str]) -> list[str]:
    seen: dict[str, None] = {c: None for c in first if any(c in r for r in rows)}
    for r in rows:
        for k in r:
            seen.setdefault(k, None)
    return list(seen)


def _as_float(v: Any) -> float:
    if v is None or v == "":
        return math.nan
    try:
        return float(v)
    except (TypeError, ValueError):
        return math.nan


def _subject_mode_means(rows: Sequence[Mapping[str, Any]], metric: str, modes: Sequence[str],
                        subject_key: str, mode_key: str) -> tuple[list[str], np.ndarray]:
    """(subjects, matrix n_subjects x k_modes) of per-subject means; NaN where missing."""
    subjects = list(dict.fromkeys(str(r[subject_key]) for r in rows))
    s_index = {s: i for i, s in enumerate(subjects)}
    m_index = {m: j for j, m in enumerate(modes)}
    total = np.zeros((len(subjects), len(modes)))
    count = np.zeros_like(total)
    for r in rows:
        j = m_index.get(str(r[mode_key]))
        v = _as_float(r.get(metric))
        if j is None or not math.isfinite(v):
            continue
        i = s_index[str(r[subject_key])]
        total[i, j] += v
        count[i, j] += 1
    with np.errstate(invalid="ignore", divide="ignore"):
        return subjects, np.where(count > 0, total / np.where(count > 0, count, 1), np.nan)


def summarize(records: Records, metrics: Sequence[str], modes: Sequence[str] | None = None,
              design: Design | str = Design.REPEATED,
              posthoc: PostHoc | str = PostHoc.BONFERRONI, alpha: float = 0.05,
              subject_key: str = "subject", mode_key: str = "mode") -> list[MetricSummary]:
    """Mean +- SE per mode, the ANOVA and the post-hoc pairs for every metric.

    ``modes`` fixes the column order (default: order of first appearance).
    A metric whose test cannot be run (too few subjects, constant data) gets
    ``anova=None`` and a ``note`` saying why.
    """
    design, posthoc = Design(design), PostHoc(posthoc)
    rows = to_rows(records)
    for r in rows:
        if subject_key not in r or mode_key not in r:
            raise ValueError(f"every record needs {subject_key!r} and {mode_key!r}: {r}")
    mode_names = [str(m) for m in modes] if modes is not None else \
        list(dict.fromkeys(str(r[mode_key]) for r in rows))
    out = []
    for metric in metrics:
        _, y = _subject_mode_means(rows, metric, mode_names, subject_key, mode_key)
        mode_stats = []
        for j, name in enumerate(mode_names):
            col = y[:, j][np.isfinite(y[:, j])]
            mean, se = mean_se(col)
            mode_stats.append(ModeStats(name, mean, se, int(col.size)))
        groups = [y[:, j][np.isfinite(y[:, j])] for j in range(len(mode_names))]
        anova: AnovaResult | None = None
        pairs: list[PairwiseResult] = []
        note = ""
        try:
            if design is Design.REPEATED:
                anova = rm_anova(y)
                complete = y[np.all(np.isfinite(y), axis=1)]
                if posthoc is PostHoc.TUKEY:
                    pairs = tukey_kramer(complete.T, mode_names, alpha)
                else:
                    pairs = pairwise_paired_t(complete, mode_names, alpha)
            else:
                anova = one_way_anova(groups)
                if posthoc is PostHoc.TUKEY:
                    pairs = tukey_kramer(groups, mode_names, alpha)
                else:
                    pairs = pairwise_independent_t(groups, mode_names, alpha)
            if not math.isfinite(anova.f):
                note = "no variance"
        except ValueError as exc:
            anova, pairs, note = None, [], str(exc)
        out.append(MetricSummary(metric, tuple(mode_stats), anova, tuple(pairs), note))
    return out


def _fmt(v: float, digits: int) -> str:
    return "nan" if not math.isfinite(v) else f"{v:.{digits}f}"


def format_table(summaries: Sequence[MetricSummary], digits: int | Mapping[str, int] = 2,
                 title: str | None = None) -> str:
    """Plain-text table like Tables 1, 6 and 7: Mean +- SE per mode, F(df1,df2), p, pairs.

    ``digits`` is one number of decimals or one per metric (default 2).
    Significant pairs are written ``A vs B``.
    """
    if not summaries:
        return ""
    mode_names = [m.mode for m in summaries[0].modes]
    header = ["Metric"] + [f"Mean±SE {m}" for m in mode_names] + ["F(df1,df2)", "p",
                                                                  "significant pairs"]
    body = []
    for s in summaries:
        nd = digits.get(s.metric, 2) if isinstance(digits, Mapping) else digits
        cells = [s.metric]
        cells += [f"{_fmt(m.mean, nd)}±{_fmt(m.se, nd)}" for m in s.modes]
        if s.anova is None:
            cells += ["n/a", "n/a"]
        else:
            a = s.anova
            cells += [f"F({a.df_effect},{a.df_error}) = {_fmt(a.f, 2)}", format_p(a.p).lstrip("= ")]
        sig = ", ".join(f"{p.a} vs {p.b}" for p in s.significant_pairs) or "none"
        cells.append(sig if not s.note else f"{sig} ({s.note})")
        body.append(cells)
    widths = [max(len(r[i]) for r in [header] + body) for i in range(len(header))]
    lines = [" | ".join(c.ljust(w) for c, w in zip(r, widths)).rstrip() for r in [header] + body]
    lines.insert(1, "-+-".join("-" * w for w in widths))
    if title:
        lines.insert(0, title)
    return "\n".join(lines) + "\n"


def write_csv(records: Records, path: str | Path, subject_key: str = "subject",
              mode_key: str = "mode") -> Path:
    """Write every raw trial with every column (subject and mode first). Returns the path."""
    rows = to_rows(records)
    columns = _columns_of(rows, [subject_key, mode_key])
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    with path.open("w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=columns, restval="")
        w.writeheader()
        for r in rows:
            w.writerow({k: ("" if v is None else v) for k, v in r.items()})
    return path


def _safe_name(text: str) -> str:
    return re.sub(r"[^A-Za-z0-9_.-]+", "_", text).strip("_") or "metric"


def bar_chart(summary: MetricSummary, path: str | Path, ylabel: str | None = None,
              dpi: int = 100, size_in: tuple[float, float] = (4.0, 3.0)) -> Path:
    """Bar chart of the mode means with SE error bars; '*' brackets mark significant pairs."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    names = [m.mode for m in summary.modes]
    means = np.array([m.mean for m in summary.modes], dtype=float)
    ses = np.nan_to_num(np.array([m.se for m in summary.modes], dtype=float), nan=0.0)
    fig = Figure(figsize=size_in, dpi=dpi)
    FigureCanvasAgg(fig)
    ax = fig.add_subplot(1, 1, 1)
    x = np.arange(len(names))
    ax.bar(x, np.nan_to_num(means, nan=0.0), yerr=ses, capsize=4, color="0.7", edgecolor="k")
    ax.set_xticks(x, names)
    ax.set_ylabel(ylabel or summary.metric)
    if summary.anova is not None:
        ax.set_title(summary.anova.format(), fontsize=9)
    top = float(np.nanmax(np.abs(means) + ses)) if np.any(np.isfinite(means)) else 1.0
    step = 0.12 * (top if top > 0 else 1.0)
    index = {n: i for i, n in enumerate(names)}
    sig = summary.significant_pairs
    for level, pair in enumerate(sig, start=1):
        i, j = index[pair.a], index[pair.b]
        y = top + level * step
        ax.plot([i, i, j, j], [y - step * 0.2, y, y, y - step * 0.2], color="k", lw=0.8)
        ax.text((i + j) / 2, y, "*", ha="center", va="bottom")
    if sig:
        ax.set_ylim(top=top + (len(sig) + 0.8) * step)
    fig.tight_layout()
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, format="png")
    return path


def save_bar_charts(summaries: Sequence[MetricSummary], directory: str | Path,
                    prefix: str = "", dpi: int = 100) -> list[Path]:
    """One PNG per metric in ``directory`` (``<prefix><metric>.png``)."""
    directory = Path(directory)
    return [bar_chart(s, directory / f"{prefix}{_safe_name(s.metric)}.png", dpi=dpi)
            for s in summaries]


def write_report(records: Records, metrics: Sequence[str], out_dir: str | Path,
                 modes: Sequence[str] | None = None, design: Design | str = Design.REPEATED,
                 posthoc: PostHoc | str = PostHoc.BONFERRONI, alpha: float = 0.05,
                 title: str | None = None, digits: int | Mapping[str, int] = 2) -> str:
    """Summarise, write ``trials.csv``, ``table.txt`` and one chart per metric; return the table."""
    out_dir = Path(out_dir)
    summaries = summarize(records, metrics, modes, design, posthoc, alpha)
    write_csv(records, out_dir / "trials.csv")
    table = format_table(summaries, digits=digits, title=title)
    (out_dir / "table.txt").write_text(table)
    save_bar_charts(summaries, out_dir)
    return table
