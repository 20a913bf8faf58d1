"""Viewer: live telemetry over a real bus into an .rrd, a recording shown without
the bus, decimation, and the missing-rerun error. Files are read back with
Rerun's own reader (rerun.chunk.RrdReader)."""

from __future__ import annotations

import json
import math
import sys
import threading
import time

import numpy as np
import pytest
from lbg_net.services.viewer import ViewerParams, ViewerService

from lbg_net.bus.messages import (
    ROBOT_STATE,
    SETPOINTS,
    ULTRASONIC,
    WHEEL_STATE,
    RobotState,
    Setpoints,
    UltrasonicReading,
    WheelPedalState,
    encode,
)
from lbg_net.record.schema import envelope
from lbg_net.viz.recording import view_recording
from lbg_net.record.writer import McapLog, WriterOptions
from lbg_net.viz.telemetry import DisplayParams, RerunMissing, Sink, require_rerun

WORLD = {
    "circles": [[2.0, 0.35, 0.25]],
    "segments": [[-1.0, 1.2, 10.0, 1.2]],
    "goal_x_m": 9.0,
    "route": [[0.0, 0.0], [9.0, 0.0]],
}


def _wheel(i, t):
    return WheelPedalState(
        seq=i,
        stamp_s=t,
        steer_rad=0.3 * math.sin(i / 50),
        steer_rate_rad_s=0.0,
        pedal_rad=0.1 + 0.001 * i,
        pedal_rate_rad_s=0.0,
        steer_torque_nm=0.01 * (i % 5),
        pedal_torque_nm=0.0,
        fault=0,
    )


def _robot(i, t):
    return RobotState(
        seq=i,
        stamp_s=t,
        x_m=0.05 * i,
        y_m=0.2 + 0.01 * i,
        heading_rad=0.1,
        linear_m_s=0.4,
        angular_rad_s=0.0,
        wheel_left_rad_s=1.0,
        wheel_right_rad_s=1.0,
        collision=False,
        collisions=0,
        finished=False,
        stop_reason="",
    )


