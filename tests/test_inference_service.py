"""The inference service over real Zenoh publishes what the offline engine computes."""

import threading
import time
from pathlib import Path

import numpy as np
import pytest

from lbg_net.bus import messages as m
from lbg_net.guidance.inference import InferenceEngine
from lbg_net.services.inference import InferenceParams, InferenceService
from lbg_net.testing import delivered, connector_config, wait_for
from lbg_net.training.drive import DriveTrainingConfig, load_inference_spec
from lbg_net.study.ch4 import preregistered_training
from lbg_net.bus.transport import Bus
from tests.conftest import TINY_DRIVE_TRAINING

ROOT = Path(__file__).resolve().parents[1]
TINY = preregistered_training(DriveTrainingConfig(**TINY_DRIVE_TRAINING))


@pytest.fixture(scope="module")
def tiny_models(tiny_drive_models):
    return tiny_drive_models  # trained once a session (conftest), shared with the other inference tests


def messages_at(trial, k):
    msgs = trial.messages_at(k)
    return msgs["wheel"], msgs["robot"], msgs["echo"]


def test_published_similarity_equals_offline_engine(bus_pair, tiny_models):
    spec_path, trial = tiny_models
    pub_bus, obs_bus, endpoint = bus_pair
    got = []
    obs_bus.subscriber(m.SIMILARITY, got.append)
    setpoints = []
    obs_bus.subscriber(m.SETPOINTS, setpoints.append)
    svc = InferenceService("inference", "test", InferenceParams(spec=spec_path, trigger="wheel", stale_s=5.0),
                           Bus.open(connector_config(endpoint), "test"))
    thread = threading.Thread(target=svc.run)
    thread.start()
    pubs = {name: pub_bus.publisher(t) for name, t in (("wheel", m.WHEEL_STATE), ("robot", m.ROBOT_STATE),
                                                        ("echo", m.ULTRASONIC))}
    offline = InferenceEngine(load_inference_spec(spec_path))
    expected = []
    n = 60
    try:
        assert wait_for(lambda: svc.state == "running", timeout=10)
        time.sleep(0.5)
        for k in range(200, 200 + n):
            wheel, robot, echo = messages_at(trial, k)
            pubs["robot"].put(robot)
            pubs["echo"].put(echo)
            # robot and echo have landed before the triggering wheel sample (seen by identity)
            assert wait_for(lambda robot=robot, echo=echo: delivered(svc.subs["test"]["robot"], robot)
                            and delivered(svc.subs["test"]["echo"], echo), timeout=30)
            before = len(got)
            pubs["wheel"].put(wheel)
            assert wait_for(lambda before=before: len(got) > before, timeout=3), f"no similarity for sample {k}"
            expected.append(offline.step("test", {"wheel": wheel, "robot": robot, "echo": echo}))
    finally:
        svc.request_stop()
        thread.join(5)
    assert len(got) == n
    for live, ref in zip(got, expected):
        assert live.models == ref.model_names
        np.testing.assert_allclose(live.scores, ref.scores, rtol=1e-9)
        assert live.stiffness == pytest.approx(ref.stiffness, rel=1e-9, abs=1e-12)
        assert live.damping == pytest.approx(ref.damping, rel=1e-9, abs=1e-12)
    assert wait_for(lambda: len(setpoints) == n)
    assert setpoints[-1].steer_rad == pytest.approx(expected[-1].setpoints["steer"][0], rel=1e-9)
    # gains are modulated from the scores and stay inside the configured range
    assert all(0.0 <= s.stiffness <= TINY.stiffness_max + 1e-12 for s in got)


def test_missing_model_file_stops_at_start(tmp_path):
    from lbg_net.bus.config import build
    from lbg_net.errors import ConfigError

    with pytest.raises(ConfigError, match="inference spec file not found"):
        build(InferenceParams, {"spec": "nope.yaml"}, file=str(tmp_path / "x.yaml"), key="params")


def test_far_out_observation_gives_max_gain_not_nan(tiny_models):
    spec_path, trial = tiny_models
    engine = InferenceEngine(load_inference_spec(spec_path))
    wheel, robot, echo = messages_at(trial, 100)
    far = m.RobotState(**{**robot.__dict__, "x_m": 900.0, "y_m": -900.0})
    outs = [engine.step("r", {"wheel": wheel, "robot": far, "echo": echo}) for _ in range(8)]
    kmax = load_inference_spec(spec_path).stiffness.modulation.k_max
    assert all(np.isfinite(o.stiffness) for o in outs)
    assert outs[-1].stiffness == pytest.approx(kmax)
    assert all(np.isfinite(v) for o in outs for pair in o.setpoints.values() for v in pair)


def _same_output(a, b, rel=1e-12):
    assert a.model_names == b.model_names
    np.testing.assert_allclose(a.scores, b.scores, rtol=rel)
    assert a.stiffness == pytest.approx(b.stiffness, rel=rel, abs=1e-15)
    assert a.damping == pytest.approx(b.damping, rel=rel, abs=1e-15)
    for axis, pair in b.setpoints.items():
        np.testing.assert_allclose(a.setpoints[axis], pair, rtol=rel, atol=1e-15)


