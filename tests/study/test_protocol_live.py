"""The live executor over real Zenoh: a tiny protocol (2 subjects x 2 conditions x 1 trial)
on the simulated wheel/robot setup, through `lbg-net study run --subject`: the setup
launched once per session, the guidance mode switched by live parameters, the simulated
robot put back at the world's start before each trial (live ``episode``) and the simulated
operator driving from each "start" to "stop" (``cue: study``), trial markers and parameter
changes in one MCAP per session, each row's metrics from that recording."""

from __future__ import annotations

import csv
import json
import subprocess
import sys
from pathlib import Path

import math

import pytest
import yaml

from lbg_net.bus.messages import STUDY_TRIAL, decode
from lbg_net.record.reader import RecordingReader
from lbg_net.study.protocol.recorded import cut_trial, drive_metrics

pytestmark = pytest.mark.slow

ROOT = Path(__file__).resolve().parents[2]
WORLD = ROOT / "configs" / "worlds" / "slalom.yaml"
STEER = {"stiffness": 4.0, "damping": 0.1, "setpoint_rad": 0.3}
TIME_LIMIT_S = 60.0   # the novice drives the 9 m slalom in ~25 s
GOAL_X_M = 9.0        # slalom.yaml


def setup_file(tmp_path: Path) -> Path:
    setup = {
        "rig": "rig1",
        "session": {"mode": "client", "listen": [], "multicast": False},
        "services": {
            "wheel": {"kind": "wheel", "driver": "sim",
                      "params": {"rate_hz": 500, "operator": {"skill": "novice", "seed": 3, "world": str(WORLD),
                                                              "cue": "study"}}},
            "teleop": {"kind": "teleop"},
            "robot": {"kind": "robot", "driver": "sim", "params": {"timeout_s": 0.25},
                      "device": {"world": str(WORLD)}},
            "guidance": {"kind": "wheel_guidance", "params": {"mode": "none"}},
        },
    }
    path = tmp_path / "setup.yaml"
    path.write_text(yaml.safe_dump(setup))
    return path


def protocol_file(tmp_path: Path) -> Path:
    protocol = {
        "name": "tiny_live", "task": "drive", "design": "within", "subjects": 2, "seed": 0,
        "conditions": [{"name": "NG", "guidance": "none"},
                       {"name": "CG", "guidance": "constant", "params": {"steer": STEER}}],
        "counterbalancing": {"method": "balanced_latin_square", "seed": 0},
        "trials_per_condition": 1,
        "end": {"goal_line": True, "time_limit_s": TIME_LIMIT_S, "key_press": True},
        "rest": {"between_conditions": True, "seconds": 0},
        "analysis": {"metrics": ["collisions", "closeness_m", "guidance_torque_rms_nm"]},
        "live": {"setup": str(setup_file(tmp_path)), "guidance_service": "guidance", "world": str(WORLD),
                 "reset": ["robot"]},
    }
    path = tmp_path / "tiny_live.yaml"
    path.write_text(yaml.safe_dump(protocol))
    return path


