"""The live executor over real Zenoh: a tiny protocol (2 subjects x 2 conditions x 1 trial)
on the simulated wheel/robot setup, through `lbg-net study run --subject`: the setup
launched once per session, the guidance mode switched by live parameters, the simulated
robot put back at the world's start before each trial (live ``episode``) and the simulated
operator driving from each "start" to "stop" (``cue: study``), trial markers and parameter
changes in one MCAP per session, each row's metrics from that recording.

Sized so that no test drives for more than ~40 s: the tiny protocol's two sessions run in
one module fixture, one per test (the second joins the first's store). The shipped
ch4_small protocol live is test_protocol_live_shipped.py: it measures no condition's
effect, so it shares the bus lane instead of holding it alone (tests/lanes.py EXCLUSIVE)."""

from __future__ import annotations

import csv
import json
import subprocess
import sys
from dataclasses import dataclass, field
from pathlib import Path

import pytest
import yaml

from lbg_net.bus.messages import IMPEDANCE_STEER, ROBOT_STATE, ROBOT_TRUTH, STUDY_TRIAL, WHEEL_STATE, decode
from lbg_net.record.reader import RecordingReader
from tests.conftest import short_slalom

pytestmark = pytest.mark.slow

ROOT = Path(__file__).resolve().parents[2]
STEER = {"stiffness": 4.0, "damping": 0.1, "setpoint_rad": 0.3}
TIME_LIMIT_S = 60.0   # the novice drives the 9 m slalom in ~25 s
SHORT_GOAL_X_M = 5.0  # the tiny protocol's track: the slalom's first two cones


@dataclass
class RecordedTrial:
    """One trial as the session's MCAP holds it, read here without the executor's cutting or
    metric code: its markers and the robot, wheel and steering impedance messages between them."""

    start: object
    end: object = None
    robot: list = field(default_factory=list)
    truth: list = field(default_factory=list)
    wheel: list = field(default_factory=list)
    steer: list = field(default_factory=list)


def recorded_trials(path: Path, rig: str = "rig1") -> dict[int, RecordedTrial]:
    topics = {ROBOT_STATE.key(rig): "robot", ROBOT_TRUTH.key(rig): "truth", WHEEL_STATE.key(rig): "wheel",
              IMPEDANCE_STEER.key(rig): "steer"}
    trials, open_ = {}, None
    for m in RecordingReader(path).messages():
        topic = m.channel.topic
        if topic == STUDY_TRIAL.key(rig):
            marker = decode(m.data)
            if marker.phase == "start":
                open_ = trials[marker.index] = RecordedTrial(marker)
            elif open_ is not None:
                open_.end, open_ = marker, None
        elif open_ is not None and topic in topics:
            getattr(open_, topics[topic]).append(decode(m.data))
    return trials


