"""`lbg-net experiment`: the results folder is reproducible byte for byte, the manifest
records what made it, compare_results finds every kind of difference, and config
mistakes name the file and the key.  Runs the small synthetic study module of this
folder (a few hundred ms), so the real studies' slow runs are not needed here."""

from __future__ import annotations

import csv
import hashlib
import json
import re
import subprocess
from importlib import metadata
from pathlib import Path

import pytest
import yaml

from lbg_net.cli import main as cli_main
from lbg_net.errors import ConfigError
from lbg_net.simd import simd_in_use
from lbg_net.study import runner
from lbg_net.study.runner import compare_results, export_results, load_study, read_manifest, run_study

from . import synthetic_study

ROOT = Path(__file__).resolve().parents[2]


@pytest.fixture(autouse=True)
def synthetic(monkeypatch):
    monkeypatch.setattr(runner.STUDIES, "_entries",
                        {**runner.STUDIES._entries, "synthetic": synthetic_study.__name__})


def write(tmp_path: Path, name: str = "synthetic_small.yaml", **body) -> Path:
    path = tmp_path / name
    path.write_text(yaml.safe_dump({"study": "synthetic", "subjects": 6, "seed": 3, **body}))
    return path


def test_same_config_gives_byte_identical_tables_and_charts(tmp_path):
    config = write(tmp_path)
    run_study(config, tmp_path / "a", quiet=True)
    run_study(config, tmp_path / "b", quiet=True)
    assert compare_results(tmp_path / "b", tmp_path / "a", include_plots=True) == []
    ma, mb = read_manifest(tmp_path / "a"), read_manifest(tmp_path / "b")
    assert ma["outputs"] == mb["outputs"] and ma["plots"] == mb["plots"]
    names = set(ma["outputs"])
    assert {"config.yaml", "trials.csv", "table.txt", "table.md", "means.csv", "anova.csv",
            "pairs.csv", "anova2.csv", "simple_effects.csv", "cells.csv"} <= names
    assert {"low_time_s.png", "medium_time_s.png", "time_s_interaction.png"} <= set(ma["plots"])
    for name in names | set(ma["plots"]):  # really the same bytes, hashed independently
        assert (tmp_path / "a" / name).read_bytes() == (tmp_path / "b" / name).read_bytes()
        assert hashlib.sha256((tmp_path / "a" / name).read_bytes()).hexdigest() == \
            {**ma["outputs"], **ma["plots"]}[name]


def test_manifest_records_config_seeds_commit_version_and_wall_time(tmp_path):
    _, table, out = run_study(write(tmp_path, trials=1), tmp_path / "run", quiet=True)
    m = json.loads((out / "manifest.json").read_text())
    assert m["study"] == "synthetic" and m["config"]["subjects"] == 6 and m["config"]["trials"] == 1
    with open(out / "trials.csv") as fh:
        trial_seeds = [int(r["seed"]) for r in csv.DictReader(fh)]
    assert m["seeds"] == {"seed": 3, "noise_seed": 5, "trials": trial_seeds}
    assert m["package"] == {"name": "lbg-net", "version": metadata.version("lbg-net")}
    assert m["environment"]["numpy"] == metadata.version("numpy")
    assert m["environment"]["numpy_simd"] == simd_in_use()  # which kernels made the numbers
    assert m["wall_time_s"] > 0 and re.match(r"\d{4}-\d\d-\d\dT", m["started_utc"])
    head = subprocess.run(["git", "-C", str(ROOT), "rev-parse", "HEAD"], capture_output=True,
                          text=True)
    if head.returncode == 0:
        assert m["git"]["commit"] == head.stdout.strip() and isinstance(m["git"]["dirty"], bool)
    else:
        assert m["git"]["commit"] is None and m["git"]["reason"]
    assert (out / "table.txt").read_text() == table



def test_git_state_is_dirty_for_code_not_for_exported_results(tmp_path):
    """A run exporting into docs/results while another study runs must not mark that study's
    code dirty; a changed code file must."""
    def git(*args):
        subprocess.run(["git", "-C", str(tmp_path), *args], check=True, capture_output=True)

    try:
        git("init", "-q")
    except (OSError, subprocess.CalledProcessError):
        pytest.skip("git is not available")
    (tmp_path / "docs" / "results" / "ch4").mkdir(parents=True)
    (tmp_path / "docs" / "results" / "ch4" / "trials.csv").write_text("a\n")
    (tmp_path / "code.py").write_text("x = 1\n")
    git("add", "-A")
    git("-c", "user.name=t", "-c", "user.email=t@t", "commit", "-qm", "init")
    assert runner.git_state(tmp_path)["dirty"] is False
    (tmp_path / "docs" / "results" / "ch4" / "trials.csv").write_text("b\n")  # another run's export
    assert runner.git_state(tmp_path)["dirty"] is False
    (tmp_path / "code.py").write_text("x = 2\n")
    state = runner.git_state(tmp_path)
    assert state["dirty"] is True and len(state["commit"]) == 40

def test_compare_names_the_file_and_line_that_changed(tmp_path):
    config = write(tmp_path)
    run_study(config, tmp_path / "committed", quiet=True)
    run_study(config, tmp_path / "fresh", quiet=True)
    anova = tmp_path / "committed" / "anova2.csv"
    lines = anova.read_text().splitlines()
    lines[2] = lines[2].replace("repeated-measures", "repeated-measures ")
    anova.write_text("\n".join(lines) + "\n")
    (tmp_path / "committed" / "cells.csv").unlink()
    diffs = compare_results(tmp_path / "fresh", tmp_path / "committed")
    assert len(diffs) == 2
    assert diffs[0].startswith("anova2.csv: line 3 differs") and lines[2] in diffs[0]
    assert diffs[1].startswith("cells.csv: listed in") and "missing" in diffs[1]


