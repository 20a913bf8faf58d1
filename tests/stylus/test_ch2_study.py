"""The chapter 2 study end to end (tiny): both tasks, every mode and metric, the runner's
per-task and two-way tables, the thesis-form Tables 1-4 with verdicts; models trained in
the run and cached, or taken from models_dir."""

import csv
import json

import pytest
import yaml

from lbg_net.errors import ConfigError
from lbg_net.study.runner import load_study, run_study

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
        write(tmp_path, models_dir=str(tiny_models)), tmp_path / "out", quiet=True
    )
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
def test_shipped_small_config_trains_in_the_run_and_caches(tmp_path):
    from pathlib import Path

    config = Path(__file__).parents[2] / "configs" / "experiments" / "ch2_small.yaml"
    out = tmp_path / "out"
    run_study(config, out, quiet=True)
    stamp = (out / "models" / "training.json").stat().st_mtime_ns
    run_study(config, out, quiet=True)
    assert (out / "models" / "training.json").stat().st_mtime_ns == stamp  # cached, not retrained