def test_live_viewer_saves_rrd_with_decimated_series(tmp_path, loopback_bus, read_rrd):
    rrd = tmp_path / "live.rrd"
    svc = ViewerService(
        "viewer",
        "rig1",
        ViewerParams(sink="save", save=rrd, display=DisplayParams(max_rate_hz=50)),
        loopback_bus(),
    )
    thread = threading.Thread(target=svc.run, daemon=True)
    thread.start()
    pub_bus = loopback_bus()
    wheel, sp = pub_bus.publisher(WHEEL_STATE), pub_bus.publisher(SETPOINTS)
    robot, echo = pub_bus.publisher(ROBOT_STATE), pub_bus.publisher(ULTRASONIC)
    deadline = time.monotonic() + 20
    while not hasattr(svc, "_subs") and time.monotonic() < deadline:
        time.sleep(0.02)
    time.sleep(0.5)  # subscription reaches the publisher
    steer_sent, poses_sent = set(), set()
    t0 = time.monotonic()
    for i in range(1000):  # 2 s of 500 Hz wheel state
        m = _wheel(i, time.monotonic())
        wheel.put(m)
        steer_sent.add(m.steer_rad)
        if i % 10 == 0:
            sp.put(
                Setpoints(
                    seq=i,
                    stamp_s=time.monotonic(),
                    steer_rad=0.2,
                    steer_rate_rad_s=0.0,
                    pedal_rad=0.1,
                    pedal_rate_rad_s=0.0,
                )
            )
            r = _robot(i // 10, time.monotonic())
            robot.put(r)
            poses_sent.add((r.x_m, -r.y_m))
            echo.put(
                UltrasonicReading(
                    seq=i,
                    stamp_s=time.monotonic(),
                    distance_m=1.0,
                    angle_rad=0.1,
                    range_m=3.0,
                    valid=True,
                )
            )
        time.sleep(max(0.0, t0 + (i + 1) / 500 - time.monotonic()))
    time.sleep(0.3)
    svc.request_stop()
    thread.join(20)
    assert not thread.is_alive()
    data = read_rrd(rrd)
    for entity in (
        "/angles/steer",
        "/angles/steer_setpoint",
        "/angles/pedal",
        "/effort/torque/steer",
        "/map/robot/pose",
        "/map/robot/trail",
        "/map/robot/beam",
        "/map/robot/echo",
        "/health/viewer/p99_late_ms",
        "/events",
    ):
        assert entity in data, f"{entity} missing (have {sorted(data)})"
    steer = [v[0] for v in data["/angles/steer"]["Scalars:scalars"]]
    shown_at = np.array([t.value for t in data["/angles/steer"]["time"]])
    gaps = np.diff(shown_at) / 1e9
    assert len(steer) >= 30 and gaps.min() >= 0.0199  # never faster than the 50 Hz display rate
    # ... and close to it for a 500 Hz stream: within 10 ms, plus what the viewer's own loop
    # reports it ran late (its health, in the same recording) on a busy host
    late_s = max(v[0] for v in data["/health/viewer/p99_late_ms"]["Scalars:scalars"]) / 1e3
    assert np.median(gaps) < 0.03 + late_s, (np.median(gaps), late_s)
    assert set(steer) <= steer_sent  # every shown value was on the bus
    poses = {tuple(p[0]) for p in data["/map/robot/pose"]["Points2D:positions"]}
    assert poses and all(
        any(abs(a - x) < 1e-6 and abs(b - y) < 1e-6 for x, y in poses_sent) for a, b in poses
    )
    assert svc.logger.skipped > 800  # the 500 Hz stream was decimated before decoding


def test_view_recording_without_bus(tmp_path, read_rrd):
    mcap = tmp_path / "s.mcap"
    log = McapLog(mcap, WriterOptions(), {"world": json.dumps(WORLD)})
    for i in range(100):  # 2 s at 50 Hz
        r = _robot(i, 10.0 + i * 0.02)
        log.write(
            "lbg/rig1/robot/state", encode(r), 5_000_000_000 + i * 20_000_000, envelope(encode(r))
        )
    log.write("lbg/rig1/junk/x", b"\x01\x02", 7_000_000_000, None)
    log.finish({})
    rrd = tmp_path / "s.rrd"
    rep = view_recording(mcap, Sink("save", path=str(rrd)), DisplayParams(map_rate_hz=10))
    assert rep.skipped_channels == {"@rejected/lbg/rig1/junk/x": "not decodable"}
    data = read_rrd(rrd)
    assert (
        "/map/world/obstacles" in data and "/map/world/walls" in data and "/map/world/goal" in data
    )
    obstacle = data["/map/world/obstacles"]["LineStrips2D:strips"][0][0]
    assert all(abs(math.hypot(x - 2.0, -y - 0.35) - 0.25) < 1e-5 for x, y in obstacle)
    poses = [tuple(p[0]) for p in data["/map/robot/pose"]["Points2D:positions"]]
    assert 19 <= len(poses) <= 21  # 10 Hz display of 2 s
    # the first pose and its time come straight from the recording
    assert poses[0] == pytest.approx((0.0, -0.2))
    t = data["/map/robot/pose"]["time"][0]
    assert t.value == 5_000_000_000


def test_display_params_validation():
    with pytest.raises(ValueError):
        DisplayParams(max_rate_hz=0)
    with pytest.raises(ValueError):
        Sink("save")
    with pytest.raises(ValueError):
        ViewerParams(sink="connect")


def test_missing_rerun_is_a_clear_error(monkeypatch):
    monkeypatch.setitem(sys.modules, "rerun", None)
    with pytest.raises(RerunMissing, match=r"pip install 'lbg-net\[viz\]'"):
        require_rerun()


def test_stylus_similarity_and_health_from_a_recording(tmp_path, read_rrd, capsys):
    from lbg_net.cli import main as cli
    from lbg_net.bus.messages import Health, Similarity, StylusImpedanceCommand, StylusState

    mcap = tmp_path / "stylus.mcap"
    log = McapLog(mcap, WriterOptions(), {})
    path_pts = (0.0, 0.0, 0.0, 0.1, 0.0, 0.0, 0.2, 0.0, 0.0)
    msgs = []
    for i in range(10):  # 10 Hz: below every display rate, so nothing is decimated
        t = 1.0 + 0.1 * i
        msgs.append(
            StylusState(
                seq=i,
                stamp_s=t,
                position_m=(0.01 * i, 0.0, 0.0),
                velocity_m_s=(0.1, 0.0, 0.0),
                force_n=(0.0, 2.0, 0.0),
                buttons=0,
                fault=0,
            )
        )
        msgs.append(
            StylusImpedanceCommand(
                seq=i,
                stamp_s=t,
                stiffness=300.0,
                damping=4.0,
                force_limit=3.0,
                valid_until_s=t + 0.1,
                path_m=path_pts,
            )
        )
        msgs.append(
            Similarity(
                seq=i,
                stamp_s=t,
                models=("expert", "novice"),
                scores=(-1.0 * i, float("-inf")),
                stiffness=50.0 + i,
                damping=1.0,
            )
        )
        msgs.append(
            Health(
                seq=i,
                stamp_s=t,
                service="phantom",
                state="running" if i < 5 else "fault",
                rate_hz=1000.0,
                cycles=100 * i,
                late_cycles=i,
                max_late_s=0.002,
                p99_late_s=0.0005,
                rejected={"x:range": i},
                detail="device unplugged" if i >= 5 else "",
            )
        )
    keys = {
        StylusState: "phantom/state",
        StylusImpedanceCommand: "guidance/impedance/stylus",
        Similarity: "inference/similarity",
        Health: "phantom/health",
    }
    for k, msg in enumerate(msgs):
        log.write(
            f"lbg/rig1/{keys[type(msg)]}",
            encode(msg),
            10**9 * 100 + k * 25_000_000,
            envelope(encode(msg)),
        )
    log.finish({})
    rrd = tmp_path / "stylus.rrd"
    assert cli(["view", str(mcap), "--save", str(rrd)]) == 0
    assert "40 messages, 40 shown" in capsys.readouterr().out
    data = read_rrd(rrd)
    force = data["/stylus/force"]
    assert force["Arrows3D:vectors"][0][0] == pytest.approx([0.0, 0.02, 0.0])  # 2 N x 0.01 m/N
    assert force["Arrows3D:origins"][3][0] == pytest.approx([0.03, 0.0, 0.0])
    np.testing.assert_allclose(
        data["/stylus/reference"]["LineStrips3D:strips"][0][0],
        [[0.0, 0.0, 0.0], [0.1, 0.0, 0.0], [0.2, 0.0, 0.0]],
        rtol=1e-6,
    )
    assert len(data["/stylus/trail"]["LineStrips3D:strips"][-1][0]) == 10
    assert [v[0] for v in data["/similarity/expert"]["Scalars:scalars"]] == [
        -1.0 * i for i in range(10)
    ]
    assert "/similarity/novice" not in data  # -inf is not drawn
    assert [v[0] for v in data["/gains/model/K"]["Scalars:scalars"]] == [
        50.0 + i for i in range(10)
    ]
    assert [v[0] for v in data["/gains/stylus/K"]["Scalars:scalars"]] == [300.0] * 10
    assert [v[0] for v in data["/health/phantom/rejected"]["Scalars:scalars"]] == [
        float(i) for i in range(10)
    ]
    events = data["/events"]["TextLog:text"]
    assert [e[0] for e in events] == [
        "phantom: new -> running",
        "phantom: running -> fault: device unplugged",
    ]


def test_cli_live_view_saves_rrd(tmp_path, loopback_bus, read_rrd):
    import socket

    from lbg_net.cli import main as cli
    from lbg_net.bus.config import SessionConfig
    from lbg_net.bus.transport import Bus, open_session

    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        endpoint = f"tcp/127.0.0.1:{s.getsockname()[1]}"
    pub_bus = Bus(open_session(SessionConfig(listen=(endpoint,), connect=())), "rig7")
    pub = pub_bus.publisher(WHEEL_STATE)
    stop = threading.Event()

    def publish():
        i = 0
        while not stop.is_set():
            pub.put(_wheel(i, time.monotonic()))
            i += 1
            time.sleep(0.005)

    t = threading.Thread(target=publish, daemon=True)
    t.start()
    rrd = tmp_path / "cli.rrd"
    try:
        code = cli(
            [
                "view",
                "--bus",
                endpoint,
                "--rig",
                "rig7",
                "--save",
                str(rrd),
                "--duration",
                "2.5",
                "--max-rate",
                "10",
            ]
        )
    finally:
        stop.set()
        t.join()
        pub_bus.close()
    assert code == 0
    data = read_rrd(rrd)
    n = len(data["/angles/steer"]["Scalars:scalars"])
    assert 5 <= n <= 26, f"{n} rows at 10 Hz over at most 2.5 s"


@pytest.mark.slow
def test_connect_sends_to_a_remote_viewer(tmp_path, read_rrd, capsys):
    """``--connect URL``: a Rerun receiver (``rerun --port P --save F``, the same gRPC
    endpoint an operator station's viewer listens on) gets the telemetry."""
    import shutil
    import os
    import signal
    import socket
    import subprocess

    from lbg_net.cli import main as cli

    exe = shutil.which("rerun")
    if exe is None:
        pytest.skip("no rerun executable")
    mcap = tmp_path / "s.mcap"
    log = McapLog(mcap, WriterOptions(), {"world": json.dumps(WORLD)})
    for i in range(50):
        r = _robot(i, 10.0 + i * 0.05)
        log.write("lbg/rig1/robot/state", encode(r), 10**12 + i * 50_000_000, envelope(encode(r)))
    log.finish({})
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    received = tmp_path / "remote.rrd"
    proc = subprocess.Popen(
        [exe, "--port", str(port), "--save", str(received)],
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
        start_new_session=True,  # the rerun wrapper starts the viewer binary as a child: stop both
    )
    try:
        deadline = time.monotonic() + 20
        while time.monotonic() < deadline:
            with socket.socket() as s:
                if s.connect_ex(("127.0.0.1", port)) == 0:
                    break
            time.sleep(0.1)
        assert cli(["view", str(mcap), "--connect", f"rerun+http://127.0.0.1:{port}/proxy"]) == 0
        time.sleep(1.0)
    finally:
        os.killpg(proc.pid, signal.SIGTERM)
        proc.wait(10)
    data = read_rrd(received)
    assert len(data["/map/robot/pose"]["Points2D:positions"]) == 50
    assert "/map/world/obstacles" in data


def test_a_bad_world_in_the_manifest_does_not_stop_the_view(tmp_path, read_rrd):
    mcap = tmp_path / "s.mcap"
    log = McapLog(mcap, WriterOptions(), {"world": json.dumps({"circles": [[1.0, 0.0, -0.5]]})})
    r = _robot(0, 1.0)
    log.write("lbg/rig1/robot/state", encode(r), 10**12, envelope(encode(r)))
    log.finish({})
    rrd = tmp_path / "s.rrd"
    rep = view_recording(mcap, Sink("save", path=str(rrd)))
    data = read_rrd(rrd)
    assert rep.logged == 1 and "/map/robot/pose" in data and "/map/world/obstacles" not in data


def test_study_trial_markers_show_the_current_trial(tmp_path, read_rrd, capsys):
    from lbg_net.bus.messages import STUDY_TRIAL, StudyTrial
    from lbg_net.cli import main as cli

    mcap = tmp_path / "study.mcap"
    log = McapLog(mcap, WriterOptions(), {})
    for k, (phase, reason) in enumerate([("start", ""), ("end", "goal_line"), ("start", ""),
                                         ("aborted", "abort key")]):
        msg = StudyTrial(seq=k, stamp_s=1.0 + k, study="ch4", subject="S03", condition="MG-VIC",
                         guidance="mg_vic", study_phase="test", index=k // 2, phase=phase, end_reason=reason)
        log.write(STUDY_TRIAL.key("rig1"), encode(msg), 10**9 * 100 + k * 10**9, envelope(encode(msg)))
    log.finish({})
    rrd = tmp_path / "study.rrd"
    assert cli(["view", str(mcap), "--save", str(rrd)]) == 0
    texts = [e[0] for e in read_rrd(rrd)["/study/trial"]["TextLog:text"]]
    assert texts == ["ch4 S03 trial 1 (test): MG-VIC [mg_vic] start",
                     "ch4 S03 trial 1 (test): MG-VIC [mg_vic] end (goal_line)",
                     "ch4 S03 trial 2 (test): MG-VIC [mg_vic] start",
                     "ch4 S03 trial 2 (test): MG-VIC [mg_vic] aborted (abort key)"]