def test_compare_finds_a_different_seed_and_a_new_design(tmp_path):
    run_study(write(tmp_path), tmp_path / "committed", quiet=True)
    run_study(write(tmp_path, seed=4), tmp_path / "other_seed", quiet=True)
    diffs = compare_results(tmp_path / "other_seed", tmp_path / "committed")
    changed = {d.split(":")[0] for d in diffs}
    assert {"config.yaml", "trials.csv", "anova2.csv", "table.md"} <= changed
    run_study(write(tmp_path, two_factor=False), tmp_path / "one_factor", quiet=True)
    diffs = compare_results(tmp_path / "one_factor", tmp_path / "committed")
    assert "anova2.csv: in " in "\n".join(diffs) and "not written by the fresh run" in "\n".join(diffs)


def test_read_manifest_names_the_missing_or_bad_file(tmp_path):
    with pytest.raises(ConfigError, match=r"manifest.json: no manifest"):
        read_manifest(tmp_path)
    (tmp_path / "manifest.json").write_text("{not json")
    with pytest.raises(ConfigError, match=r"manifest.json: bad JSON"):
        read_manifest(tmp_path)


def test_config_errors_name_the_file_and_key(tmp_path):
    path = write(tmp_path, modes=["NG", "BEST-VIC"])
    with pytest.raises(ConfigError) as err:
        load_study(path)
    assert str(err.value).startswith(f"{path}: modes[1]: unknown mode 'BEST-VIC'")
    path = write(tmp_path, subjects=1)
    with pytest.raises(ConfigError) as err:
        load_study(path)
    assert str(err.value) == f"{path}: subjects: a repeated-measures design needs >= 2 subjects (got 1)"
    path = write(tmp_path, trials=0)
    with pytest.raises(ConfigError, match=r"synthetic_small.yaml: trials: must be >= 1"):
        load_study(path)


def test_shipped_study_configs_get_the_key_named(tmp_path):
    # the real chapter 4 study: its own check raised without a key; the runner names it
    body = yaml.safe_load((ROOT / "configs" / "experiments" / "ch4_small.yaml").read_text())
    body["world"] = str(ROOT / "configs" / "worlds" / "slalom_tight.yaml")
    path = tmp_path / "ch4_one.yaml"
    path.write_text(yaml.safe_dump({**body, "subjects": 1}))
    with pytest.raises(ConfigError, match=r"ch4_one.yaml: subjects: a repeated-measures design"):
        load_study(path)
    body = yaml.safe_load((ROOT / "configs" / "experiments" / "ch2_small.yaml").read_text())
    path = tmp_path / "ch2_bad.yaml"
    path.write_text(yaml.safe_dump({**body, "modes": ["NHG", "HMM-HG", "GMR-HG"]}))
    with pytest.raises(ConfigError, match=r"ch2_bad.yaml: modes\[2\]: unknown mode 'GMR-HG'"):
        load_study(path)


def test_cli_compare_and_export(tmp_path, capsys):
    config = write(tmp_path)
    committed = tmp_path / "docs_results"
    assert cli_main(["experiment", str(config), "--out", str(tmp_path / "run1"), "--quiet",
                     "--export", str(committed)]) == 0
    run1 = tmp_path / "run1"
    exported = {p.relative_to(committed) for p in committed.rglob("*") if p.is_file()}
    m = read_manifest(committed)
    assert {Path(n) for n in ("manifest.json", "preregistration.json", *m["outputs"], *m["plots"])} <= exported
    assert exported == {p.relative_to(run1) for p in run1.rglob("*") if p.is_file()}   # the whole run
    assert cli_main(["experiment", str(config), "--out", str(tmp_path / "run2"), "--quiet",
                     "--compare", str(committed)]) == 0
    assert "tables identical" in capsys.readouterr().out
    other = write(tmp_path, name="synthetic_other.yaml", seed=9)
    assert cli_main(["experiment", str(other), "--out", str(tmp_path / "run3"), "--quiet",
                     "--compare", str(committed)]) == 1
    assert "trials.csv: line 2 differs" in capsys.readouterr().err
    assert export_results(tmp_path / "run3", tmp_path / "again")  # the copy helper itself


def test_export_replaces_an_earlier_run_but_keeps_deviations_and_refuses_a_foreign_folder(tmp_path):
    config = write(tmp_path)
    committed = tmp_path / "docs_results"
    assert cli_main(["experiment", str(config), "--out", str(tmp_path / "run1"), "--quiet",
                     "--export", str(committed)]) == 0
    (committed / "deviations.md").write_text("# hand-written\n")
    (committed / "old_extra").mkdir()
    (committed / "old_extra" / "stale.txt").write_text("from a run before")
    (committed / "summary_old.json").write_text("{}")
    run1 = tmp_path / "run1"
    export_results(run1, committed)
    assert not (committed / "summary_old.json").exists() and not (committed / "old_extra").exists()
    assert (committed / "deviations.md").read_text() == "# hand-written\n"
    assert (committed / "trials.csv").read_bytes() == (run1 / "trials.csv").read_bytes()
    foreign = tmp_path / "notes"
    foreign.mkdir()
    (foreign / "mine.txt").write_text("keep me")
    with pytest.raises(ConfigError, match="not a results folder"):
        export_results(run1, foreign)
    assert (foreign / "mine.txt").read_text() == "keep me"


def test_cli_bad_config_exits_2_naming_file_and_key(tmp_path, capsys):
    path = write(tmp_path, modes=["NG", "XX"])
    assert cli_main(["experiment", str(path), "--out", str(tmp_path / "o")]) == 2
    assert f"{path}: modes[1]: unknown mode 'XX'" in capsys.readouterr().err
