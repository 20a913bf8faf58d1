"""Recordings as training data: field selection, alignment, time and label
segmentation, errors, and the load_sequences suffix hook."""

from __future__ import annotations

import json

import numpy as np
import pytest

from lbg_net.bus.messages import RobotState, StylusState, encode
from lbg_net.record.data import load_mcap, load_mcap_sequences
from lbg_net.record.reader import RecordingError
from lbg_net.record.schema import envelope
from lbg_net.record.writer import McapLog, WriterOptions

T0 = 1_000_000_000_000


def _robot(i, x, collision=False):
    return RobotState(
        seq=i,
        stamp_s=1.0 + i * 0.02,
        x_m=x,
        y_m=0.0,
        heading_rad=0.0,
        linear_m_s=0.0,
        angular_rad_s=0.0,
        wheel_left_rad_s=0.0,
        wheel_right_rad_s=0.0,
        collision=collision,
        collisions=0,
        finished=False,
        stop_reason="",
    )


def _put(log, key, msg, t_ns):
    log.write(key, encode(msg), t_ns, envelope(encode(msg)))


@pytest.fixture
def session(tmp_path, messages):
    """1 s: wheel state at 500 Hz (t = 2 ms·i), robot state at 50 Hz (1 ms before
    every 10th wheel state from the 3rd), colliding between 0.4 and 0.6 s."""
    path = tmp_path / "demo.mcap"
    log = McapLog(path, WriterOptions(), {"label": "expert", "world": ""})
    wheel, robot = [], []
    for i in range(500):
        t = i * 2_000_000
        if i % 10 == 2:
            j = len(robot)
            r = _robot(j, 0.01 * j, collision=0.4 <= t / 1e9 < 0.6)
            _put(log, "lbg/rig1/robot/state", r, T0 + t - 1_000_000)
            robot.append((t - 1_000_000, r))
        w = messages["wheel_state"](i, 1.0 + i * 0.002)
        _put(log, "lbg/rig1/wheel/state", w, T0 + t)
        wheel.append((t, w))
    log.finish({})
    return path, wheel, robot


def test_fields_are_aligned_on_the_first_fields_key(session):
    path, wheel, robot = session
    data = load_mcap_sequences(
        path, ["wheel/state:steer_rad", "robot/state:x_m"], names=["steer", "x"]
    )
    assert data.feature_names == ["steer", "x"] and len(data) == 1
    X = data.sequences[0]
    first_robot_t = robot[0][0]
    expected = []
    for t, w in wheel:
        before = [r for tr, r in robot if tr <= t]
        if before:
            expected.append((w.steer_rad, before[-1].x_m))
    assert X.shape == (len(expected), 2)
    np.testing.assert_array_equal(X, np.array(expected))
    assert all(t >= first_robot_t for t, _ in wheel[-len(expected) :])


def test_time_ranges(session):
    path, wheel, _ = session
    ranges = [(0.1, 0.3), (0.5, 0.6)]
    data = load_mcap_sequences(
        path, ["lbg/rig1/wheel/state:steer_rad"], time_ranges=ranges, default_label="a"
    )
    t_first = wheel[0][0]
    for (t0, t1), seq in zip(ranges, data.sequences):
        want = [w.steer_rad for t, w in wheel if t0 <= (t - t_first) / 1e9 < t1]
        np.testing.assert_array_equal(seq[:, 0], want)
    assert data.labels == ["a@0.1-0.3", "a@0.5-0.6"]


def test_label_segments(session):
    path, wheel, robot = session
    data = load_mcap_sequences(path, ["wheel/state:steer_rad"], label="robot/state:collision")
    assert len(data) == 1 and data.labels == ["True"]
    colliding_from = next(t for t, r in robot if r.collision)
    colliding_to = next(t for t, r in robot if t > colliding_from and not r.collision)
    want = [w.steer_rad for t, w in wheel if colliding_from <= t < colliding_to]
    np.testing.assert_array_equal(data.sequences[0][:, 0], want)
    both = load_mcap_sequences(
        path, ["wheel/state:steer_rad"], label="robot/state:collision", label_values={True, False}
    )
    assert both.labels == ["False", "True", "False"]


def test_errors_name_what_is_missing(session, tmp_path, messages):
    path, _, _ = session
    with pytest.raises(
        RecordingError, match=r"no channel for phantom/state:x_m .*lbg/rig1/wheel/state"
    ):
        load_mcap_sequences(path, ["phantom/state:x_m"])
    with pytest.raises(RecordingError, match=r"has no field 'steer'.*steer_rad"):
        load_mcap_sequences(path, ["wheel/state:steer"])
    with pytest.raises(ValueError, match="KEY:FIELD"):
        load_mcap_sequences(path, ["steer_rad"])
    two = tmp_path / "two.mcap"
    log = McapLog(two, WriterOptions(), {})
    for rig in ("rig1", "rig2"):
        _put(log, f"lbg/{rig}/wheel/state", messages["wheel_state"](0, 1.0), T0)
    log.finish({})
    with pytest.raises(RecordingError, match="matches both"):
        load_mcap_sequences(two, ["wheel/state:steer_rad"])
    assert len(load_mcap_sequences(two, ["lbg/rig2/wheel/state:steer_rad"], min_length=1)) == 1


def test_training_hook_through_load_sequences(session, monkeypatch):
    from lbg_net.models import data as model_data

    path, wheel, _ = session
    monkeypatch.setitem(model_data.LOADERS, ".mcap", load_mcap)
    data = model_data.load_sequences(path, ["theta_s", "theta_s_dot"])
    assert data.labels == ["expert"] and data.units == ["rad", "rad/s"]
    np.testing.assert_array_equal(data.sequences[0][:, 0], [w.steer_rad for _, w in wheel])
    np.testing.assert_array_equal(data.sequences[0][:, 1], [w.steer_rate_rad_s for _, w in wheel])


def test_stylus_features_with_acceleration(tmp_path):
    path = tmp_path / "stylus.mcap"
    log = McapLog(path, WriterOptions(), {"label": "up"})
    for i in range(200):  # 1 kHz, velocity ramps at 0.5 m/s^2 in y
        t = i * 1e-3
        m = StylusState(
            seq=i,
            stamp_s=5.0 + t,
            position_m=(0.0, 0.25 * t * t, 0.0),
            velocity_m_s=(0.0, 0.5 * t, 0.0),
            force_n=(0.0, 0.0, 0.0),
            buttons=0,
            fault=0,
        )
        _put(log, "lbg/rig1/phantom/state", m, T0 + i * 1_000_000)
    log.finish({})
    data = load_mcap(path)
    assert data.feature_names == ["x", "y", "z", "vx", "vy", "vz", "ax", "ay", "az"]
    seq = data.sequences[0]
    assert seq.shape == (200, 9) and data.labels == ["up"]
    np.testing.assert_allclose(seq[:, 7], 0.5, atol=1e-9)
    np.testing.assert_allclose(seq[:, 4], 0.5 * np.arange(200) * 1e-3)
    assert json.dumps(data.summary())
