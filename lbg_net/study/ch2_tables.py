"""Thesis-form Tables 1-4 of chapter 2 from the simulated study's records, beside the
thesis's numbers, and a verdict on each effect the thesis reports.

* Table 1 -- experiment 1 (square, TC Low), NHG / CS-HG / HMM-HG: repeated-measures
  ANOVA per metric, Bonferroni paired t-tests.
* Table 2 -- experiment 2 (peg, TC Medium), the four modes: the same.
* Table 3 -- two-way repeated-measures ANOVA, HG mode (the three common modes) x task
  complexity (:func:`lbg_net.study.stats.rm_anova_two_way`): F for TC, HG and their
  interaction, Greenhouse-Geisser corrected p beside.
* Table 4 -- TC at each HG mode: the simple effect F(1, n-1) (as the thesis's
  F(1, 17) columns), Holm-adjusted over the modes
  (:func:`~lbg_net.study.stats.simple_effects`), and the Tukey HSD p of the same pair
  among the six mode x TC cells (:func:`~lbg_net.study.stats.tukey_hsd`; the thesis's
  "Tukey-Kramer"; it treats the cells as independent groups, so it ignores the pairing
  and is conservative).

Verdicts (``thesis_effects`` in summary.json, the last section of the tables):
a claimed difference is *reproduced* when ours has the same direction and is
significant (Bonferroni / Holm p < 0.05), *reversed* when it is significant the other
way, *not reproduced* otherwise; a claimed absence of a difference (or a
non-significant F) is reproduced when ours is not significant either. An F test has
no direction: reproduced when its significance matches the thesis's.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import numpy as np

from lbg_net.study.report import subject_cell_means
from lbg_net.study.stats import (
    AnovaResult,
    format_p,
    mean_se,
    pairwise_paired_t,
    rm_anova,
    rm_anova_two_way,
    simple_effects,
    tukey_hsd,
)

ALPHA = 0.05
TABLE1_MODES = ("NHG", "CS-HG", "HMM-HG")  # experiment 1
COMMON_MODES = ("HMM-HG", "CS-HG", "NHG")  # in both experiments, the thesis's Table 3-4 order
TC_LEVELS = ("Low", "Medium")
TC_OF = {"square": "Low", "peg": "Medium"}
NAMES = {
    "time_s": "completion time (s)",
    "path_length_m": "path length (m)",
    "n_ms": "N-MS",
    "aae_deg": "AAE (deg)",
    "rmse_mm": "RMSE (mm)",
}
HIGHER_IS_BETTER = {"n_ms"}

#: the thesis's numbers, as printed (ch. 2, Tables 1-4)
THESIS_T1 = {"time_s": ("6.69", "0.003"), "path_length_m": ("11.01", "0.0002"),
             "n_ms": ("11.24", "< 0.0001")}
THESIS_T2 = {"time_s": ("11.29", "< 0.001"), "path_length_m": ("59.96", "< 0.001"),
             "n_ms": ("5.38", "0.002"), "aae_deg": ("21.89", "< 0.001")}
THESIS_T3 = {  # metric: (TC, HG, interaction), each (F, p)
    "time_s": (("58.22", "< 0.0001"), ("21.09", "< 0.0001"), ("0.34", "0.71")),
    "path_length_m": (("583.62", "< 0.0001"), ("65.28", "< 0.0001"), ("33.89", "< 0.0001")),
    "n_ms": (("8.83", "0.006"), ("14.5", "< 0.0001"), ("1.15", "0.32")),
}
THESIS_T4 = {  # mode: {metric: (F(1,17), p)}
    "HMM-HG": {"time_s": ("93.43", "< 0.001"), "n_ms": ("2.23", "0.14")},
    "CS-HG": {"time_s": ("79.99", "< 0.001"), "n_ms": ("5.85", "0.02")},
    "NHG": {"time_s": ("62.28", "< 0.001"), "n_ms": ("1.14", "0.29")},
}

#: pairwise claims: (task, metric, a, b, relation of a to b: "<" | ">" | "=", where said)
PAIR_CLAIMS = (
    ("square", "time_s", "CS-HG", "NHG", "<", "2.4.4: both HG modes decrease the completion time"),
    ("square", "time_s", "HMM-HG", "NHG", "<", "2.4.4: both HG modes decrease the completion time"),
    ("square", "path_length_m", "CS-HG", "NHG", "<", "2.4.4: ... and path length"),
    ("square", "path_length_m", "HMM-HG", "NHG", "<", "2.4.4: ... and path length"),
    ("square", "n_ms", "NHG", "CS-HG", ">", "2.4.4: without HG subjects move more smoothly"),
    ("square", "n_ms", "NHG", "HMM-HG", ">", "2.4.4: without HG subjects move more smoothly"),
    ("square", "n_ms", "HMM-HG", "CS-HG", ">", "Fig. 3: HMM-HG improves smoothness significantly vs CS-HG"),
    ("peg", "path_length_m", "HCRF-HG", "HMM-HG", "<", "2.5.3: HCRF-HG significantly better than HMM-HG"),
    ("peg", "aae_deg", "HCRF-HG", "HMM-HG", "<", "2.5.3: HCRF-HG significantly better than HMM-HG"),
    ("peg", "time_s", "HCRF-HG", "HMM-HG", "=", "2.5.3: no significant difference"),
    ("peg", "n_ms", "HCRF-HG", "HMM-HG", "=", "2.5.3: no significant difference"),
    ("peg", "n_ms", "HCRF-HG", "CS-HG", ">", "2.5.3: HCRF-HG smoother than CS-HG"),
    ("peg", "path_length_m", "HCRF-HG", "NHG", "<", "2.5.3: HCRF-HG and CS-HG improve path length"),
    ("peg", "path_length_m", "CS-HG", "NHG", "<", "2.5.3: HCRF-HG and CS-HG improve path length"),
    ("peg", "time_s", "HCRF-HG", "NHG", "<", "2.5.3: ... completion time"),
    ("peg", "time_s", "CS-HG", "NHG", "<", "2.5.3: ... completion time"),
    ("peg", "aae_deg", "HCRF-HG", "NHG", "<", "2.5.3: ... and AAE"),
    ("peg", "aae_deg", "CS-HG", "NHG", "<", "2.5.3: ... and AAE"),
    ("peg", "n_ms", "NHG", "CS-HG", ">", "2.5.3: NHG only provides better smoothness"),
    ("peg", "n_ms", "NHG", "HMM-HG", ">", "2.5.3: NHG only provides better smoothness"),
    ("peg", "n_ms", "NHG", "HCRF-HG", ">", "2.5.3: NHG only provides better smoothness"),
)
#: task-complexity claims of Table 4 / 2.5.3: (metric, mode, relation of Medium to Low)
TC_CLAIMS = (
    ("time_s", "HMM-HG", ">"), ("time_s", "CS-HG", ">"), ("time_s", "NHG", ">"),
    ("n_ms", "HMM-HG", "="), ("n_ms", "CS-HG", "<"), ("n_ms", "NHG", "="),
)


# --------------------------------------------------------------------------- data


def subject_cells(records: Sequence[dict], metric: str, modes: Sequence[str],
                  tasks: Sequence[str]) -> tuple[list[str], np.ndarray]:
    """(subjects, (n, modes, tasks) means over trials); NaN where a cell has no trial."""
    return subject_cell_means(records, metric, ("mode", "task"), (modes, tasks), "subject")


def _relation(diff: float, p: float) -> str:
    return "=" if not p < ALPHA else ("<" if diff < 0 else ">")


def verdict(claimed: str, diff: float, p: float) -> str:
    """reproduced / not reproduced / reversed (module docstring)."""
    got = _relation(diff, p)
    if claimed == "=":
        return "reproduced" if got == "=" else "not reproduced"
    if got == claimed:
        return "reproduced"
    return "reversed" if got != "=" else "not reproduced"


def _anova_verdict(thesis_p: str, ours: AnovaResult | None) -> str:
    thesis_sig = thesis_p.startswith("<") or float(thesis_p) < ALPHA
    if ours is None or not np.isfinite(ours.p):
        return "not reproduced"
    return "reproduced" if (ours.p < ALPHA) == thesis_sig else "not reproduced"


# --------------------------------------------------------------------------- tables


def _one_way(records, task: str, modes: Sequence[str], metrics: Sequence[str], thesis: dict):
    """Rows and per-metric (anova, pairs) of one experiment's table."""
    results, rows = {}, []
    for metric in metrics:
        _, y = subject_cells(records, metric, modes, [task])
        y = y[:, :, 0]
        cells = [f"{m:.4g} ± {s:.2g}" for m, s in (mean_se(y[:, j]) for j in range(len(modes)))]
        try:
            anova = rm_anova(y, factor="mode")
            pairs = pairwise_paired_t(y, list(modes), ALPHA, correction="bonferroni")
        except ValueError:
            anova, pairs = None, []
        results[metric] = (anova, pairs)
        sig = ", ".join(f"{p.a}{'<' if p.mean_diff < 0 else '>'}{p.b}" for p in pairs if p.significant)
        f = "n/a" if anova is None else f"F({anova.df_effect},{anova.df_error}) = {anova.f:.2f}"
        pf = "" if anova is None else f"p {format_p(anova.p)} (GG {format_p(anova.p_gg)})"
        th = thesis.get(metric)
        rows.append([NAMES[metric], *cells, f, pf,
                     "—" if th is None else f"F = {th[0]}, p {_p(th[1])}", sig or "none"])
    return rows, results