def check_row_against_recording(row: dict, trial: RecordedTrial, goal_x_m: float) -> None:
    """A stored row checked against what the recording shows, independently of drive_metrics:
    the trial started at the world's start and ended at the goal line (the world is reset
    every trial, so anything else is a failure); its time fits the markers and the robot's
    first finished state; its collisions are the robot's own contact counter; the guidance
    torque is zero without guidance and non-zero with it. Where the robot is, is the
    simulator's robot/truth (what the experimenter sees); its robot/state carries the
    dead-reckoned odometry, published in the same cycles."""
    robot = trial.truth
    reported = {r.seq: r for r in trial.robot}
    # the same cycles as the state (seq), but for the trial's edges and what congestion
    # dropped on a loaded host (control topics drop, never queue)
    matched = sum(r.seq in reported for r in robot)
    assert robot and matched >= 0.5 * len(robot), (matched, len(robot))
    assert any(abs(reported[r.seq].x_m - r.x_m) > 1e-6 for r in robot[1:-1] if r.seq in reported), \
        "the robot reported its true pose: no odometry drift"
    assert trial.end is not None and trial.end.phase == "end"
    assert row["status"] == "finished" and row["end_reason"] == "goal_line" == trial.end.end_reason, row
    assert len(robot) > 5 * 50  # seconds of 50 Hz robot state
    first = robot[0]  # the robot was put back at the start: standing, nothing counted, not finished
    assert abs(first.x_m) < 0.05 and abs(first.y_m) < 0.05 and not first.finished and first.collisions == 0
    # the goal line: the first finished state is the first one past goal_x (crossed during the trial)
    f = next(i for i, r in enumerate(robot) if r.finished)
    assert f > 0 and robot[f].x_m >= goal_x_m > robot[f - 1].x_m
    assert all(r.x_m < goal_x_m for r in robot[:f])
    # the executor ended the trial at the goal line (it polls every 20 ms; a loaded machine is slow)
    assert 0.0 <= trial.end.stamp_s - robot[f].stamp_s < 1.5
    # completion time: from the first motion, which follows the start marker (the cued operator
    # drives once it hears it) within its reaction, to the goal line
    marker_to_goal_s = robot[f].stamp_s - trial.start.stamp_s
    time_s = float(row["time_s"])
    assert row["finished"] == "True" and 5.0 < time_s <= marker_to_goal_s + 0.05
    assert marker_to_goal_s - time_s < 3.0, (marker_to_goal_s, time_s)
    # collisions: the rising edges of the recorded contact flag are at most the robot's own
    # counter (a contact shorter than a state period is counted but never seen as a flag)
    counted = robot[-1].collisions - first.collisions
    assert 0 <= int(row["collisions"]) <= counted
    if counted == 0:
        assert int(row["collisions"]) == 0 and not any(r.collision for r in robot)
    # guidance torque: from the guidance service's steering impedance and the wheel's rendered torque
    rms = float(row["guidance_torque_rms_nm"])
    rendered = max(abs(w.steer_torque_nm) for w in trial.wheel)
    if row["guidance"] == "none":
        assert all(c.stiffness == 0.0 and c.damping == 0.0 for c in trial.steer)
        assert rendered == 0.0 and rms == 0.0
    else:
        assert sum(c.stiffness > 0.0 for c in trial.steer) > len(trial.steer) / 2, "guided, yet no stiffness"
        assert 0.05 < rms <= rendered


def setup_file(tmp_path: Path, world: Path) -> Path:
    setup = {
        "rig": "rig1",
        "session": {"mode": "client", "listen": [], "multicast": False},
        "services": {
            "wheel": {"kind": "wheel", "driver": "sim",
                      "params": {"rate_hz": 500, "operator": {"skill": "novice", "seed": 3, "world": str(world),
                                                              "cue": "study"}}},
            "teleop": {"kind": "teleop"},
            "robot": {"kind": "robot", "driver": "sim", "params": {"timeout_s": 0.25},
                      "device": {"world": str(world)}},
            "guidance": {"kind": "wheel_guidance", "params": {"mode": "none"}},
        },
    }
    path = tmp_path / "setup.yaml"
    path.write_text(yaml.safe_dump(setup))
    return path


def protocol_file(tmp_path: Path) -> Path:
    world = short_slalom(tmp_path, SHORT_GOAL_X_M)
    protocol = {
        "name": "tiny_live", "task": "drive", "design": "within", "subjects": 2, "seed": 0,
        "conditions": [{"name": "NG", "guidance": "none"},
                       {"name": "CG", "guidance": "constant", "params": {"steer": STEER}}],
        "counterbalancing": {"method": "balanced_latin_square", "seed": 0},
        "trials_per_condition": 1,
        "end": {"goal_line": True, "time_limit_s": TIME_LIMIT_S, "key_press": True},
        "rest": {"between_conditions": True, "seconds": 0},
        "analysis": {"metrics": ["collisions", "closeness_m", "guidance_torque_rms_nm"]},
        "live": {"setup": str(setup_file(tmp_path, world)), "guidance_service": "guidance", "world": str(world),
                 "reset": ["robot"]},
    }
    path = tmp_path / "tiny_live.yaml"
    path.write_text(yaml.safe_dump(protocol))
    return path


