"""Thesis Table 7 beside a simulated chapter 4 study, effect by effect.

Every effect the thesis states (4.3.3) is marked *reproduced* (same direction,
Bonferroni p < 0.05 here; or, for a difference the thesis found not
significant, not significant here either), *not reproduced* (with the
direction seen) or *reversed* (significant here in the other direction).
"""

from __future__ import annotations

from collections.abc import Sequence

from lbg_net.study.report import summarize
from lbg_net.study.stats import format_p

ALPHA = 0.05

#: Table 7: metric here -> (thesis name, [(mode, mean, SE)], F(2,19), p as printed)
TABLE7 = {
    "obstacles_hit_pct": ("NC (%)", [("NG", 55.50, 3.24), ("SG-VIC", 41.00, 2.39), ("MG-VIC", 34.00, 1.97)],
                          17.91, "< 0.001"),
    "time_s": ("TC (s)", [("NG", 66.09, 5.06), ("SG-VIC", 57.29, 5.83), ("MG-VIC", 49.56, 2.84)], 3.02, "0.04"),
    "closeness_m": ("AC (m)", [("NG", 0.43, 0.014), ("SG-VIC", 0.42, 0.010), ("MG-VIC", 0.38, 0.007)], 6.67, "0.002"),
}

#: what 4.3.3 states per pair (a vs b): "lower" = a significantly lower than b, "n.s." = no significant difference
CLAIMS = {
    ("obstacles_hit_pct", "SG-VIC", "NG"): "lower", ("obstacles_hit_pct", "MG-VIC", "NG"): "lower",
    ("obstacles_hit_pct", "MG-VIC", "SG-VIC"): "n.s.",
    ("time_s", "MG-VIC", "NG"): "lower", ("time_s", "SG-VIC", "NG"): "n.s.", ("time_s", "MG-VIC", "SG-VIC"): "n.s.",
    ("closeness_m", "MG-VIC", "NG"): "lower", ("closeness_m", "MG-VIC", "SG-VIC"): "n.s.",
}


def verdict(claim: str, diff: float, p: float, alpha: float = ALPHA) -> str:
    """``claim`` ("lower" or "n.s.") against a difference a − b and its adjusted p."""
    significant = p < alpha
    here = "lower" if diff < 0 else "higher" if diff > 0 else "no difference"
    if claim == "n.s.":
        return "reproduced (n.s.)" if not significant else f"not reproduced (significantly {here} here)"
    if significant:
        return "reproduced" if diff < 0 else "reversed"
    return f"not reproduced ({here}, n.s.)"


def thesis_comparison(records: Sequence[dict], modes: Sequence[str]) -> str:
    """Markdown: Table 7 and ours side by side, then the verdict on every stated effect."""
    ours = {s.metric: s for s in summarize(records, list(TABLE7), modes, "repeated", "bonferroni", ALPHA)}
    lines = ["# Thesis Table 7 vs this simulated study", "",
             "| metric | source | " + " | ".join(modes) + " | F | p |", "|---|---|" + "---|" * (len(modes) + 2)]
    for metric, (name, cells, f, p) in TABLE7.items():
        th = {m: f"{mean:g} ± {se:g}" for m, mean, se in cells}
        lines.append(f"| {name} | thesis | " + " | ".join(th.get(m, "") for m in modes) + f" | F(2,19) = {f} | {p} |")
        s = ours[metric]
        here = " | ".join(f"{ms.mean:.3g} ± {ms.se:.2g}" for ms in s.modes)
        test = (f"F({s.anova.df_effect},{s.anova.df_error}) = {s.anova.f:.2f} | {format_p(s.anova.p).lstrip('= ')}"
                if s.anova is not None else f"n/a | {s.note}")
        lines.append(f"| {metric} | here | {here} | {test} |")
    lines += ["", "| effect (thesis 4.3.3) | thesis | here: difference, Bonferroni p | verdict |", "|---|---|---|---|"]
    for metric, (name, _, _, _) in TABLE7.items():
        s = ours[metric]
        omnibus = "n/a" if s.anova is None else (
            "reproduced" if s.anova.p < ALPHA else "not reproduced (n.s.)")
        p_txt = "n/a" if s.anova is None else format_p(s.anova.p).lstrip("= ")
        lines.append(f"| {name}: modes differ (ANOVA) | p {TABLE7[metric][3]} | p {p_txt} | {omnibus} |")
        pairs = {(pr.a, pr.b): pr for pr in s.pairs} | {(pr.b, pr.a): pr for pr in s.pairs}
        for (m, a, b), claim in CLAIMS.items():
            if m != metric or (a, b) not in pairs:
                continue
            pr = pairs[(a, b)]
            diff = pr.mean_diff if (pr.a, pr.b) == (a, b) else -pr.mean_diff
            lines.append(f"| {name}: {a} vs {b} | {'lower' if claim == 'lower' else 'no significant difference'} | "
                         f"{diff + 0.0:+.3g}, p {format_p(pr.p_adjusted).lstrip('= ')} | {verdict(claim, diff, pr.p_adjusted)} |")
    return "\n".join(lines) + "\n"
