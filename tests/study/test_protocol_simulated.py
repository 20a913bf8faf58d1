"""The simulated executor gives a protocol trial the chapter study's trial: the same person,
seed and record as `lbg-net experiment` for that subject, mode and repetition (whatever
order the protocol runs them in), and the report reads the store with the study's code."""

from __future__ import annotations

from pathlib import Path

import yaml

from lbg_net.study import ch2
from lbg_net.study.protocol.analysis import report
from lbg_net.study.protocol.schema import load_protocol
from lbg_net.study.protocol.session import LinePrompter, run_session
from lbg_net.study.protocol.simulated import simulated_executor
from lbg_net.study.protocol.store import ResultsStore
from lbg_net.study.protocol.tasks import COLUMNS

ROOT = Path(__file__).resolve().parents[2]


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
