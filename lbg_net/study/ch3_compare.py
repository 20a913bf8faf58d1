"""Chapter 3 results beside the thesis: Table 5, Table 6 and the skill discrimination.

The thesis numbers (human subjects, thesis 3.5.3) are constants here; every
simulated effect is stated against them as *reproduced*, *not reproduced* or
*reversed*:

* a thesis difference that is significant (Fig. 12, text of 3.5.3) is
  reproduced when the simulated pair is significant in the same direction,
  reversed when it is significant the other way, not reproduced otherwise;
* a difference the thesis reports as not significant is reproduced when the
  simulated pair is not significant either;
* Table 5 rates are compared as numbers (no test: the thesis gives no spread).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence

import numpy as np

from lbg_net.guidance.drilling import DISCRIMINATION_METHODS
from lbg_net.models.crossval import ClassificationReport
from lbg_net.study.report import MetricSummary

TABLE5_LABELS = ("cortical", "cancellous", "marrow", "necrosis", "none")
# Table 5: recognition rate (%) per motion label, leave-one-out.
THESIS_TABLE5 = {
    "expert": {"cortical": 87.1, "cancellous": 86.3, "marrow": 94.9, "necrosis": 83.6, "none": 93.6},
    "resident": {"cortical": 86.1, "cancellous": 92.8, "marrow": 89.5, "necrosis": 79.6, "none": 94.0},
}
# Table 6: mean (SE) per group and the one-way ANOVA F(2,16), p.
THESIS_TABLE6 = {
    "time_s": {"E-NG": (23.29, 1.00), "R-LbG": (26.50, 0.71), "R-NG": (30.21, 0.98), "F": 14.92, "p": "<0.001"},
    "rmse_mm": {"E-NG": (5.56, 0.54), "R-LbG": (6.59, 0.35), "R-NG": (7.83, 0.42), "F": 6.5, "p": "0.003"},
    "temperature_c": {"E-NG": (42.41, 1.39), "R-LbG": (51.91, 1.79), "R-NG": (58.45, 1.92), "F": 24.35,
                      "p": "<0.001"},
}
# Pairs of Fig. 12 / 3.5.3 (lower is better everywhere): (better, worse, significant in the thesis).
# Time and temperature: experts significantly better than both resident groups, R-LbG than R-NG.
# RMSE: "the position error for the experts are not significantly better for R-LbG"; the caption
# names only time and temperature as significant for R-LbG vs R-NG; the ANOVA is significant, so
# E-NG vs R-NG is the significant pair.
THESIS_PAIRS = {
    "time_s": (("E-NG", "R-LbG", True), ("E-NG", "R-NG", True), ("R-LbG", "R-NG", True)),
    "rmse_mm": (("E-NG", "R-LbG", False), ("E-NG", "R-NG", True), ("R-LbG", "R-NG", False)),
    "temperature_c": (("E-NG", "R-LbG", True), ("E-NG", "R-NG", True), ("R-LbG", "R-NG", True)),
}
THESIS_DISCRIMINATION = 1.0  # "results in 100 % correct recognition"


def effect_status(thesis_significant: bool, significant: bool, better_is_lower: bool) -> str:
    """reproduced / not reproduced / reversed for one thesis pair (better, worse)."""
    if significant and not better_is_lower:
        return "reversed"
    if thesis_significant:
        return "reproduced" if significant else "not reproduced"
    return "not reproduced" if significant else "reproduced"


def _pair(summary: MetricSummary, a: str, b: str):
    for p in summary.pairs:
        if {p.a, p.b} == {a, b}:
            return p
    return None


def table6_rows(table6: Sequence[MetricSummary]) -> list[list[str]]:
    """One row per thesis pair: metric, pair, thesis, here (difference, p), status."""
    rows = []
    for s in table6:
        means = {m.mode: m.mean for m in s.modes}
        for better, worse, thesis_sig in THESIS_PAIRS.get(s.metric, ()):
            t = THESIS_TABLE6[s.metric]
            thesis = f"{t[better][0]:.2f} < {t[worse][0]:.2f}" + (" *" if thesis_sig else " (n.s.)")
            pair = _pair(s, better, worse)
            if pair is None or not np.isfinite(means.get(better, np.nan)):
                rows.append([s.metric, f"{better} vs {worse}", thesis, "not tested", "not reproduced"])
                continue
            diff = means[better] - means[worse]
            here = f"{means[better]:.2f} vs {means[worse]:.2f}, p_adj = {pair.p_adjusted:.3g}" + \
                (" *" if pair.significant else "")
            status = effect_status(thesis_sig, pair.significant, diff < 0)
            rows.append([s.metric, f"{better} vs {worse}", thesis, here, status])
    return rows


def _md(header: Sequence[str], rows: Sequence[Sequence[str]]) -> list[str]:
    return ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)] + \
        ["| " + " | ".join(r) + " |" for r in rows]


def thesis_comparison(table6: Sequence[MetricSummary], recognition: Mapping[str, ClassificationReport],
                      discrimination: Sequence[Mapping], method: str) -> str:
    """thesis_comparison.md: Table 6 means, every Fig. 12 pair, Table 5 and the discrimination."""
    lines = ["# Chapter 3, simulated, beside the thesis", "",
             "## Table 6 (mean ± SE across subjects; one-way ANOVA; Tukey-Kramer)", ""]
    rows = []
    for s in table6:
        t = THESIS_TABLE6[s.metric]
        cells = [f"{m.mean:.2f} ± {m.se:.2f} (thesis {t[m.mode][0]:.2f} ± {t[m.mode][1]:.2f})" for m in s.modes]
        anova = s.anova.format() if s.anova is not None else f"not tested ({s.note})"
        rows.append([s.metric, *cells, f"{anova} (thesis F(2,16) = {t['F']}, p {t['p']})"])
    lines += _md(["metric", *(m.mode for m in table6[0].modes), "ANOVA"], rows)
    lines += ["", "## Pairs of Fig. 12 (* significant at 0.05)", ""]
    lines += _md(["metric", "pair", "thesis", "here", "effect"], table6_rows(table6))
    lines += ["", "## Table 5 (recognition rate %, leave-one-out)", ""]
    rows = []
    for level, report in recognition.items():
        rates = dict(zip(report.labels, report.recognition_rate))
        rows.append([f"{level} model"] + [
            (f"{100 * rates[lab]:.1f}" if lab in rates and np.isfinite(rates[lab]) else "n/a")
            + f" ({THESIS_TABLE5[level][lab]:.1f})" for lab in TABLE5_LABELS])
    lines += _md(["model (thesis)", *TABLE5_LABELS], rows)
    lines += ["", "## Skill discrimination (held-out trials; thesis 100 %)", ""]
    rows = []
    for m in DISCRIMINATION_METHODS:
        correct = sum(d["true"] == d["predicted"][m] for d in discrimination)
        rate = correct / len(discrimination) if discrimination else float("nan")
        status = "reproduced" if rate >= THESIS_DISCRIMINATION else "not reproduced"
        rows.append([m + (" (default)" if m == method else ""), f"{correct}/{len(discrimination)}",
                     f"{100 * rate:.1f} %", status])
    lines += _md(["method", "correct", "rate", "effect"], rows)
    return "\n".join(lines) + "\n"


def recognition_table(recognition: Mapping[str, ClassificationReport], cross_validation: str) -> str:
    """recognition.txt: Table 5 style rates (%) per layer and model, then the confusion matrices."""
    over = "trials" if cross_validation == "trial" else "subjects"
    labels = [lab for lab in TABLE5_LABELS if any(lab in r.labels for r in recognition.values())]
    lines = [f"Table 5 (simulated): recognition rates (%) per layer, leave-one-out over {over}", "",
             "model".ljust(16) + "".join(lab.rjust(12) for lab in labels) + "mean".rjust(10)]
    for level, report in recognition.items():
        rates = dict(zip(report.labels, report.recognition_rate))
        cells = [f"{100 * rates[lab]:12.1f}" if lab in rates and np.isfinite(rates[lab]) else "n/a".rjust(12)
                 for lab in labels]
        mean = np.nanmean([rates[lab] for lab in labels if lab in rates])
        lines.append(f"{level} model".ljust(16) + "".join(cells) + f"{100 * mean:10.1f}")
    lines.append("")
    for level, report in recognition.items():
        lines += [f"{level} HCRF", report.format(), ""]
    return "\n".join(lines)


def discrimination_text(discrimination: Sequence[Mapping], guided: Sequence[Mapping], method: str) -> str:
    """discrimination.txt: every held-out trial under every method, then the guided residents."""
    lines = []
    for m in DISCRIMINATION_METHODS:
        correct = sum(d["true"] == d["predicted"][m] for d in discrimination)
        rate = 100 * correct / len(discrimination) if discrimination else float("nan")
        lines.append(f"skill discrimination, {m}{' (default)' if m == method else ''}: {rate:.1f} % "
                     f"({correct}/{len(discrimination)} held-out trials)")
    lines += ["", "held-out trial: true -> " + " / ".join(DISCRIMINATION_METHODS)
              + "  (mean MS expert model, resident model; label votes)"]
    for d in discrimination:
        votes = ", ".join(f"{k}:{v[0]}" for k, v in d["votes"].items())
        lines.append(f"  {d['subject']} trial {d['trial']}: {d['true']} -> "
                     + " / ".join(d["predicted"][m] for m in DISCRIMINATION_METHODS)
                     + f"  ({d['expert_ms']:.3f}, {d['resident_ms']:.3f}; {votes})")
    lines += ["", "R-LbG trials classified by the full models (guided residents): "
              + " / ".join(DISCRIMINATION_METHODS)]
    lines += [f"  {d['subject']} trial {d['trial']}: " + " / ".join(d["predicted"][m] for m in DISCRIMINATION_METHODS)
              for d in guided]
    return "\n".join(lines) + "\n"