class TinyStudy:
    """The tiny protocol's store, its sessions run through `lbg-net study run --subject` in
    subject order, each once a module (the tests read them, never write into them)."""

    def __init__(self, folder: Path):
        self.protocol, self.out = protocol_file(folder), folder / "out"
        self.store = self.out / "tiny_live"
        self.ran: list[str] = []

    def run(self, *subjects: str) -> list[dict]:
        """The store's rows once ``subjects`` (and every subject before them) have run."""
        for subject in subjects:
            if subject not in self.ran:
                done = subprocess.run([sys.executable, "-m", "lbg_net.cli", "study", "run", str(self.protocol),
                                       "--subject", subject, "--out", str(self.out)], capture_output=True,
                                      text=True, timeout=240, stdin=subprocess.DEVNULL)
                assert done.returncode == 0, done.stdout + done.stderr
                self.ran.append(subject)
        with (self.store / "trials.csv").open(newline="") as fh:
            return list(csv.DictReader(fh))


@pytest.fixture(scope="module")
def tiny(tmp_path_factory):
    """One tiny study for the module: its first session is billed to the first test, its
    second to the second (each ~35 s, a launch and two ~13 s drives)."""
    return TinyStudy(tmp_path_factory.mktemp("tiny_live"))


def check_session_recording(path: Path, rows: list[dict]) -> None:
    """One session's MCAP against the store's rows of its subject: the markers, the mode
    each trial started in, and each row against what the recording shows."""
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
    trials = recorded_trials(path)
    for r in mine:
        check_row_against_recording(r, trials[int(r["index"])], SHORT_GOAL_X_M)


def test_tiny_live_first_session_over_zenoh(tiny):
    """The first subject's session alone: both conditions driven live, one recording."""
    rows = tiny.run("S01")
    assert [(r["subject"], r["status"], r["executor"]) for r in rows] == [("S01", "finished", "live")] * 2
    assert {r["mode"] for r in rows} == {"NG", "CG"}
    [mcap] = sorted((tiny.store / "sessions").glob("*.mcap"))
    check_session_recording(mcap, rows)


def test_tiny_live_protocol_over_zenoh(tiny):
    """The second subject's session joins the first's store: both Latin-square orders, one
    recording per session, the conditions' effect, the report."""
    rows, store = tiny.run("S01", "S02"), tiny.store
    assert [(r["subject"], r["status"], r["executor"]) for r in rows] == \
        [("S01", "finished", "live")] * 2 + [("S02", "finished", "live")] * 2
    assert {r["mode"] for r in rows if r["subject"] == "S01"} == {"NG", "CG"}
    assert [r["mode"] for r in rows[:2]] != [r["mode"] for r in rows[2:]]  # the two Latin-square orders
    assert all(r["end_reason"] == "goal_line" for r in rows)  # the world is reset: every trial reaches it

    mcaps = sorted((store / "sessions").glob("*.mcap"))
    assert [p.name.split("-")[0] for p in mcaps] == ["S01", "S02"]  # one recording per session
    for path in mcaps:
        check_session_recording(path, rows)

    # the same simulated person in the same world, from the same start: a condition's two trials
    # (one per session) agree closely, the two conditions differ by more (what the guidance did)
    by_mode = {mode: [float(r["time_s"]) for r in rows if r["mode"] == mode] for mode in ("NG", "CG")}
    spread = max(abs(a - b) for a, b in by_mode.values())
    gap = abs(sum(by_mode["NG"]) - sum(by_mode["CG"])) / 2
    print(f"\ncompletion times {by_mode}: within a condition <= {spread:.2f} s, between {gap:.2f} s")
    assert spread < gap

    report = subprocess.run([sys.executable, "-m", "lbg_net.cli", "study", "report", str(tiny.protocol), "--out",
                             str(tiny.out)], capture_output=True, text=True, timeout=120)
    assert report.returncode == 0, report.stderr
    assert "guidance_torque_rms_nm" in (store / "report" / "table.txt").read_text()
