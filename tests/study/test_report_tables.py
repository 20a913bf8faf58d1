"""The report's tables from per-trial records: the two-way tables against pingouin on the
trial-averaged data (through the CSV, so rounding is checked too), listwise deletion,
the Markdown layout, Holm/Tukey in pairs.csv, and byte-identical repeat writes."""

from __future__ import annotations

import csv

import numpy as np
import pandas as pd
import pingouin as pg
import pytest
from statsmodels.stats.multitest import multipletests

from lbg_net.study.report import summarize, summarize_two_way, write_outputs

MODES = ["NHG", "CS-HG", "HMM-HG"]
TASKS = ["square", "peg"]
CSV_REL = 1e-9  # CSV cells carry 10 significant digits


def trials(seed=0, n=10, reps=2, interaction=0.0):
    """Per-trial records: 2 trials per subject and cell, subject offsets, mode and task effects."""
    rng = np.random.default_rng(seed)
    rows = []
    for s in range(n):
        offset = rng.normal(0, 3)
        for k, task in enumerate(TASKS):
            for j, mode in enumerate(MODES):
                for rep in range(reps):
                    rows.append({"subject": f"s{s:02d}", "mode": mode, "task": task, "trial": rep,
                                 "time_s": 40 + 8 * k - 3 * j + interaction * j * k + offset
                                 + rng.normal(0, 2 + 2 * k)})
    return rows


def read(path):
    with open(path) as fh:
        return list(csv.DictReader(fh))


def averaged(rows):
    return pd.DataFrame(rows).groupby(["subject", "mode", "task"], as_index=False)["time_s"].mean()


def test_two_way_csv_matches_pingouin_on_the_averaged_trials(tmp_path):
    rows = trials(interaction=1.5)
    write_outputs(rows, ["time_s"], tmp_path, modes=MODES, posthoc="holm", second_factor="task",
                  second_levels=TASKS)
    ref = pg.rm_anova(averaged(rows), dv="time_s", within=["mode", "task"], subject="subject",
                      detailed=True)
    got = read(tmp_path / "anova2.csv")
    assert [r["effect"] for r in got] == ["mode", "task", "mode x task"]
    for r, (_, e) in zip(got, ref.iterrows()):
        assert (int(r["df1"]), int(r["df2"]), int(r["n"])) == (e["ddof1"], e["ddof2"], 10)
        for ours, theirs in (("F", "F"), ("p", "p_unc"), ("eps_gg", "eps"), ("p_gg", "p_GG_corr"),
                             ("ss_effect", "SS")):
            assert float(r[ours]) == pytest.approx(e[theirs], rel=CSV_REL)
        if r["effect"] != "task":
            assert float(r["mauchly_w"]) == pytest.approx(e["W_spher"], rel=CSV_REL)
            assert float(r["mauchly_p"]) == pytest.approx(e["p_spher"], rel=CSV_REL)
    pairs = pg.pairwise_tests(averaged(rows), dv="time_s", within=["mode", "task"],
                              subject="subject", padjust="holm")
    pairs = pairs[pairs["Contrast"] == "mode * task"].set_index("mode")
    simple = read(tmp_path / "simple_effects.csv")
    assert [r["level"] for r in simple] == MODES
    for r in simple:
        ref_row = pairs.loc[r["level"]]
        assert float(r["F"]) == pytest.approx(ref_row["T"] ** 2, rel=CSV_REL)
        assert float(r["p_adjusted"]) == pytest.approx(ref_row["p_corr"], rel=CSV_REL)
    cells = read(tmp_path / "cells.csv")
    means = averaged(rows).groupby(["mode", "task"])["time_s"].agg(["mean", "sem"])
    for r in cells:
        assert float(r["mean"]) == pytest.approx(means.loc[(r["mode"], r["task"]), "mean"], rel=CSV_REL)
        assert float(r["se"]) == pytest.approx(means.loc[(r["mode"], r["task"]), "sem"], rel=CSV_REL)


def test_per_level_one_way_tables_match_pingouin(tmp_path):
    rows = trials(seed=1)
    write_outputs(rows, ["time_s"], tmp_path, modes=MODES, second_factor="task")
    got = {r["task"]: r for r in read(tmp_path / "anova.csv")}
    assert set(got) == set(TASKS)
    for task in TASKS:
        df = averaged([r for r in rows if r["task"] == task])
        ref = pg.rm_anova(df, dv="time_s", within="mode", subject="subject", correction=True)
        assert float(got[task]["F"]) == pytest.approx(ref["F"].iloc[0], rel=CSV_REL)
        assert float(got[task]["p_gg"]) == pytest.approx(ref["p_GG_corr"].iloc[0], rel=CSV_REL)
        assert float(got[task]["mauchly_w"]) == pytest.approx(ref["W_spher"].iloc[0], rel=CSV_REL)


