"""The chapter 2 study end to end (tiny): every mode and metric in the table, repeated
design, models trained in the run and cached, or taken from models_dir."""

import csv

import pytest
import yaml

from lbg_net.errors import ConfigError
from lbg_net.study.runner import load_study, run_study

METRICS = ("time_s", "path_length_m", "n_ms", "aae_deg")
MODES = ("NHG", "CS-HG", "HMM-HG", "HCRF-HG")


def write(tmp_path, **body):
    data = {
        "study": "ch2",
        "subjects": 2,
        "task": "square",
        "square_side_m": 0.03,
        "skill_high": 0.3,
        "pace_error_m": 0.0,
        **body,
    }
    path = tmp_path / "ch2_tiny.yaml"
    path.write_text(yaml.safe_dump(data))
    return path


def test_small_study_table_has_every_metric_and_mode(tmp_path, tiny_models):
    result, table, out = run_study(
        write(tmp_path, models_dir=str(tiny_models)), tmp_path / "out", quiet=True
    )
    assert result.design == "repeated" and result.posthoc == "bonferroni"
    assert result.modes == MODES
    header = table.splitlines()[1]
    for mode in MODES:
        assert mode in header
    for metric in METRICS:
        row = next(line for line in table.splitlines() if line.startswith(metric))
        assert "F(3,3)" in row
    with open(out / "trials.csv") as f:
        rows = list(csv.DictReader(f))
    assert len(rows) == 2 * 4
    assert {r["mode"] for r in rows} == set(MODES)
    nms = [float(r["n_ms"]) for r in rows]
    assert min(nms) >= 0.0 and max(nms) <= 1.0 and min(nms) == 0.0  # normalised over the study
    assert (out / "summary.json").is_file() and (out / "table.txt").is_file()
    cs = [float(r["mean_stiffness_n_m"]) for r in rows if r["mode"] == "CS-HG"]
    assert cs == pytest.approx([118.0] * 2)


def test_config_errors(tmp_path):
    with pytest.raises(ConfigError, match="modes"):
        load_study(write(tmp_path, modes=["NHG", "BEST-HG"]))
    with pytest.raises(ConfigError, match="models_dir"):
        load_study(write(tmp_path, models_dir=str(tmp_path)))
    with pytest.raises(ConfigError, match="subjects"):
        load_study(write(tmp_path, subjects=1))


@pytest.mark.slow
def test_shipped_small_config_trains_in_the_run_and_caches(tmp_path):
    from pathlib import Path

    config = Path(__file__).parents[2] / "configs" / "experiments" / "ch2_small.yaml"
    out = tmp_path / "out"
    run_study(config, out, quiet=True)
    stamp = (out / "models" / "training.json").stat().st_mtime_ns
    run_study(config, out, quiet=True)
    assert (out / "models" / "training.json").stat().st_mtime_ns == stamp  # cached, not retrained
