"""Study reports: thesis-style tables (text, Markdown, CSV), raw-trial CSV and charts.

Input is per-trial records, either a list of dicts or a dict of columns,
with a subject column, a mode column and one column per metric, e.g.::

    [{"subject": "s01", "mode": "MG-VIC", "collisions": 3, "time_s": 48.1}, ...]

Trials of the same subject and mode (and level of a second factor) are averaged
first (one value per subject and cell), so repeated trials do not count as
extra subjects.  Means and standard errors are then taken across subjects, as
in Figs. 3, 12, 20-22.

* ``design="repeated"`` (ch. 2 Tables 1, 2; ch. 4 Table 7): repeated-measures
  ANOVA over the subjects that have every mode, with Greenhouse-Geisser and
  Huynh-Feldt corrections and Mauchly's test; paired t-tests, Bonferroni
  (``posthoc="bonferroni"``) or Holm (``posthoc="holm"``).
* ``design="between"`` (ch. 3 Table 6): one-way ANOVA, Bonferroni or Holm
  two-sample t-tests or ``posthoc="tukey"`` (Tukey HSD / Tukey-Kramer).
* A second within-subject factor (``second_factor="task"``, ch. 2 Tables 3, 4):
  the one-factor tables per level, the two-way repeated-measures ANOVA (mode,
  the factor, their interaction) and the simple effects of the factor at each
  mode, Holm-adjusted.

:func:`write_outputs` writes ``trials.csv``, ``table.txt``, ``table.md``,
``means.csv``, ``anova.csv``, ``pairs.csv`` (and ``anova2.csv``,
``simple_effects.csv``, ``cells.csv`` for two factors) -- all byte-for-byte
deterministic for the same records -- and the PNG charts (no timestamp or
version metadata).  How to read them: docs/statistics.md.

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
    SimpleEffect,
    TwoWayAnovaResult,
    format_p,
    mean_se,
    one_way_anova,
    pairwise_independent_t,
    pairwise_paired_t,
    rm_anova,
    rm_anova_two_way,
    simple_effects,
    tukey_kramer,
)

Records = Sequence[Mapping[str, Any]] | Mapping[str, Sequence[Any]]

#: PNG metadata: no matplotlib version, so the same chart gives the same bytes
PNG_METADATA = {"Software": None}


class Design(StrEnum):
    REPEATED = "repeated"
    BETWEEN = "between"


class PostHoc(StrEnum):
    BONFERRONI = "bonferroni"
    HOLM = "holm"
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


@dataclass(frozen=True)
class CellStats:
    """Mean and SE of one metric in one cell (level of A, level of B), across ``n`` subjects."""

    levels: tuple[str, str]
    mean: float
    se: float
    n: int


@dataclass(frozen=True)
class TwoWaySummary:
    """One metric of a two-factor within-subject study: cell means, the two-way ANOVA and
    the simple effects of the second factor at each level of the first."""

    metric: str
    factors: tuple[str, str]
    levels: tuple[tuple[str, ...], tuple[str, ...]]
    cells: tuple[CellStats, ...]  # A-major: (a0, b0), (a0, b1), ...
    anova: TwoWayAnovaResult | None
    simple: tuple[SimpleEffect, ...]
    note: str = ""


@dataclass(frozen=True)
class ReportFiles:
    """What :func:`write_outputs` wrote: the printed table text, the deterministic
    table/CSV files and the charts."""

    text: str
    tables: tuple[Path, ...]
    plots: tuple[Path, ...]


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


def _require_keys(rows: Sequence[Mapping[str, Any]], keys: Sequence[str]) -> None:
    for i, r in enumerate(rows):
        missing = [k for k in keys if k not in r]
        if missing:
            raise ValueError(f"record {i} has no {', '.join(map(repr, missing))}: {r}")


def _levels_of(rows: Sequence[Mapping[str, Any]], key: str, given: Sequence[Any] | None) -> list[str]:
    return [str(m) for m in given] if given is not None else \
        list(dict.fromkeys(str(r[key]) for r in rows))


def subject_cell_means(rows: Sequence[Mapping[str, Any]], metric: str, keys: Sequence[str],
                        levels: Sequence[Sequence[str]], subject_key: str
                        ) -> tuple[list[str], np.ndarray]:
    """(subjects, array n_subjects x len(levels[0]) x ...) of per-subject cell means; NaN where missing."""
    subjects = list(dict.fromkeys(str(r[subject_key]) for r in rows))
    s_index = {s: i for i, s in enumerate(subjects)}
    indices = [{m: j for j, m in enumerate(lv)} for lv in levels]
    shape = (len(subjects), *(len(lv) for lv in levels))
    total = np.zeros(shape)
    count = np.zeros(shape)
    for r in rows:
        cell = tuple(ix.get(str(r[k])) for ix, k in zip(indices, keys))
        v = _as_float(r.get(metric))
        if None in cell or not math.isfinite(v):
            continue
        pos = (s_index[str(r[subject_key])], *cell)
        total[pos] += v
        count[pos] += 1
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
    _require_keys(rows, [subject_key, mode_key])
    mode_names = _levels_of(rows, mode_key, modes)
    out = []
    for metric in metrics:
        _, y = subject_cell_means(rows, metric, [mode_key], [mode_names], subject_key)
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
                anova = rm_anova(y, factor=mode_key)
                complete = y[np.all(np.isfinite(y), axis=1)]
                if posthoc is PostHoc.TUKEY:
                    pairs = tukey_kramer(complete.T, mode_names, alpha)
                else:
                    pairs = pairwise_paired_t(complete, mode_names, alpha, correction=posthoc.value)
            else:
                anova = one_way_anova(groups)
                if posthoc is PostHoc.TUKEY:
                    pairs = tukey_kramer(groups, mode_names, alpha)
                else:
                    pairs = pairwise_independent_t(groups, mode_names, alpha,
                                                   correction=posthoc.value)
            if not math.isfinite(anova.f):
                note = "no variance"
        except ValueError as exc:
            anova, pairs, note = None, [], str(exc)
        out.append(MetricSummary(metric, tuple(mode_stats), anova, tuple(pairs), note))
    return out


def summarize_two_way(records: Records, metrics: Sequence[str], factor: str,
                      modes: Sequence[str] | None = None, levels: Sequence[str] | None = None,
                      correction: str = "holm", subject_key: str = "subject",
                      mode_key: str = "mode") -> list[TwoWaySummary]:
    """Two within-subject factors, ``mode_key`` x ``factor``, for every metric.

    Subjects without a value in every cell are left out of the ANOVA (listwise
    deletion) and named in ``note``; a metric that cannot be tested gets
    ``anova=None`` and the reason in ``note``.  The simple effects are those of
    ``factor`` at each mode (ch. 2 Table 4), adjusted with ``correction``.
    """
    rows = to_rows(records)
    _require_keys(rows, [subject_key, mode_key, factor])
    lv = (tuple(_levels_of(rows, mode_key, modes)), tuple(_levels_of(rows, factor, levels)))
    factors = (mode_key, factor)
    out = []
    for metric in metrics:
        subjects, y = subject_cell_means(rows, metric, factors, lv, subject_key)
        cells = []
        for j, a in enumerate(lv[0]):
            for k, b in enumerate(lv[1]):
                col = y[:, j, k][np.isfinite(y[:, j, k])]
                mean, se = mean_se(col)
                cells.append(CellStats((a, b), mean, se, int(col.size)))
        complete = np.all(np.isfinite(y), axis=(1, 2))
        dropped = [s for s, ok in zip(subjects, complete) if not ok]
        note = f"left out {len(dropped)} subject(s) without every cell: {', '.join(dropped)}" \
            if dropped else ""
        anova, simple = None, ()
        try:
            anova = rm_anova_two_way(y[complete], factors, lv)
            simple = simple_effects(y[complete], factors, lv, of=1, correction=correction)
        except ValueError as exc:
            anova, simple = None, ()
            note = "; ".join(x for x in (note, str(exc)) if x)
        out.append(TwoWaySummary(metric, factors, lv, tuple(cells), anova, simple, note))
    return out


# --------------------------------------------------------------------------- rendering


def _fmt(v: float | None, digits: int) -> str:
    return "nan" if v is None or not math.isfinite(v) else f"{v:.{digits}f}"


def _num(v: Any) -> str:
    """A CSV cell: 10 significant digits (stable against last-bit noise), '' for None."""
    if v is None:
        return ""
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, (int, np.integer)):
        return str(int(v))
    if isinstance(v, (float, np.floating)):
        return "nan" if math.isnan(v) else format(float(v), ".10g")
    return str(v)


def _p_cell(p: float | None) -> str:
    return "n/a" if p is None else format_p(p).lstrip("= ")


def _render_text(header: Sequence[str], body: Sequence[Sequence[str]], title: str | None) -> str:
    widths = [max(len(r[i]) for r in [header, *body]) for i in range(len(header))]
    lines = [" | ".join(c.ljust(w) for c, w in zip(r, widths)).rstrip() for r in [header, *body]]
    lines.insert(1, "-+-".join("-" * w for w in widths))
    if title:
        lines.insert(0, title)
    return "\n".join(lines) + "\n"


def _render_markdown(header: Sequence[str], body: Sequence[Sequence[str]],
                     title: str | None = None) -> str:
    def row(cells: Sequence[str]) -> str:
        return "| " + " | ".join(c.replace("|", "\\|") for c in cells) + " |"

    lines = ([f"{title}", ""] if title else []) + [row(header), row(["---"] * len(header))]
    lines += [row(r) for r in body]
    return "\n".join(lines) + "\n"


def _write_rows(path: Path, header: Sequence[str], body: Sequence[Sequence[Any]]) -> Path:
    path.parent.mkdir(parents=True, exist_ok=True)
    with path.open("w", newline="") as fh:
        w = csv.writer(fh, lineterminator="\n")
        w.writerow(header)
        w.writerows([[_num(c) for c in r] for r in body])
    return path


def _digits_for(digits: int | Mapping[str, int], metric: str) -> int:
    return digits.get(metric, 2) if isinstance(digits, Mapping) else digits


def _sig_cell(s: MetricSummary) -> str:
    sig = ", ".join(f"{p.a} vs {p.b}" for p in s.significant_pairs) or "none"
    return sig if not s.note else f"{sig} ({s.note})"


def _sphericity_cells(a: AnovaResult | None) -> list[str]:
    """ε_GG, p_GG, ε_HF, p_HF, Mauchly W (p) of a repeated-measures effect."""
    if a is None or a.epsilon_gg is None:
        return ["—"] * 5
    w = "n/a (n too small)" if a.mauchly is None else \
        ("— (1 df)" if a.mauchly.df == 0 else f"{a.mauchly.w:.3f} (p {format_p(a.mauchly.p)})")
    return [_fmt(a.epsilon_gg, 3), _p_cell(a.p_gg), _fmt(a.epsilon_hf, 3), _p_cell(a.p_hf), w]


def _one_way_rows(summaries: Sequence[MetricSummary], digits: int | Mapping[str, int],
                  sphericity: bool) -> tuple[list[str], list[list[str]]]:
    mode_names = [m.mode for m in summaries[0].modes]
    header = ["Metric"] + [f"Mean±SE {m}" for m in mode_names] + ["F(df1,df2)", "p"]
    if sphericity:
        header += ["ε_GG", "p_GG", "ε_HF", "p_HF", "Mauchly W (p)"]
    header.append("significant pairs")
    body = []
    for s in summaries:
        nd = _digits_for(digits, s.metric)
        cells = [s.metric] + [f"{_fmt(m.mean, nd)}±{_fmt(m.se, nd)}" for m in s.modes]
        if s.anova is None:
            cells += ["n/a", "n/a"]
        else:
            a = s.anova
            cells += [f"F({a.df_effect},{a.df_error}) = {_fmt(a.f, 2)}", _p_cell(a.p)]
        if sphericity:
            cells += _sphericity_cells(s.anova)
        cells.append(_sig_cell(s))
        body.append(cells)
    return header, body


def format_table(summaries: Sequence[MetricSummary], digits: int | Mapping[str, int] = 2,
                 title: str | None = None) -> str:
    """Plain-text table like Tables 1, 6 and 7: Mean +- SE per mode, F(df1,df2), p, pairs.

    ``digits`` is one number of decimals or one per metric (default 2).
    Significant pairs are written ``A vs B``.
    """
    if not summaries:
        return ""
    return _render_text(*_one_way_rows(summaries, digits, sphericity=False), title)


def _is_repeated(summaries: Sequence[MetricSummary]) -> bool:
    return any(s.anova is not None and s.anova.design == "repeated-measures" for s in summaries)


def format_markdown(summaries: Sequence[MetricSummary], digits: int | Mapping[str, int] = 2,
                    title: str | None = None) -> str:
    """Markdown of the one-factor table (with the sphericity columns for repeated measures)
    followed by every pairwise comparison with its raw and adjusted p."""
    if not summaries:
        return ""
    table = _render_markdown(*_one_way_rows(summaries, digits, _is_repeated(summaries)), title)
    header = ["Metric", "Comparison", "Difference", "Statistic", "p", "p adjusted", "Method", "Sig."]
    body = []
    for s in summaries:
        nd = _digits_for(digits, s.metric)
        for p in s.pairs:
            body.append([s.metric, f"{p.a} vs {p.b}", _fmt(p.mean_diff, nd), _fmt(p.statistic, 2),
                         _p_cell(p.p), _p_cell(p.p_adjusted), p.method, "*" if p.significant else ""])
    return table + "\n" + _render_markdown(header, body, "Pairwise comparisons")


def _two_way_rows(summaries: Sequence[TwoWaySummary]) -> tuple[list[str], list[list[str]]]:
    header = ["Metric", "Effect", "F(df1,df2)", "p", "ε_GG", "p_GG", "ε_HF", "p_HF",
              "Mauchly W (p)", "partial η²"]
    body = []
    for s in summaries:
        if s.anova is None:
            body.append([s.metric, f"n/a ({s.note})", "n/a", "n/a"] + ["—"] * 6)
            continue
        for e in s.anova.effects:
            body.append([s.metric, e.effect, f"F({e.df_effect},{e.df_error}) = {_fmt(e.f, 2)}",
                         _p_cell(e.p), *_sphericity_cells(e), _fmt(e.partial_eta_squared, 3)])
    return header, body


def _simple_rows(summaries: Sequence[TwoWaySummary]) -> tuple[list[str], list[list[str]]]:
    header = ["Metric", "Comparison", "F(df1,df2)", "p", "p adjusted"]
    body = []
    for s in summaries:
        for e in s.simple:
            comparison = f"{' & '.join(s.levels[1])} at {e.at} = {e.level}"
            a = e.anova
            body.append([s.metric, comparison, f"F({a.df_effect},{a.df_error}) = {_fmt(a.f, 2)}",
                         _p_cell(a.p), f"{_p_cell(e.p_adjusted)} ({e.correction.capitalize()})"])
    return header, body


def _cell_rows(summaries: Sequence[TwoWaySummary], digits: int | Mapping[str, int]
               ) -> tuple[list[str], list[list[str]]]:
    s0 = summaries[0]
    header = ["Metric", s0.factors[0]] + [f"Mean±SE {s0.factors[1]}={b}" for b in s0.levels[1]]
    body = []
    for s in summaries:
        nd = _digits_for(digits, s.metric)
        nb = len(s.levels[1])
        for j, a in enumerate(s.levels[0]):
            cells = s.cells[j * nb:(j + 1) * nb]
            body.append([s.metric, a] + [f"{_fmt(c.mean, nd)}±{_fmt(c.se, nd)}" for c in cells])
    return header, body


def format_two_way(summaries: Sequence[TwoWaySummary], digits: int | Mapping[str, int] = 2,
                   markdown: bool = True) -> str:
    """Cell means, the two-way ANOVA (like ch. 2 Table 3) and the simple effects (Table 4)."""
    if not summaries:
        return ""
    render = _render_markdown if markdown else _render_text
    f0, f1 = summaries[0].factors
    parts = [render(*_cell_rows(summaries, digits), f"Cell means ({f0} x {f1})"),
             render(*_two_way_rows(summaries), f"Two-way repeated-measures ANOVA: {f0} x {f1}"),
             render(*_simple_rows(summaries), f"Simple effects of {f1} at each {f0}")]
    notes = [f"{s.metric}: {s.note}" for s in summaries if s.note and s.anova is not None]
    if notes:
        parts.append("Notes: " + "; ".join(notes) + "\n")
    return "\n".join(parts)


# --------------------------------------------------------------------------- CSV tables


def _anova_values(a: AnovaResult | None) -> list[Any]:
    if a is None:
        return [None] * 18
    m = a.mauchly
    return [a.effect, a.design, a.n, a.df_effect, a.df_error, a.ss_effect, a.ss_error, a.f, a.p,
            a.epsilon_gg, a.p_gg, a.epsilon_hf, a.p_hf, None if m is None else m.w,
            None if m is None else m.chi2, None if m is None else m.df, None if m is None else m.p,
            a.partial_eta_squared]


ANOVA_COLUMNS = ["effect", "design", "n", "df1", "df2", "ss_effect", "ss_error", "F", "p",
                 "eps_gg", "p_gg", "eps_hf", "p_hf", "mauchly_w", "mauchly_chi2", "mauchly_df",
                 "mauchly_p", "partial_eta2"]


def _one_way_csv_rows(summaries: Sequence[MetricSummary], split: list[Any]
                      ) -> tuple[list[list[Any]], list[list[Any]], list[list[Any]]]:
    means, anova, pairs = [], [], []
    for s in summaries:
        means += [split + [s.metric, m.mode, m.n, m.mean, m.se] for m in s.modes]
        anova.append(split + [s.metric] + _anova_values(s.anova) + [s.note])
        pairs += [split + [s.metric, p.a, p.b, p.mean_diff, p.statistic, p.p, p.p_adjusted,
                           p.significant, p.method, p.ci_low, p.ci_high] for p in s.pairs]
    return means, anova, pairs


def write_table_csvs(sections: Sequence[tuple[str | None, Sequence[MetricSummary]]],
                     out_dir: str | Path, split_key: str | None = None) -> list[Path]:
    """``means.csv``, ``anova.csv`` and ``pairs.csv`` of one or more sections (one per level
    of ``split_key``, which then leads every row)."""
    out_dir = Path(out_dir)
    lead = [split_key] if split_key else []
    rows: tuple[list, list, list] = ([], [], [])
    for level, summaries in sections:
        for acc, part in zip(rows, _one_way_csv_rows(summaries, [level] if split_key else [])):
            acc += part
    return [
        _write_rows(out_dir / "means.csv", lead + ["metric", "mode", "n", "mean", "se"], rows[0]),
        _write_rows(out_dir / "anova.csv", lead + ["metric"] + ANOVA_COLUMNS + ["note"], rows[1]),
        _write_rows(out_dir / "pairs.csv", lead + ["metric", "a", "b", "mean_diff", "statistic",
                                                   "p", "p_adjusted", "significant", "method",
                                                   "ci_low", "ci_high"], rows[2]),
    ]


def write_two_way_csvs(summaries: Sequence[TwoWaySummary], out_dir: str | Path) -> list[Path]:
    """``anova2.csv`` (one row per metric and effect), ``simple_effects.csv``, ``cells.csv``."""
    out_dir = Path(out_dir)
    anova, simple, cells = [], [], []
    for s in summaries:
        effects = s.anova.effects if s.anova is not None else (None,)
        anova += [[s.metric] + _anova_values(e) + [s.note] for e in effects]
        simple += [[s.metric, e.factor, e.at, e.level, e.anova.df_effect, e.anova.df_error,
                    e.anova.f, e.anova.p, e.p_adjusted, e.correction] for e in s.simple]
        cells += [[s.metric, *c.levels, c.n, c.mean, c.se] for c in s.cells]
    f0, f1 = summaries[0].factors if summaries else ("a", "b")
    return [
        _write_rows(out_dir / "anova2.csv", ["metric"] + ANOVA_COLUMNS + ["note"], anova),
        _write_rows(out_dir / "simple_effects.csv", ["metric", "factor", "at", "level", "df1",
                                                     "df2", "F", "p", "p_adjusted", "correction"],
                    simple),
        _write_rows(out_dir / "cells.csv", ["metric", f0, f1, "n", "mean", "se"], cells),
    ]


def write_csv(records: Records, path: str | Path, subject_key: str = "subject",
              mode_key: str = "mode") -> Path:
    """Write every raw trial with every column (subject and mode first). Returns the path."""
    rows = to_rows(records)
    columns = _columns_of(rows, [subject_key, mode_key])
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    with path.open("w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=columns, restval="", lineterminator="\n")
        w.writeheader()
        for r in rows:
            w.writerow({k: ("" if v is None else v) for k, v in r.items()})
    return path


# --------------------------------------------------------------------------- charts


def _safe_name(text: str) -> str:
    return re.sub(r"[^A-Za-z0-9_.-]+", "_", text).strip("_") or "metric"


def _figure(size_in: tuple[float, float], dpi: int):
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=size_in, dpi=dpi)
    FigureCanvasAgg(fig)
    return fig


def _save(fig, path: str | Path) -> Path:
    fig.tight_layout()
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, format="png", metadata=PNG_METADATA)
    return path


def bar_chart(summary: MetricSummary, path: str | Path, ylabel: str | None = None,
              dpi: int = 100, size_in: tuple[float, float] = (4.0, 3.0)) -> Path:
    """Bar chart of the mode means with SE error bars; '*' brackets mark significant pairs."""
    names = [m.mode for m in summary.modes]
    means = np.array([m.mean for m in summary.modes], dtype=float)
    ses = np.nan_to_num(np.array([m.se for m in summary.modes], dtype=float), nan=0.0)
    fig = _figure(size_in, dpi)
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
    return _save(fig, path)


def interaction_chart(summary: TwoWaySummary, path: str | Path, dpi: int = 100,
                      size_in: tuple[float, float] = (4.5, 3.2)) -> Path:
    """Mean +- SE of every cell: one line per level of the first factor across the second."""
    fig = _figure(size_in, dpi)
    ax = fig.add_subplot(1, 1, 1)
    nb = len(summary.levels[1])
    x = np.arange(nb)
    for j, a in enumerate(summary.levels[0]):
        cells = summary.cells[j * nb:(j + 1) * nb]
        ax.errorbar(x + 0.04 * (j - (len(summary.levels[0]) - 1) / 2), [c.mean for c in cells],
                    yerr=np.nan_to_num([c.se for c in cells], nan=0.0), capsize=3, marker="o",
                    label=a)
    ax.set_xticks(x, list(summary.levels[1]))
    ax.set_xlabel(summary.factors[1])
    ax.set_ylabel(summary.metric)
    if summary.anova is not None:
        e = summary.anova.interaction
        ax.set_title(f"{e.effect}: F({e.df_effect},{e.df_error}) = {e.f:.2f}, p {format_p(e.p)}",
                     fontsize=8)
    ax.legend(fontsize=7)
    return _save(fig, path)


def save_bar_charts(summaries: Sequence[MetricSummary], directory: str | Path,
                    prefix: str = "", dpi: int = 100) -> list[Path]:
    """One PNG per metric in ``directory`` (``<prefix><metric>.png``)."""
    directory = Path(directory)
    return [bar_chart(s, directory / f"{prefix}{_safe_name(s.metric)}.png", dpi=dpi)
            for s in summaries]


# --------------------------------------------------------------------------- the report folder


def write_outputs(records: Records, metrics: Sequence[str], out_dir: str | Path,
                  modes: Sequence[str] | None = None, design: Design | str = Design.REPEATED,
                  posthoc: PostHoc | str = PostHoc.BONFERRONI, alpha: float = 0.05,
                  title: str | None = None, digits: int | Mapping[str, int] = 2,
                  second_factor: str | None = None, second_levels: Sequence[str] | None = None,
                  subject_key: str = "subject", mode_key: str = "mode") -> ReportFiles:
    """Write the whole report folder (see the module docstring); return what was written.

    With ``second_factor`` (a within-subject column of the records, e.g. ``"task"``)
    the one-factor tables are made per level and the two-way ANOVA is added
    (repeated designs only).
    """
    out_dir = Path(out_dir)
    rows = to_rows(records)
    if second_factor is not None and Design(design) is not Design.REPEATED:
        raise ValueError(f"a second factor ({second_factor!r}) needs design='repeated' "
                         f"(got {design!r})")
    tables = [write_csv(rows, out_dir / "trials.csv", subject_key, mode_key)]
    if second_factor is None:
        sections = [(None, summarize(rows, metrics, modes, design, posthoc, alpha, subject_key,
                                     mode_key))]
    else:
        _require_keys(rows, [second_factor])
        sections = [(level, summarize([r for r in rows if str(r[second_factor]) == level], metrics,
                                      modes, design, posthoc, alpha, subject_key, mode_key))
                    for level in _levels_of(rows, second_factor, second_levels)]
    text, md = [], [f"# {title}\n"] if title else []
    plots: list[Path] = []
    for level, summaries in sections:
        heading = None if level is None else f"{second_factor} = {level}"
        text.append(format_table(summaries, digits,
                                 " — ".join(x for x in (title, heading) if x) or None))
        md.append(format_markdown(summaries, digits, f"## {heading or 'ANOVA'}"))
        prefix = "" if level is None else f"{_safe_name(level)}_"
        plots += save_bar_charts(summaries, out_dir, prefix=prefix)
    tables += write_table_csvs(sections, out_dir, second_factor)
    if second_factor is not None:
        correction = "bonferroni" if PostHoc(posthoc) is PostHoc.BONFERRONI else "holm"
        two_way = summarize_two_way(rows, metrics, second_factor, modes, second_levels, correction,
                                    subject_key, mode_key)
        text.append(format_two_way(two_way, digits, markdown=False))
        md.append(format_two_way(two_way, digits, markdown=True))
        tables += write_two_way_csvs(two_way, out_dir)
        plots += [interaction_chart(s, out_dir / f"{_safe_name(s.metric)}_interaction.png")
                  for s in two_way]
    table_text = "\n".join(text)
    (out_dir / "table.txt").write_text(table_text)
    (out_dir / "table.md").write_text("\n".join(md))
    tables += [out_dir / "table.txt", out_dir / "table.md"]
    return ReportFiles(table_text, tuple(tables), tuple(plots))


def write_report(records: Records, metrics: Sequence[str], out_dir: str | Path,
                 modes: Sequence[str] | None = None, design: Design | str = Design.REPEATED,
                 posthoc: PostHoc | str = PostHoc.BONFERRONI, alpha: float = 0.05,
                 title: str | None = None, digits: int | Mapping[str, int] = 2,
                 second_factor: str | None = None,
                 second_levels: Sequence[str] | None = None) -> str:
    """:func:`write_outputs`, returning the plain-text table (what ``table.txt`` holds)."""
    return write_outputs(records, metrics, out_dir, modes, design, posthoc, alpha, title, digits,
                         second_factor, second_levels).text