def test_tiny_live_protocol_over_zenoh(tmp_path):
    protocol, out = protocol_file(tmp_path), tmp_path / "out"
    for subject in ("S01", "S02"):
        done = subprocess.run([sys.executable, "-m", "lbg_net.cli", "study", "run", str(protocol), "--subject",
                               subject, "--out", str(out)], capture_output=True, text=True, timeout=240,
                              stdin=subprocess.DEVNULL)
        assert done.returncode == 0, done.stdout + done.stderr
    store = out / "tiny_live"
    with (store / "trials.csv").open(newline="") as fh:
        rows = list(csv.DictReader(fh))
    assert [(r["subject"], r["status"], r["executor"]) for r in rows] == \
        [("S01", "finished", "live")] * 2 + [("S02", "finished", "live")] * 2
    assert {r["mode"] for r in rows if r["subject"] == "S01"} == {"NG", "CG"}
    assert [r["mode"] for r in rows[:2]] != [r["mode"] for r in rows[2:]]  # the two Latin-square orders
    assert all(r["end_reason"] in ("time_limit", "goal_line") for r in rows)

    mcaps = sorted((store / "sessions").glob("*.mcap"))
    assert [p.name.split("-")[0] for p in mcaps] == ["S01", "S02"]  # one recording per session
    for path in mcaps:
        reader = RecordingReader(path)
        markers, mode, modes_at_start = [], "none", []  # the setup starts in mode none
        for m in reader.messages():  # file order: what the recorder saw, in order
            if m.channel.topic == STUDY_TRIAL.key("rig1"):
                markers.append(decode(m.data))
                if markers[-1].phase == "start":
                    modes_at_start.append(mode)
            elif m.channel.topic.endswith("/param"):
                change = decode(m.data)
                if change.service == "guidance" and change.path == "mode":
                    mode = json.loads(change.value_json)
        assert reader.finalised and reader.session.get("subject") == path.name.split("-")[0]
        subject = markers[0].subject
        mine = [r for r in rows if r["subject"] == subject]
        assert [(t.phase, t.condition) for t in markers] == \
            [(p, r["mode"]) for r in mine for p in ("start", "end")]
        # the guidance service had applied each condition's mode before its trial started
        assert modes_at_start == [r["guidance"] for r in mine]
        for r in mine:
            cut = cut_trial(path, "rig1", subject, int(r["index"]))
            metrics = drive_metrics(cut)
            robot = cut.messages["robot/state"]
            assert len(robot) > 5 * 50  # seconds of 50 Hz robot state
            # every trial starts from the world's start (the robot was put back), standing
            assert abs(robot[0].x_m) < 0.05 and abs(robot[0].y_m) < 0.05 and not robot[0].finished
            duration_s = (cut.end_ns - cut.start_ns) / 1e9
            if r["end_reason"] == "goal_line":
                assert robot[-1].finished and robot[-1].x_m >= GOAL_X_M
                assert r["finished"] == "True" and 5.0 < float(r["time_s"]) < duration_s + 0.5
            else:  # the time limit, measured as such: no completion time
                assert r["end_reason"] == "time_limit" and math.isnan(float(r["time_s"]))
                assert duration_s == pytest.approx(TIME_LIMIT_S, abs=2.0) and robot[-1].x_m < GOAL_X_M
            assert float(r["guidance_torque_rms_nm"]) == pytest.approx(metrics["guidance_torque_rms_nm"])
            assert float(r["closeness_m"]) == pytest.approx(metrics["closeness_m"], nan_ok=True)
            if r["mode"] == "NG":
                assert float(r["guidance_torque_rms_nm"]) == 0.0
            else:  # constant stiffness towards 0.3 rad: the operator feels a torque
                assert float(r["guidance_torque_rms_nm"]) > 0.05

    # the same simulated person in the same world, from the same start: a condition's two trials
    # (one per session) agree closely, the two conditions differ by more (what the guidance did)
    goal = [r for r in rows if r["end_reason"] == "goal_line"]
    by_mode = {mode: [float(r["time_s"]) for r in goal if r["mode"] == mode] for mode in ("NG", "CG")}
    if all(len(times) == 2 for times in by_mode.values()):
        spread = max(abs(a - b) for a, b in by_mode.values())
        gap = abs(sum(by_mode["NG"]) - sum(by_mode["CG"])) / 2
        print(f"\ncompletion times {by_mode}: within a condition <= {spread:.2f} s, between {gap:.2f} s")
        assert spread < gap

    report = subprocess.run([sys.executable, "-m", "lbg_net.cli", "study", "report", str(protocol), "--out",
                             str(out)], capture_output=True, text=True, timeout=120)
    assert report.returncode == 0, report.stderr
    assert "guidance_torque_rms_nm" in (store / "report" / "table.txt").read_text()
