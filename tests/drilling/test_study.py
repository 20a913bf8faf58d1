"""The simulated chapter 3 study: config validation and the CI-size run (configs/experiments/ch3_small.yaml)."""

from __future__ import annotations

import csv
import json
from pathlib import Path

import pytest

from lbg_net.errors import ConfigError
from lbg_net.study.runner import load_study

SMALL = Path(__file__).resolve().parents[2] / "configs" / "experiments" / "ch3_small.yaml"
FULL = SMALL.with_name("ch3.yaml")


def test_both_configs_load():
    for path in (SMALL, FULL):
        module, config = load_study(path)
        assert module.__name__ == "lbg_net.study.ch3"
        assert config.expert_hidden == 9 and config.resident_hidden == 12
    _, full = load_study(FULL)
    assert (full.experts, full.residents_lbg, full.residents_ng, full.trials) == (5, 7, 7, 3)


def test_bad_config_names_the_key(tmp_path):
    bad = tmp_path / "bad.yaml"
    bad.write_text("study: ch3\nexperts: 0\n")
    with pytest.raises(ConfigError) as err:
        load_study(bad)
    assert "experts" in str(err.value)
    bad.write_text("study: ch3\npath: femur\n")
    with pytest.raises(ConfigError) as err:
        load_study(bad)
    assert "path" in str(err.value)
    bad.write_text("study: ch3\ncompare_options: [max/whatever]\n")
    with pytest.raises(ConfigError) as err:
        load_study(bad)
    assert "compare_options" in str(err.value) and "max/whatever" in str(err.value)
    bad.write_text("study: ch3\nsimilarity: label\n")
    with pytest.raises(ConfigError) as err:
        load_study(bad)
    assert "similarity" in str(err.value)


def test_a_pretest_cohort_drawing_the_arms_people_is_refused_by_name(tmp_path):
    """pretest_seed = seed: the P-E / P-R cohort would be the E-NG / R-NG people, who also
    train the HCRFs: the config is refused naming the file and the key (nothing run)."""
    bad = tmp_path / "overlap.yaml"
    bad.write_text("study: ch3\nseed: 4\nms_range: pretest\npretest_seed: 4\n")
    with pytest.raises(ConfigError, match=r"overlap\.yaml: pretest_seed: the pretest cohort shares \d+ people with "
                                          r"study arm E-NG \(trains the expert HCRF\)"):
        load_study(bad)
    bad.write_text("study: ch3\nseed: 4\ncompare_options: [none, max/pretest]\npretest_seed: 4\n")
    with pytest.raises(ConfigError, match="pretest_seed"):
        load_study(bad)
    bad.write_text("study: ch3\nseed: 4\nms_range: pretest\npretest_residents: 0\n")
    with pytest.raises(ConfigError, match="pretest_residents"):
        load_study(bad)
    bad.write_text("study: ch3\nseed: 4\nms_range: pretest\n")
    _, config = load_study(bad)  # pretest_seed 1000: other people
    from lbg_net.study.ch3 import PRETEST, _ids
    ids = _ids(config, PRETEST)
    assert len(ids["people"]) == config.pretest_experts + config.pretest_residents


def test_the_shipped_configs_are_the_thesis_method():
    """Eq. 15-17 as printed, with MS_min by the thesis's pretest recipe (issue 24; the
    printed MS_min -2500 stays as the `max/thesis` option) and the Phantom's mm."""
    for path in (SMALL, FULL):
        _, config = load_study(path)
        assert (config.similarity, config.ms_range, config.ms_min, config.ms_max) == ("max", "pretest", -2500.0, 0.0)
        assert config.feature_units == "mm" and "max/thesis" in config.compare_options
        assert (config.k_min, config.k_max, config.smoothing, config.window) == (0.0, 250.0, 3, 5)
        assert (config.discrimination, config.cross_validation) == ("label_vote", "trial")


@pytest.mark.slow
@pytest.mark.timeout(1800)
def test_small_study_writes_every_table_column(small_study):
    result, table, out = small_study("ch3")  # SMALL, run once a session
    assert result.design == "between" and result.posthoc == "tukey"
    header = table.splitlines()[1]
    for column in ("Metric", "Mean±SE E-NG", "Mean±SE R-LbG", "Mean±SE R-NG", "F(df1,df2)", "p",
                   "significant pairs"):
        assert column in header
    rows = {line.split("|")[0].strip(): line for line in table.splitlines()[3:] if "|" in line}
    assert set(rows) == {"time_s", "rmse_mm", "temperature_c"}
    for line in rows.values():
        assert "F(2," in line  # one-way ANOVA over the three groups ran
    with open(out / "trials.csv") as fh:
        trials = list(csv.DictReader(fh))
    assert len(trials) == 3 * 2 * 1  # 3 groups x 2 subjects x 1 trial
    assert {r["mode"] for r in trials} == {"E-NG", "R-LbG", "R-NG"}
    # the pretest range guides: K within eq. 17's [0, 250] N/m and above the printed range's
    # ceiling (eq. 15 is a log posterior >= -ln 5, so [-2500, 0] gives K <= 0.161 N/m)
    assert all(0.161 < float(r["mean_gain_n_m"]) <= 250.0 for r in trials if r["mode"] == "R-LbG")
    assert all(float(r["mean_gain_n_m"]) == 0 for r in trials if r["mode"] != "R-LbG")
    pretest = json.loads((out / "training.json").read_text())["pretest"]["max"]
    assert pretest["ms_max"] == 0.0 and pretest["ms_min"] == pretest["threshold"] < 0.0
    for name in ("table.txt", "time_s.png", "rmse_mm.png", "temperature_c.png", "recognition.txt",
                 "discrimination.txt", "thesis_comparison.md", "expert_hcrf.npz", "resident_hcrf.npz",
                 "options/table.txt", "options/trials.csv"):
        assert (out / name).stat().st_size > 0
    summary = json.loads((out / "summary.json").read_text())
    assert 0.0 <= summary["discrimination_rate"] <= 1.0
    options = summary["options"]
    assert set(options) == {"max/pretest", "none", "zero_gain", "max/thesis"}
    # the negative control: the guidance pipeline with K_max = 0 is exactly no guidance
    for metric in ("time_s", "rmse_mm", "temperature_c"):
        assert options["zero_gain"][metric] == options["none"][metric]
    assert 0 < options["max/thesis"]["mean_gain_n_m"] <= 0.161  # the printed range: nearly inert
    comparison = (out / "thesis_comparison.md").read_text()
    assert comparison.count("| time_s |") == 4 and "R-LbG vs R-NG" in comparison
    for level in ("expert", "resident"):
        rec = summary["recognition"][level]
        assert sum(map(sum, rec["confusion"])) > 0
        assert all(0.0 <= v <= 1.0 for v in rec["rates"].values())
    print(f"\n{table}\n{(out / 'recognition.txt').read_text().splitlines()[2:5]}\n"
          f"discrimination {summary['discrimination_rate']:.2f}")