def test_subject_missing_a_cell_is_left_out_and_named():
    rows = [r for r in trials() if not (r["subject"] == "s03" and r["mode"] == "CS-HG"
                                        and r["task"] == "peg")]
    (s,) = summarize_two_way(rows, ["time_s"], "task", MODES, TASKS)
    assert s.anova.n == 9 and "s03" in s.note and "left out 1 subject" in s.note
    cell = next(c for c in s.cells if c.levels == ("CS-HG", "peg"))
    assert cell.n == 9 and next(c for c in s.cells if c.levels == ("NHG", "peg")).n == 10
    (one,) = summarize_two_way(trials(n=1), ["time_s"], "task", MODES, TASKS)
    assert one.anova is None and "needs >= 2 subjects (got 1)" in one.note


def test_markdown_layout(tmp_path):
    files = write_outputs(trials(), ["time_s"], tmp_path, modes=MODES, title="Chapter 2 (sim)",
                          second_factor="task", second_levels=TASKS)
    md = (tmp_path / "table.md").read_text()
    assert md.startswith("# Chapter 2 (sim)\n")
    assert md.index("## task = square") < md.index("## task = peg") < md.index(
        "Two-way repeated-measures ANOVA: mode x task") < md.index("Simple effects of task")
    header = next(line for line in md.splitlines() if line.startswith("| Metric | Mean±SE NHG"))
    for column in ("F(df1,df2)", "ε_GG", "p_GG", "ε_HF", "p_HF", "Mauchly W (p)"):
        assert f"| {column} |" in header
    assert "| time_s | task | F(1,9) = " in md and "| time_s | mode x task | F(2,18) = " in md
    assert "| time_s | square & peg at mode = CS-HG | F(1,9) = " in md
    assert files.text == (tmp_path / "table.txt").read_text()
    assert "Chapter 2 (sim) — task = peg" in files.text


def test_between_design_has_no_sphericity_columns_and_tukey_q(tmp_path):
    rows = [r for r in trials(seed=2) if r["task"] == "square"]
    for r in rows:  # one subject per mode: a between-subject design
        r["subject"] = f"{r['subject']}-{r['mode']}"
    write_outputs(rows, ["time_s"], tmp_path, modes=MODES, design="between", posthoc="tukey")
    md = (tmp_path / "table.md").read_text()
    assert "ε_GG" not in md and "Tukey" in md
    pairs = read(tmp_path / "pairs.csv")
    assert all(p["method"] == "Tukey-Kramer" for p in pairs)
    assert all(float(p["ci_low"]) < float(p["mean_diff"]) < float(p["ci_high"]) for p in pairs)
    with pytest.raises(ValueError, match="a second factor \\('task'\\) needs design='repeated'"):
        write_outputs(rows, ["time_s"], tmp_path, design="between", second_factor="task")


def test_holm_pairs_in_the_summary():
    (s,) = summarize(trials(seed=3), ["time_s"], modes=MODES, posthoc="holm")
    raw = [p.p for p in s.pairs]
    assert [p.p_adjusted for p in s.pairs] == pytest.approx(multipletests(raw, method="holm")[1])
    assert all(p.method == "paired t, Holm" for p in s.pairs)


def test_missing_factor_column_names_the_record():
    rows = trials(n=3)
    del rows[4]["task"]
    with pytest.raises(ValueError, match="record 4 has no 'task'"):
        summarize_two_way(rows, ["time_s"], "task")


def test_repeat_writes_are_byte_identical(tmp_path):
    rows = trials(seed=4)
    a = write_outputs(rows, ["time_s"], tmp_path / "a", modes=MODES, second_factor="task")
    b = write_outputs(rows, ["time_s"], tmp_path / "b", modes=MODES, second_factor="task")
    assert [p.name for p in a.tables + a.plots] == [p.name for p in b.tables + b.plots]
    for pa, pb in zip(a.tables + a.plots, b.tables + b.plots):
        assert pa.read_bytes() == pb.read_bytes(), pa.name
    png = (tmp_path / "a" / "time_s_interaction.png").read_bytes()
    assert b"Software" not in png and b"tEXt" not in png  # no version/date metadata