def _render(title: str, header: Sequence[str], rows: Sequence[Sequence[str]], md: bool) -> str:
    if md:
        lines = [f"### {title}", "", "| " + " | ".join(header) + " |",
                 "|" + "|".join("---" for _ in header) + "|"]
        lines += ["| " + " | ".join(r) + " |" for r in rows]
        return "\n".join(lines) + "\n"
    widths = [max(len(str(c)) for c in col) for col in zip(header, *rows)]
    fmt = "  ".join(f"{{:<{w}}}" for w in widths)
    return "\n".join([title, fmt.format(*header), *(fmt.format(*r) for r in rows)]) + "\n"


def thesis_tables(records: Sequence[dict], modes: Sequence[str], tasks: Sequence[str]):
    """(sections [(title, header, rows)], verdicts [dict]) for the tasks and modes run."""
    sections, verdicts, one_way = [], [], {}
    n = len(dict.fromkeys(r["subject"] for r in records))
    for task, number, wanted, metrics, thesis in (
        ("square", 1, TABLE1_MODES, ("time_s", "path_length_m", "n_ms", "aae_deg", "rmse_mm"), THESIS_T1),
        ("peg", 2, tuple(modes), ("time_s", "path_length_m", "n_ms", "aae_deg", "rmse_mm"), THESIS_T2),
    ):
        use = [m for m in modes if m in wanted] if number == 1 else list(modes)
        if task not in tasks or len(use) < 2:
            continue
        rows, results = _one_way(records, task, use, metrics, thesis)
        one_way[task] = (use, results)
        header = ["metric", *use, "ANOVA (ours)", "p", "thesis", "Bonferroni p < 0.05"]
        sections.append((f"Table {number} -- {task} (TC {TC_OF[task]}), {n} subjects, "
                         f"mean ± SE", header, rows))
        for metric, (th_f, th_p) in thesis.items():
            verdicts.append({"table": number, "effect": f"mode effect on {NAMES[metric]}",
                             "thesis": f"F = {th_f}, p {_p(th_p)}", "ours": _fmt_anova(results[metric][0]),
                             "verdict": _anova_verdict(th_p, results[metric][0])})
    for task, metric, a, b, rel, where in PAIR_CLAIMS:
        if task not in one_way or a not in one_way[task][0] or b not in one_way[task][0]:
            continue
        pairs = one_way[task][1][metric][1]
        pr = next((p for p in pairs if {p.a, p.b} == {a, b}), None)
        if pr is None:
            continue
        diff = pr.mean_diff if pr.a == a else -pr.mean_diff
        verdicts.append({"table": 1 if task == "square" else 2,
                         "effect": f"{NAMES[metric]}: {a} {rel} {b} ({where})",
                         "thesis": rel, "ours": f"{a} - {b} = {diff:.4g}, Bonferroni p {format_p(pr.p_adjusted)}",
                         "verdict": verdict(rel, diff, pr.p_adjusted)})
    common = [m for m in COMMON_MODES if m in modes]
    if set(tasks) >= {"square", "peg"} and len(common) >= 2:
        s3, s4, v = _two_way(records, common, n)
        sections += [s3, s4]
        verdicts += v
    return sections, verdicts


