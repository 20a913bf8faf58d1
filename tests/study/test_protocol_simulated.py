"""The simulated executor gives a protocol trial the chapter study's trial: the same person,
seed and record as `lbg-net experiment` for that subject, mode and repetition (whatever
order the protocol runs them in), and the report reads the store with the study's code.
Chapter 3: the guided group's models are trained once on the unguided groups' own drills,
which therefore run first."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import pytest
import yaml

from lbg_net.errors import ConfigError
from lbg_net.study import ch2, ch3
from lbg_net.study.protocol.analysis import report
from lbg_net.study.protocol.schedule import run_order, schedule_for
from lbg_net.study.protocol.schema import load_protocol
from lbg_net.study.protocol.session import LinePrompter, run_session
from lbg_net.study.protocol.simulated import simulated_executor
from lbg_net.study.protocol.store import ResultsStore
from lbg_net.study.protocol.tasks import COLUMNS
from lbg_net.study.runner import load_study

ROOT = Path(__file__).resolve().parents[2]


@pytest.mark.smoke
def test_stylus_protocol_trials_equal_the_chapter_2_study(tmp_path):
    experiment = tmp_path / "ch2_tiny.yaml"
    experiment.write_text(yaml.safe_dump({"study": "ch2", "subjects": 2, "tasks": ["square"],
                                          "modes": ["NHG", "CS-HG"], "max_time_s": 30.0}))
    path = tmp_path / "stylus.yaml"
    path.write_text(yaml.safe_dump({
        "task": "stylus", "design": "within", "subjects": 2, "seed": 0, "tasks": ["square"],
        "conditions": [{"name": "NHG", "guidance": "none"}, {"name": "CS-HG", "guidance": "constant"}],
        "counterbalancing": {"method": "balanced_latin_square", "seed": 0},
        "end": {"time_limit_s": 30.0},
        "analysis": {"metrics": ["time_s", "n_ms", "rmse_mm"]},
        "simulation": {"experiment": str(experiment)},
    }))
    protocol = load_protocol(path)
    store = ResultsStore(tmp_path / "out", protocol.name, path, COLUMNS["stylus"])
    executor = simulated_executor(protocol, str(path), store.folder, log=lambda _m: None)
    for subject in protocol.subject_ids():
        run_session(protocol, subject, executor, store, LinePrompter(lambda _m: None))
    rows = store.rows()
    orders = [[r["mode"] for r in rows if r["subject"] == s] for s in ("S01", "S02")]
    assert sorted(map(tuple, orders)) == [("CS-HG", "NHG"), ("NHG", "CS-HG")]  # both orders of the square

    study = ch2.run(ch2.Config(subjects=2, tasks=("square",), modes=("NHG", "CS-HG"), max_time_s=30.0),
                    tmp_path / "study", quiet=True).records
    for r in rows:
        i = int(r["subject"][1:]) - 1
        twin = next(s for s in study if s["subject"] == f"s{i + 1:02d}" and s["mode"] == r["mode"])
        assert int(r["seed"]) == twin["seed"]
        for column in ("time_s", "path_length_m", "aae_deg", "rmse_mm", "ms_cost"):
            assert float(r[column]) == twin[column], column

    files = report(protocol, path, tmp_path / "out")
    table = files.text
    assert "n_ms" in table and "NHG" in table and "CS-HG" in table
    assert (store.folder / "report" / "anova.csv").is_file()


def drill_protocol(tmp_path: Path) -> Path:
    experiment = tmp_path / "ch3_tiny.yaml"
    small = yaml.safe_load((ROOT / "configs" / "experiments" / "ch3_small.yaml").read_text())
    # trials cut at 5 s (most take 8-17 s) and small HCRF fits: the equality with the study
    # holds for any length and any fit (CI time: this test was 64 s on a slow host at 8 s, 15)
    experiment.write_text(yaml.safe_dump({**small, "trials": 1, "compare_options": [], "max_iter": 8,
                                          "max_time_s": 5.0}))
    path = tmp_path / "drill.yaml"
    path.write_text(yaml.safe_dump({
        "task": "drill", "design": "between", "subjects": 6, "seed": small["seed"],
        "conditions": [{"name": "E-NG", "guidance": "none"}, {"name": "R-LbG", "guidance": "lbg"},
                       {"name": "R-NG", "guidance": "none"}],
        "groups": [{"name": "E-NG", "condition": "E-NG", "subjects": 2, "population": "expert"},
                   {"name": "R-LbG", "condition": "R-LbG", "subjects": 2, "population": "resident"},
                   {"name": "R-NG", "condition": "R-NG", "subjects": 2, "population": "resident"}],
        "training": {"from_groups": ["E-NG", "R-NG"], "before": ["R-LbG"]},
        "end": {"time_limit_s": 5.0},
        "analysis": {"metrics": ["time_s", "rmse_mm", "temperature_c"], "design": "between", "posthoc": "tukey"},
        "simulation": {"experiment": str(experiment)},
    }))
    return path


def test_drill_protocol_trains_on_its_unguided_groups_and_equals_the_chapter_3_study(tmp_path):
    path = drill_protocol(tmp_path)
    protocol = load_protocol(path)
    store = ResultsStore(tmp_path / "out", protocol.name, path, COLUMNS["drill"])
    lines: list[str] = []
    executor = simulated_executor(protocol, str(path), store.folder, log=lines.append)
    order = run_order(protocol, list(protocol.subject_ids()))
    groups = {s: schedule_for(protocol, s).group for s in order}
    guided = [s for s in order if groups[s] == "R-LbG"]
    # a guided subject before the training groups have finished is refused, nothing stored
    with pytest.raises(ConfigError, match="must finish their test trials first"):
        run_session(protocol, guided[0], executor, store, LinePrompter(lambda _m: None))
    assert store.rows() == []
    assert [groups[s] for s in order][-2:] == ["R-LbG", "R-LbG"]   # the training groups run first
    for subject in order:
        run_session(protocol, subject, executor, store, LinePrompter(lambda _m: None))
    assert sum("training the chapter 3 models" in line for line in lines) == 1   # trained once
    assert (store.folder / "models" / "expert_hcrf.npz").is_file()

    cfg = dataclasses.replace(load_study(protocol.simulation.experiment)[1])
    study = ch3.run(cfg, tmp_path / "study", quiet=True).records
    rows = store.rows()
    assert len(rows) == len(study) == 6
    for r in rows:
        rank = sorted(s for s in order if groups[s] == groups[r["subject"]]).index(r["subject"])
        twin = next(s for s in study if s["subject"] == f"{r['mode']}-{rank + 1:02d}" and s["trial"] == 1)
        for column in ("time_s", "rmse_mm", "temperature_c", "mean_gain_n_m", "removed_mg"):
            assert float(r[column]) == twin[column], (r["subject"], column)
    assert all(float(r["mean_gain_n_m"]) > 0 for r in rows if r["mode"] == "R-LbG")   # guided
    assert all(float(r["mean_gain_n_m"]) == 0 for r in rows if r["mode"] != "R-LbG")

    # a resumed study (a new process) reuses the trained models: same guided drill, no training
    again: list[str] = []
    fresh = simulated_executor(protocol, str(path), store.folder, log=again.append)
    fresh.prepare()
    plan = schedule_for(protocol, guided[0]).trials[0]
    assert fresh.run(plan).metrics["time_s"] == float(next(r for r in rows if r["subject"] == guided[0])["time_s"])
    assert any("using the trained chapter 3 models" in line for line in again)
    assert not any("training" in line for line in again)

    files = report(protocol, path, tmp_path / "out")
    assert "R-LbG" in files.text and (store.folder / "report" / "anova.csv").is_file()
