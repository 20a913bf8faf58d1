"""Largest relative deviation of lbg_net.study.stats from pingouin and statsmodels over 60
random designs (the figures in docs/statistics.md).

    python tests/study/crosscheck_deviations.py
"""

import sys
import warnings
from pathlib import Path

import numpy as np, pandas as pd, pingouin as pg
from statsmodels.stats.anova import AnovaRM
from statsmodels.stats.multitest import multipletests
from statsmodels.sandbox.stats.multicomp import MultiComparison

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))  # tests/, for study.oracles
from study.oracles import long_frame, two_way_design
from lbg_net.study import stats as S

warnings.filterwarnings("ignore")
worst = {}


def rec(name, ours, ref):
    ours, ref = np.atleast_1d(np.asarray(ours, float)), np.atleast_1d(np.asarray(ref, float))
    d = np.max(np.abs(ours - ref) / np.maximum(np.abs(ref), 1e-300))
    worst[name] = max(worst.get(name, 0.0), float(d))


rng = np.random.default_rng(123)
for trial in range(60):
    n = int(rng.integers(6, 25))
    a = int(rng.integers(2, 5))
    b = int(rng.integers(2, 5))
    scales = rng.uniform(0.5, 4.0, b)
    y = two_way_design(trial, n, a, b, interaction=float(rng.uniform(0, 1)), scale_b=scales)
    df = long_frame(y)
    res = S.rm_anova_two_way(y)
    t = pg.rm_anova(df, dv="y", within=["A", "B"], subject="s", detailed=True)
    sm = AnovaRM(df, "y", "s", within=["A", "B"]).fit().anova_table
    wide = df.pivot_table(index="s", columns=["A", "B"], values="y")
    hf = [
        pg.epsilon(df, dv="y", within="A", subject="s", correction="hf"),
        pg.epsilon(df, dv="y", within="B", subject="s", correction="hf"),
        pg.epsilon(wide, correction="hf"),
    ]
    for e, (_, r), src, h in zip(res.effects, t.iterrows(), ("A", "B", "A:B"), hf):
        rec("2way F vs pingouin", e.f, r["F"])
        rec("2way p vs pingouin", e.p, r["p_unc"])
        rec("2way F vs statsmodels", e.f, sm.loc[src, "F Value"])
        rec("2way p vs statsmodels", e.p, sm.loc[src, "Pr > F"])
        rec("GG epsilon", e.epsilon_gg, r["eps"])
        rec("p_GG", e.p_gg, r["p_GG_corr"])
        rec("HF epsilon", e.epsilon_hf, h)
        if e.df_effect > 1 and e.mauchly is not None:
            rec("Mauchly W", e.mauchly.w, r["W_spher"])
            rec("Mauchly p", e.mauchly.p, r["p_spher"])
    # one-way
    y1 = y[:, :, 0] * rng.uniform(0.5, 3, a)
    d1 = long_frame(y1)
    o = S.rm_anova(y1)
    r1 = pg.rm_anova(d1, dv="y", within="A", subject="s", correction=True)
    rec("1way F vs pingouin", o.f, r1["F"].iloc[0])
    rec("1way p vs pingouin", o.p, r1["p_unc"].iloc[0])
    if a > 2:
        rec("GG epsilon", o.epsilon_gg, r1["eps"].iloc[0])
        rec("p_GG", o.p_gg, r1["p_GG_corr"].iloc[0])
        rec("Mauchly W", o.mauchly.w, r1["W_spher"].iloc[0])
        rec("Mauchly p", o.mauchly.p, r1["p_spher"].iloc[0])
    # simple effects
    se = S.simple_effects(y[:, :, :2], of=1, correction="holm")
    dd = long_frame(y[:, :, :2], ("f", "g"))
    pt = pg.pairwise_tests(dd, dv="y", within=["f", "g"], subject="s", padjust="holm")
    pt = pt[pt["Contrast"] == "f * g"]
    rec("simple effect F (=T^2) vs pingouin", [s.anova.f for s in se], pt["T"].to_numpy() ** 2)
    rec("simple effect Holm p vs pingouin", [s.p_adjusted for s in se], pt["p_corr"])
    # holm
    p = rng.uniform(0, 0.2, 6)
    rec("Holm vs statsmodels", S.holm(p), multipletests(p, method="holm")[1])
    pp = S.pairwise_paired_t(y1, correction="holm")
    rp = pg.pairwise_tests(d1, dv="y", within="A", subject="s", padjust="holm")
    if a > 2:
        rec("paired t Holm p vs pingouin", [q.p_adjusted for q in pp], rp["p_corr"])
    # tukey
    sizes = rng.integers(3, 12, a + 1)
    groups = [rng.normal(m, 1, k) for m, k in zip(rng.uniform(0, 2, a + 1), sizes)]
    tk = S.tukey_hsd(groups)
    vals = np.concatenate(groups)
    tags = np.repeat([f"g{i}" for i in range(len(groups))], sizes)
    mc = MultiComparison(vals, tags).tukeyhsd()
    rec("Tukey p vs statsmodels", [q.p for q in tk], mc.pvalues)
    rec("Tukey CI vs statsmodels", [[-q.ci_high, -q.ci_low] for q in tk], mc.confint)
    pt2 = pg.pairwise_tukey(pd.DataFrame({"y": vals, "g": tags}), dv="y", between="g")
    rec("Tukey p vs pingouin", [q.p for q in tk], pt2["p_tukey"])
for k, v in worst.items():
    print(f"{k:40s} {v:.1e}")