def test_step_many_equals_stepping_each_rig(tiny_models):
    """The batched step (what the timer-driven service runs) gives every rig exactly what
    stepping it alone gives: rigs at different phases, one far out, one joining late, one
    missing an input for a while (no output, window continues), one reset."""
    spec_path, trial = tiny_models
    spec = load_inference_spec(spec_path)
    alone, batched = InferenceEngine(spec), InferenceEngine(spec)
    for p in range(40):
        latest = {}
        for i, rig in enumerate(("a", "b", "far", "late", "gap")):
            if rig == "late" and p < 15:
                continue
            wheel, robot, echo = messages_at(trial, 100 + 9 * i + p)
            if rig == "far":
                robot = m.RobotState(**{**robot.__dict__, "x_m": 900.0 + p, "y_m": -900.0})
            msgs = {"wheel": wheel, "robot": robot, "echo": echo}
            if rig == "gap" and 10 <= p < 14:
                del msgs["robot"]
            latest[rig] = msgs
        if p == 20:
            alone.reset("a")
            batched.reset("a")
        outs = batched.step_many(latest)
        assert set(outs) == set(latest)
        for rig, msgs in latest.items():
            want = alone.step(rig, msgs)
            if want is None:
                assert outs[rig] is None
            else:
                _same_output(outs[rig], want)
    assert outs["far"].stiffness == pytest.approx(spec.stiffness.modulation.k_max)


def test_timer_mode_serves_several_rigs_with_what_the_engine_computes(tiny_models, tmp_path):
    """Timer trigger, three rigs over Zenoh: two with held inputs, one without. Each live rig's
    similarity settles on what the offline engine gives for its own inputs; the rig without
    inputs publishes nothing."""
    from lbg_net.testing import listener_config

    spec_path, trial = tiny_models
    cfg, endpoint = listener_config()
    pub_bus = Bus.open(cfg, "a")
    obs_bus = Bus.open(connector_config(endpoint), "a")
    rigs = ("a", "b", "silent")
    got = {rig: [] for rig in rigs}
    for rig in rigs:
        obs_bus.subscriber(m.SIMILARITY, got[rig].append, rig=rig)
    svc = InferenceService("inference", "a", InferenceParams(spec=spec_path, rigs=rigs, stale_s=5.0),
                           Bus.open(connector_config(endpoint), "a"))
    inputs = {"a": messages_at(trial, 150), "b": messages_at(trial, 320)}
    pubs = {rig: [pub_bus.publisher(t, rig=rig) for t in (m.WHEEL_STATE, m.ROBOT_STATE, m.ULTRASONIC)]
            for rig in inputs}
    thread = threading.Thread(target=svc.run)
    thread.start()
    try:
        assert wait_for(lambda: svc.state == "running", timeout=10)

        def publish_and_count():
            for rig, msgs in inputs.items():
                for pub, msg in zip(pubs[rig], msgs):
                    pub.put(msg)
            return all(len(got[rig]) >= 15 for rig in inputs)

        assert wait_for(publish_and_count, timeout=20, period=0.05)
    finally:
        svc.request_stop()
        thread.join(5)
        pub_bus.close()
        obs_bus.close()
    assert got["silent"] == []
    offline = InferenceEngine(load_inference_spec(spec_path))
    for rig, (wheel, robot, echo) in inputs.items():
        for _ in range(15):  # held inputs: the window and the gain filter have settled
            ref = offline.step(rig, {"wheel": wheel, "robot": robot, "echo": echo})
        live = got[rig][-1]
        np.testing.assert_allclose(live.scores, ref.scores, rtol=1e-9)
        assert live.stiffness == pytest.approx(ref.stiffness, rel=1e-9, abs=1e-12)
        assert live.damping == pytest.approx(ref.damping, rel=1e-9, abs=1e-12)
    assert got["a"][-1].scores != got["b"][-1].scores  # each rig is scored on its own inputs


def test_gain_smoother_is_the_moving_average_filter():
    """The engine's batched gain smoothing equals one MovingAverage per rig (warm-up,
    non-finite gains skipped, reset)."""
    from lbg_net.control.filters import MovingAverage
    from lbg_net.guidance.inference import _GainSmoother

    rng = np.random.default_rng(0)
    smoother = _GainSmoother(5)
    filters = {r: MovingAverage(5) for r in "abc"}
    for t in range(30):
        rigs = ["a", "b"] if t < 8 else ["c", "a", "b"]
        gains = rng.uniform(0, 1, len(rigs))
        if t == 12:
            gains[1] = np.nan
        if t == 20:
            smoother.reset("b")
            filters["b"].reset()
        if t % 4 == 3:  # the per-sample path
            got = [smoother.push_one(r, float(g)) for r, g in zip(rigs, gains)]
        else:
            got = smoother.push(rigs, gains)
        want = [filters[r].push(g) for r, g in zip(rigs, gains)]
        np.testing.assert_allclose(got, want, rtol=1e-15)
