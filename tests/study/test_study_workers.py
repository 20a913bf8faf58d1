"""`lbg-net experiment --workers N`: the chapter 3 study's trials in N spawned processes
give the same study, file for file, as the trials run one after another."""

from __future__ import annotations

import pickle
from pathlib import Path

import yaml

from lbg_net.cli import main
from lbg_net.study import ch3

# 1 subject per group, 2 trials each cut at 4 s, a short path: every stage runs (two groups, training,
# the guided group with its gain sources sent to the pool, one compared option)
TINY = {"study": "ch3", "experts": 1, "residents_lbg": 1, "residents_ng": 1, "trials": 2, "seed": 5,
        "path": "shallow", "spacing_m": 0.001, "cortical_thickness_m": 0.0015, "max_time_s": 4.0,
        "max_iter": 5, "compare_options": ["none", "max/calibrated"]}
COMPARED = ("trials.csv", "table.txt", "summary.json", "recognition.txt", "discrimination.txt",  # LOO folds: the pool too
            "options/trials.csv")


def test_trials_in_two_processes_give_the_same_study(tmp_path, capsys):
    config = tmp_path / "ch3_tiny.yaml"
    config.write_text(yaml.safe_dump(TINY))
    serial, pooled = tmp_path / "serial", tmp_path / "pooled"
    assert main(["experiment", str(config), "--out", str(serial), "--verbose"]) == 0
    serial_log = capsys.readouterr().out
    assert main(["experiment", str(config), "--out", str(pooled), "--verbose", "--workers", "2",
                 "--compare", str(serial)]) == 0
    pooled_log = capsys.readouterr().out
    assert "tables identical to" in pooled_log
    for name in COMPARED:
        assert (pooled / name).read_bytes() == (serial / name).read_bytes(), name
    # the per-trial lines come in the study's order either way (wall times aside)
    def trial_lines(log: str) -> list[str]:
        return [line.split(" (")[0] for line in log.splitlines() if " trial " in line and "RMSE" in line]

    lines = trial_lines(serial_log)
    assert trial_lines(pooled_log) == lines and len(lines) == 10  # 3 groups, 2 options replayed


def test_a_guidance_factory_survives_the_trip_to_a_worker():
    from lbg_net.control.modulation import LinearModulation

    factory = ch3.GuidanceFactory(expert={"any": "picklable model"}, similarity="max", window=5,
                                  modulation=LinearModulation(s_min=-2500.0, s_max=0.0, k_min=0.0, k_max=250.0),
                                  smoothing=3)
    assert pickle.loads(pickle.dumps(factory)) == factory


def test_bad_worker_count_is_a_clear_error(tmp_path, capsys):
    config = tmp_path / "ch3_tiny.yaml"
    config.write_text(yaml.safe_dump(TINY))
    assert main(["experiment", str(config), "--workers", "-1"]) == 2
    assert "--workers must be >= 0 (got -1)" in capsys.readouterr().err
    assert ch3.trial_pool(1) is None and ch3.trial_pool(0) is None
    assert not Path("results/ch3_tiny").exists()
