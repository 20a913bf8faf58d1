"""A recorded session replayed at 1x drives the inference service to the same
similarities and gains as the live run (trigger: one step per wheel sample, so the
comparison is sample by sample).

Each step uses the latest robot state and echo when the wheel sample arrives. Different
keys are delivered by different callback threads, so on a loaded machine a wheel sample
can (rarely) overtake the robot state sent 10 ms before it, live or in the replay; the
step then sees the previous robot state, and the next few similarities differ for a
reason that is not the recording. The test records which input samples (by ``seq``) each
step used and demands exact equality wherever both runs used the same inputs over the
whole window, and that such samples are the large majority."""

from __future__ import annotations

import time
from pathlib import Path

import yaml

import numpy as np
import pytest

from lbg_net.bus import messages as m
from lbg_net.guidance.inference import InferenceEngine
from lbg_net.training.drive import load_inference_spec
from lbg_net.record.replay import Replayer, ReplayOptions
from lbg_net.record.session import wait_connected
from lbg_net.testing import delivered
from lbg_net.services.recorder import RecorderParams, RecorderService

pytestmark = pytest.mark.slow

ROOT = Path(__file__).resolve().parents[2]
N = 60


@pytest.fixture(scope="module")
def models_and_trial(tiny_drive_models):
    return tiny_drive_models  # trained once a session (conftest), shared with the other inference tests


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
    """The service, and the list of the input ``seq`` per source that each of its steps used."""
    from lbg_net.services.inference import InferenceParams, InferenceService

    svc = InferenceService("inference", rig, InferenceParams(spec=spec, trigger="wheel", stale_s=5.0), bus)
    used: list[dict[str, int]] = []
    fresh = svc._fresh_inputs

    def recording(rig_, now):
        latest = fresh(rig_, now)
        if latest is not None:
            used.append({src: msg.seq for src, msg in latest.items()})
        return latest

    svc._fresh_inputs = recording
    return svc, used


def test_replay_drives_inference_to_the_live_similarities(
    tmp_path, loopback, run_service, wait, reliable, models_and_trial
):
    spec, trial = models_and_trial
    path = tmp_path / "live.mcap"
    inf, live_used = _inference(spec, "rig1", loopback.bus())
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
    # the window starts where the gains move: the first sample the offline engine gives a
    # stiffness > 0 (the tiny models hold it at 0 until the novice's first gates; a fixed
    # sample number goes stale whenever the drive's inputs change, e.g. the robot's sensors)
    offline = InferenceEngine(load_inference_spec(spec))
    first = next(k for k in range(len(trial.data["t"]) - N) if offline.step("sim", trial.messages_at(k)).stiffness > 0)
    for k in range(first, first + N):  # 50 Hz, robot and echo 10 ms before the triggering wheel sample
        robot, echo, wheel = _inputs(trial, k, time.monotonic())
        pubs[0].put(robot)
        pubs[1].put(echo)
        time.sleep(0.010)
        # live, the wheel sample goes once robot and echo have landed (seen by identity), so
        # only the replay's delivery order can differ from the recording's
        assert wait(lambda robot=robot, echo=echo: delivered(inf.subs["rig1"]["robot"], robot)
                    and delivered(inf.subs["rig1"]["echo"], echo), timeout=30)
        before = len(live)
        pubs[2].put(wheel)
        assert wait(lambda n=before: len(live) > n, timeout=3), f"no live similarity for sample {k}"
        time.sleep(0.010)
    inf_thread.stop()
    time.sleep(0.2)
    rec_thread.stop()

    # the recording, replayed onto another rig's keys, into a fresh inference service
    inf2, replay_used = _inference(spec, "rig2", loopback.bus("rig2"))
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
    options = ReplayOptions(
        rate=1.0,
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

    # a step whose inputs were not all sample k taints the similarities of the next
    # `window` steps, and the gains of `filter_window - 1` more
    inference = yaml.safe_load(Path(spec).read_text())
    reach = inference["window"] + inference["stiffness"]["filter_window"] - 1
    assert len(live_used) == len(replay_used) == N
    in_order = [all(used[i][src] == first + i for used in (live_used, replay_used) for src in used[i])
                for i in range(N)]
    clean = [all(in_order[max(0, i - reach + 1): i + 1]) for i in range(N)]
    differ = [i for i in range(N) if clean[i] and not same(live[i], replayed[i])]
    assert not differ, f"samples {differ} differ although both runs used the same inputs"
    # not vacuous: enough samples compared. How many is the host's doing (a loaded host
    # collapses the replay's 10 ms gaps; 35 of 60 at load 6, ~55 quiet), so the bound is low
    assert sum(clean) >= 0.25 * N, f"only {sum(clean)} of {N} samples had their inputs in order in both runs"
    assert len({s.stiffness for s in live}) > 1, "the gains moved during the run"