def _fmt_anova(a: AnovaResult | None) -> str:
    return "n/a" if a is None else f"F({a.df_effect},{a.df_error}) = {a.f:.2f}, p {format_p(a.p)}"


def _two_way(records, common: list[str], n: int):
    tasks = ["square", "peg"]
    rows3, rows4, verdicts = [], [], []
    for metric in ("time_s", "path_length_m", "n_ms", "aae_deg", "rmse_mm"):
        _, y = subject_cells(records, metric, common, tasks)
        y = y[np.all(np.isfinite(y), axis=(1, 2))]
        try:
            res = rm_anova_two_way(y, ("HG", "TC"), (common, TC_LEVELS))
            simple = simple_effects(y, ("HG", "TC"), (common, TC_LEVELS), of=1, correction="holm")
            cells = [y[:, j, k] for j in range(len(common)) for k in range(2)]
            names = [f"{m}-{lv}" for m in common for lv in TC_LEVELS]
            tukey = tukey_hsd(cells, names, ALPHA)
        except ValueError:
            continue
        thesis3 = THESIS_T3.get(metric)
        for label, eff, idx in (("TC", res.b, 0), ("HG modes", res.a, 1), ("interaction", res.interaction, 2)):
            th = "—" if thesis3 is None else f"F = {thesis3[idx][0]}, p {_p(thesis3[idx][1])}"
            rows3.append([NAMES[metric], label, f"F({eff.df_effect},{eff.df_error}) = {eff.f:.2f}",
                          f"p {format_p(eff.p)} (GG {format_p(eff.p_gg)})", th])
            if thesis3 is not None:
                verdicts.append({"table": 3, "effect": f"{label} effect on {NAMES[metric]}",
                                 "thesis": th, "ours": _fmt_anova(eff),
                                 "verdict": _anova_verdict(thesis3[idx][1], eff)})
        for j, mode in enumerate(common):
            se = next(s for s in simple if s.level == mode)
            diff = float(np.mean(y[:, j, 1] - y[:, j, 0]))
            tk = next(t for t in tukey if {t.a, t.b} == {f"{mode}-Low", f"{mode}-Medium"})
            th = THESIS_T4.get(mode, {}).get(metric)
            rows4.append([NAMES[metric], f"{mode}-Med & {mode}-Low", f"{diff:+.4g}",
                          f"F({se.anova.df_effect},{se.anova.df_error}) = {se.anova.f:.2f}",
                          f"p {format_p(se.p_adjusted)}", f"p {format_p(tk.p)}",
                          "—" if th is None else f"F(1,17) = {th[0]}, p {_p(th[1])}"])
        for m_, mode, rel in TC_CLAIMS:
            if m_ != metric or mode not in common:
                continue
            j = common.index(mode)
            se = next(s for s in simple if s.level == mode)
            diff = float(np.mean(y[:, j, 1] - y[:, j, 0]))
            verdicts.append({"table": 4, "effect": f"{NAMES[metric]}: Medium {rel} Low in {mode}",
                             "thesis": rel, "ours": f"Medium - Low = {diff:.4g}, Holm p {format_p(se.p_adjusted)}",
                             "verdict": verdict(rel, diff, se.p_adjusted)})
    s3 = (f"Table 3 -- two-way repeated-measures ANOVA, HG mode ({', '.join(common)}) x TC "
          f"(Low = square, Medium = peg), {n} subjects",
          ["metric", "effect", "ours", "p", "thesis"], rows3)
    s4 = (f"Table 4 -- TC at each HG mode: simple effect (Holm over modes) and Tukey HSD p "
          f"among the {2 * len(common)} cells", ["metric", "comparison", "Medium - Low",
                                                 "simple effect", "p (Holm)", "p (Tukey)", "thesis"],
          rows4)
    return s3, s4, verdicts


def _p(text: str) -> str:
    return text if text.startswith("<") else f"= {text}"


def write_thesis_tables(records: Sequence[dict], modes: Sequence[str], tasks: Sequence[str],
                        out_dir: str | Path) -> list[dict]:
    """Write ``thesis_tables.txt`` and ``thesis_tables.md``; return the verdicts."""
    out = Path(out_dir)
    sections, verdicts = thesis_tables(records, modes, tasks)
    vrows = [[str(v["table"]), v["effect"], v["thesis"], v["ours"], v["verdict"]] for v in verdicts]
    vsec = ("Thesis effects: reproduced / not reproduced / reversed",
            ["table", "effect", "thesis", "ours", "verdict"], vrows)
    for md, name in ((False, "thesis_tables.txt"), (True, "thesis_tables.md")):
        (out / name).write_text("\n".join(_render(t, h, r, md) for t, h, r in [*sections, vsec]))
    return verdicts
