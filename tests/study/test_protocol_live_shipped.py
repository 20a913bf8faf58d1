"""configs/studies/ch4_small.yaml live over real Zenoh on configs/sim_study.yaml, as shipped
but for the track (the slalom's first cone): the study trains its models into its store, then
runs one subject's three conditions, each row checked against the session's MCAP with the
checks of test_protocol_live.py. Nothing here compares conditions' outcomes, so the module
shares the bus lane (test_protocol_live.py, which does, holds it alone)."""

from __future__ import annotations

import csv
import json
import subprocess
import sys
from pathlib import Path

import pytest
import yaml

from lbg_net.record.reader import RecordingReader
from tests.conftest import setup_on_world, short_slalom
from tests.study.test_protocol_live import check_row_against_recording, recorded_trials

pytestmark = pytest.mark.slow

ROOT = Path(__file__).resolve().parents[2]
FIRST_CONE_GOAL_X_M = 3.0  # the live track: the slalom's first cone (~9 s a drive)


def shipped_on_first_cone(tmp_path: Path) -> Path:
    """configs/studies/ch4_small.yaml and its live setup configs/sim_study.yaml as shipped
    but for the track: the slalom's first cone (goal line at 3 m) instead of all four. The
    test checks the shipped services, models and recordings, not the track's length (the
    models are trained on two-cone tracks, the 9 m slalom is as new to them); three ~9 s
    drives instead of three ~26 s ones."""
    world = str(short_slalom(tmp_path, FIRST_CONE_GOAL_X_M))
    setup = setup_on_world(ROOT / "configs" / "sim_study.yaml", world, tmp_path)
    shipped = ROOT / "configs" / "studies" / "ch4_small.yaml"
    protocol = yaml.safe_load(shipped.read_text())
    protocol["simulation"]["experiment"] = str((shipped.parent / protocol["simulation"]["experiment"]).resolve())
    protocol["live"].update(setup=str(setup), world=world)
    path = tmp_path / shipped.name  # the same name: the same store, ch4_small
    path.write_text(yaml.safe_dump(protocol, sort_keys=False))
    return path


def test_shipped_ch4_small_protocol_runs_live_with_the_models_it_trains(tmp_path):
    """configs/studies/ch4_small.yaml as shipped (but for the track, shipped_on_first_cone),
    live on configs/sim_study.yaml, one subject x its three conditions x 1 drive: nothing
    hand-made (the study trains its models into its store first), every trial from the
    world's start to the goal line, checked on the MCAP."""
    protocol, out = shipped_on_first_cone(tmp_path), tmp_path / "out"
    done = subprocess.run([sys.executable, "-m", "lbg_net.cli", "study", "run", str(protocol), "--subject", "S01",
                           "--out", str(out)], capture_output=True, text=True, timeout=280, stdin=subprocess.DEVNULL,
                          cwd=tmp_path)
    assert done.returncode == 0, done.stdout + done.stderr
    store = out / "ch4_small"
    assert "training the chapter 4 models" in done.stdout
    models = store / "models"
    assert (models / "inference.yaml").is_file() and (models / "protocol_training.json").is_file()
    with (store / "trials.csv").open(newline="") as fh:
        rows = list(csv.DictReader(fh))
    assert sorted(r["guidance"] for r in rows) == ["mg_vic", "none", "sg_vic"]
    assert all(r["executor"] == "live" and r["subject"] == "S01" for r in rows)

    [session] = [p for p in (store / "sessions").glob("S01-*-setup.yaml")]
    launched = yaml.safe_load(session.read_text())["services"]
    # the inference service ran the study's models, the viewer saved the session's view beside its MCAP
    assert launched["inference"]["params"]["spec"] == str((models / "inference.yaml").resolve())
    stem = session.name[: -len("-setup.yaml")]
    assert launched["viewer"]["params"]["save"] == str((store / "sessions" / f"{stem}.rrd").resolve())
    assert (store / "sessions" / f"{stem}.rrd").stat().st_size > 10_000
    mcap = store / "sessions" / f"{stem}.mcap"
    trials = recorded_trials(mcap)
    manifest = RecordingReader(mcap).scan().session
    assert manifest["setup_file"] == str(session.resolve())
    recorded_models = {Path(m["path"]).name: m["sha256"] for m in json.loads(manifest["models"])}
    assert {"inference.yaml", "lambda_K.npz", "lambda_B.npz"} <= set(recorded_models)
    assert "missing" not in recorded_models.values()
    for r in rows:
        check_row_against_recording(r, trials[int(r["index"])], FIRST_CONE_GOAL_X_M)
    print("\n" + "\n".join(f"{r['mode']}: {float(r['time_s']):.1f} s, {r['collisions']} collisions, guidance RMS "
                           f"{float(r['guidance_torque_rms_nm']):.2f} N·m" for r in rows))
