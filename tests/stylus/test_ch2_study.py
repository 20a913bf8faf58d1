"""The chapter 2 study end to end (tiny): both tasks, every mode and metric, the runner's
per-task and two-way tables, the thesis-form Tables 1-4 with verdicts; models trained in
the run and cached, or taken from models_dir."""

import csv
import json
import shutil

import pytest
import yaml

from lbg_net.errors import ConfigError
from lbg_net.study.ch2 import CONTROL_METRICS
from lbg_net.study.runner import CONFIG_COPY, load_study, run_study

MODES = ("NHG", "CS-HG", "HMM-HG", "HCRF-HG")


def write(tmp_path, **body):
    data = {
        "study": "ch2",
        "subjects": 2,
        "tasks": ["square", "peg"],
        "square_side_m": 0.03,
        "skill_high": 0.3,
        "max_time_s": 4.0,
        **body,
    }
    path = tmp_path / "ch2_tiny.yaml"
    path.write_text(yaml.safe_dump(data))
    return path


def test_small_study_writes_every_table(tmp_path, tiny_models):
    result, table, out = run_study(
        write(tmp_path, models_dir=str(tiny_models), passivity="none", tank_arm=True, tank="device"),
        tmp_path / "out", quiet=True)
    # the tank arm: every guided mode again with the stylus tank, paired on the same noise,
    # reported apart (trials.csv holds the study's modes only)
    arm = (out / "tank_arm.txt").read_text().splitlines()
    assert len(arm) == 1 + 3 * 6 and all(line.endswith("(4 pairs)") for line in arm[1:]), arm
    assert "E(0) = E_max = 49.05 mJ, refill 0 W" in arm[0]  # the device-sized strict tank (F²/K_max)
    assert {line.split()[0] for line in arm[1:]} == {"CS-HG", "HMM-HG", "HCRF-HG"}
    assert result.design == "repeated" and result.second_factor == "task"
    assert result.modes == MODES
    with open(out / "trials.csv") as f:
        rows = list(csv.DictReader(f))
    assert len(rows) == 2 * 2 * 4
    assert {(r["task"], r["mode"]) for r in rows} == {(t, m) for t in ("square", "peg") for m in MODES}
    assert {r["complexity"] for r in rows if r["task"] == "peg"} == {"Medium"}
    nms = [float(r["n_ms"]) for r in rows]
    assert min(nms) >= 0.0 and max(nms) <= 1.0 and min(nms) == 0.0  # normalised over the study
    cs = [float(r["mean_stiffness_n_m"]) for r in rows if r["mode"] == "CS-HG"]
    assert cs == pytest.approx([118.0] * 4)
    thesis = (out / "thesis_tables.txt").read_text()
    for title in ("Table 1", "Table 2", "Table 3", "Table 4", "Thesis effects"):
        assert title in thesis
    assert "HCRF-HG" not in thesis.split("Table 2")[0]  # Table 1: the thesis's three modes
    summary = json.loads((out / "summary.json").read_text())
    verdicts = summary["thesis_effects"]
    assert {v["table"] for v in verdicts} == {1, 2, 3, 4}
    assert {v["verdict"] for v in verdicts} <= {"reproduced", "not reproduced", "reversed"}
    assert set(summary["mean_stiffness_n_m"]) == {f"{t}/{m}" for t in ("square", "peg") for m in MODES}


def test_config_errors(tmp_path):
    with pytest.raises(ConfigError, match="modes"):
        load_study(write(tmp_path, modes=["NHG", "BEST-HG"]))
    with pytest.raises(ConfigError, match="models_dir"):
        load_study(write(tmp_path, models_dir=str(tmp_path)))
    with pytest.raises(ConfigError, match="subjects"):
        load_study(write(tmp_path, subjects=1))
    with pytest.raises(ConfigError, match="tasks"):
        load_study(write(tmp_path, tasks=["square", "square"]))
    with pytest.raises(ConfigError, match="arrival_tolerance_m"):
        load_study(write(tmp_path, arrival_tolerance_m=0.0))
    with pytest.raises(ConfigError, match="next_gesture"):
        load_study(write(tmp_path, next_gesture="sometimes"))


@pytest.mark.slow
@pytest.mark.timeout(1800)
def test_shipped_small_config_trains_in_the_run_and_caches(small_study, tmp_path):
    _, _, first = small_study("ch2")  # configs/experiments/ch2_small.yaml, run once a session
    # the negative control: HMM-HG with the gain range [0, 0] on NHG's noise is NHG, exactly
    config = yaml.safe_load((first / CONFIG_COPY).read_text())
    pairs = config["subjects"] * len(config["tasks"]) * config["trials"]
    control = (first / "negative_control.txt").read_text().splitlines()
    assert f"{pairs} paired trials" in control[0], control[0]   # subjects x tasks x trials
    assert len(control) == 1 + len(CONTROL_METRICS) and all(line.endswith("max |difference| = 0") for line in control[1:]), control
    assert json.loads((first / "models" / "training.json").read_text())["config"]["n_iter"] == 5  # trained in the run
    out = tmp_path / "out"
    shutil.copytree(first, out)  # the shared run stays as it is; copy2 keeps the mtimes
    stamp = (out / "models" / "training.json").stat().st_mtime_ns
    # the same training section, fewer trials: a second run must reuse the models, not retrain
    again = yaml.safe_load((first / CONFIG_COPY).read_text())
    again.update(subjects=2, tasks=["square"], modes=["HMM-HG", "HCRF-HG"])
    (tmp_path / "again.yaml").write_text(yaml.safe_dump(again))
    (out / "preregistration.json").unlink()   # another study into the folder: a new pre-registration
    run_study(tmp_path / "again.yaml", out, quiet=True)
    assert (out / "models" / "training.json").stat().st_mtime_ns == stamp  # cached, not retrained
    # ... and the cached models drive exactly as in the first run (n_ms is normalised over a study)
    def learned_trials(folder):
        with open(folder / "trials.csv") as f:
            return [{k: v for k, v in r.items() if k != "n_ms"} for r in csv.DictReader(f)
                    if r["task"] == "square" and r["mode"] in ("HMM-HG", "HCRF-HG") and r["subject"] in ("s01", "s02")]
    assert len(learned_trials(out)) == 4 and learned_trials(out) == learned_trials(first)


def test_the_tank_arm_needs_the_thesis_renderer(tmp_path):
    bad = tmp_path / "ch2_tank.yaml"
    bad.write_text("study: ch2\npassivity: tank\ntank_arm: true\n")
    with pytest.raises(ConfigError, match=r"ch2_tank\.yaml: tank_arm: .*use passivity: none"):
        load_study(bad)
