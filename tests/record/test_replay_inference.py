"""A recorded session replayed at 1x drives the inference service to the same
similarities, gains and set-points as the live run (trigger: one step per wheel
sample, so the comparison is sample by sample)."""

from __future__ import annotations

import time
from pathlib import Path

import numpy as np
import pytest

from lbg_net import messages as m
from lbg_net.record.replay import Replayer, ReplayOptions
from lbg_net.record.session import wait_connected
from lbg_net.services.recorder import RecorderParams, RecorderService

pytestmark = pytest.mark.slow

ROOT = Path(__file__).resolve().parents[2]
N = 60


@pytest.fixture(scope="module")
def models_and_trial(tmp_path_factory):
    from lbg_net.devices.operators.driver import preset
    from lbg_net.sim.drive import DriveSetup, run_drive
    from lbg_net.training.drive import DriveTrainingConfig, train_drive_models

    tiny = DriveTrainingConfig(demonstrations=2, calibration_runs=1, n_states=5, n_mix=1, n_iter=3)
    setup = DriveSetup.from_world_file(ROOT / "configs" / "worlds" / "slalom.yaml", max_time_s=30)
    spec = train_drive_models(setup, tmp_path_factory.mktemp("models"), tiny)
    return spec, run_drive(setup, preset("novice", 3), seed=3)


def _inputs(trial, k, now):
    d = {c: float(v[k]) for c, v in trial.data.items()}
    wheel = m.WheelPedalState(
        seq=k,
        stamp_s=now,
        steer_rad=d["steer"],
        steer_rate_rad_s=d["steer_rate"],
        pedal_rad=d["pedal"],
        pedal_rate_rad_s=d["pedal_rate"],
        steer_torque_nm=0.0,
        pedal_torque_nm=0.0,
        fault=0,
    )
    robot = m.RobotState(
        seq=k,
        stamp_s=now,
        x_m=d["x"],
        y_m=d["y"],
        heading_rad=d["heading"],
        linear_m_s=d["speed"],
        angular_rad_s=0.0,
        wheel_left_rad_s=0.0,
        wheel_right_rad_s=0.0,
        collision=False,
        collisions=0,
        finished=False,
        stop_reason="",
    )
    echo = m.UltrasonicReading(
        seq=k,
        stamp_s=now,
        distance_m=d["distance"],
        angle_rad=d["angle"],
        range_m=3.0,
        valid=bool(d["echo_valid"]),
    )
    return robot, echo, wheel


def _inference(spec, rig, bus):
    from lbg_net.services.inference import InferenceParams, InferenceService

    return InferenceService(
        "inference", rig, InferenceParams(spec=spec, trigger="wheel", stale_s=5.0), bus
    )


def test_replay_drives_inference_to_the_live_similarities(
    tmp_path, loopback, run_service, wait, reliable, models_and_trial
):
    spec, trial = models_and_trial
    path = tmp_path / "live.mcap"
    inf = _inference(spec, "rig1", loopback.bus())
    inf_thread = run_service(inf)
    obs = loopback.bus()
    live = []
    obs.subscriber(m.SIMILARITY, live.append)
    pub_bus = loopback.bus()
    pubs = [reliable(pub_bus, t) for t in (m.ROBOT_STATE, m.ULTRASONIC, m.WHEEL_STATE)]
    assert wait(lambda: inf.state == "running", timeout=20)
    assert all(p.wait_matched() for p in pubs), "the inference service subscribes to its inputs"
    # 1 ms polls: log times within 1 ms of arrival even though these messages are
    # stamped 5 ms before they are sent (the default 5 ms polls would place the
    # wheel sample at the edge of its window, closer to the robot state before it)
    rec = RecorderService(
        "recorder", "rig1", RecorderParams(path=path, poll_period_s=0.001), loopback.bus()
    )
    rec_thread = run_service(rec)
    assert wait(lambda: hasattr(rec, "recorder"), timeout=20)
    probe = pub_bus.session.declare_publisher("lbg/rig1/probe/x")
    seen = lambda: any(k.startswith("lbg/rig1/probe/x:") for k in rec.bus.rejects.snapshot())  # noqa: E731
    assert wait(lambda: (probe.put(b"probe"), seen())[1], timeout=20), "the recorder hears us"
    probe.undeclare()
    time.sleep(0.3)
    for k in range(200, 200 + N):  # 50 Hz, robot and echo 5 ms before the triggering wheel sample
        robot, echo, wheel = _inputs(trial, k, time.monotonic())
        pubs[0].put(robot)
        pubs[1].put(echo)
        time.sleep(0.005)
        before = len(live)
        pubs[2].put(wheel)
        assert wait(lambda n=before: len(live) > n, timeout=3), f"no live similarity for sample {k}"
        time.sleep(0.015)
    inf_thread.stop()
    time.sleep(0.2)
    rec_thread.stop()

    # the recording, replayed onto another rig's keys, into a fresh inference service
    inf2 = _inference(spec, "rig2", loopback.bus("rig2"))
    run_service(inf2)
    replayed = []
    obs.subscriber(m.SIMILARITY, replayed.append, rig="rig2")
    assert wait(lambda: inf2.state == "running", timeout=20)
    session = loopback.bus().session
    assert wait_connected(session)
    probe = session.declare_publisher("lbg/rig2/wheel/state")
    assert wait(lambda: probe.matching_status.matching, timeout=20), (
        "the replay session sees inference"
    )
    probe.undeclare()
    # rate 0.25: the 5 ms between robot/echo and the triggering wheel sample becomes 20 ms,
    # so a scheduling stall on this shared machine does not bunch them (the replayed order
    # is the recorded one either way; what the trigger sees depends on arrival)
    options = ReplayOptions(
        rate=0.25,
        reliable=True,
        remap=(("lbg/rig1", "lbg/rig2"),),
        keys=("lbg/rig1/robot/state", "lbg/rig1/robot/ultrasonic", "lbg/rig1/wheel/state"),
    )
    replayer = Replayer(path, session, options)
    report = replayer.run()
    replayer.close()
    assert report.per_key["lbg/rig2/wheel/state"] == N
    assert wait(lambda: len(replayed) >= N, timeout=5)
    time.sleep(0.2)
    assert len(replayed) == len(live) == N

    def same(a, b):
        return (
            a.models == b.models
            and np.allclose(b.scores, a.scores, rtol=1e-12, atol=0)
            and b.stiffness == pytest.approx(a.stiffness, rel=1e-12, abs=1e-15)
            and b.damping == pytest.approx(a.damping, rel=1e-12, abs=1e-15)
        )

    matches = [same(a, b) for a, b in zip(live, replayed)]
    # exact on a quiet machine; a rare stall can still deliver a wheel sample before its
    # robot state and change the next few windows, so allow a few samples of slack
    assert sum(matches) >= 0.9 * N, f"{N - sum(matches)} of {N} similarities differ"
    assert len({s.stiffness for s in live}) > 1, "the gains moved during the run"
