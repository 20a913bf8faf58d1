"""The fuzz observer tells the fuzzer's samples from the setup's by who published them.

A busy host once delivered the fuzzer's own valid extremes on ``robot/state`` (wheel
speeds +-500 rad/s, 10 m/s: the wire's range ends) after the phase had begun, and the
observer, which excluded the fuzzer only on the drive key and otherwise by time, read
them as robot outputs out of limits. Here such an injection is stamped *inside* the
checked window, so only identity can exclude it, while a service on another session
publishing the same kind of out-of-limit state, or an undecodable one, is still
reported. Real Zenoh sessions on loopback."""

from __future__ import annotations

import math
import time

import pytest

from lbg_net.bus.messages import DRIVE, ROBOT_STATE, RobotState, encode
from lbg_net.ops.faults import Observer
from lbg_net.ops.fuzz import BadPayloads, BusFuzzer, OutputLimits, _check_outputs
from lbg_net.testing import LoopbackHub, wait_for

RIG = "fuzzobs"


def extreme_state(stamp_s: float, seq: int = 1, speed: float = 500.0, linear: float = 10.0) -> RobotState:
    return RobotState(seq=seq, stamp_s=stamp_s, x_m=0.0, y_m=0.0, heading_rad=0.0, linear_m_s=linear,
                      angular_rad_s=0.0, wheel_left_rad_s=speed, wheel_right_rad_s=-speed, collisions=0)


@pytest.fixture
def setup():
    hub = LoopbackHub(RIG)
    obs = Observer(RIG, (hub.endpoint,), mode="peer")
    fz_session = obs.open_sibling()
    fz = BusFuzzer(fz_session, RIG)
    obs.exclude(fz.source)
    service = hub.bus()
    robot = service.publisher(ROBOT_STATE)
    # joined: a state from the "service" reaches the observer
    assert wait_for(lambda: (robot.put(extreme_state(time.monotonic(), speed=0.0, linear=0.0)) or obs.robot),
                    timeout=15.0)
    yield obs, fz, service, robot
    fz.close()
    fz_session.close()
    obs.close()
    hub.close()


def test_a_late_injected_extreme_is_the_fuzzers_a_services_is_reported(setup):
    obs, fz, service, robot = setup
    key = ROBOT_STATE.key(RIG)
    since = time.monotonic()
    rejected_before = obs.bus.rejects.snapshot()
    # the fuzzer's own extreme, stamped after the phase began as a late delivery would be,
    # and a batch of its bad payloads on the same key
    fz.put(key, encode(extreme_state(time.monotonic() + 1.0)))
    gen = BadPayloads(RobotState, seed=3)
    for _, payload in gen.stream(50):
        fz.put(key, payload)
    # a service publishing out of limits (another session): that is an output to report
    robot.put(extreme_state(time.monotonic(), seq=2, speed=20.0, linear=0.3))
    # wait for that very state (identity: its speed), not for a count the module's earlier
    # states may already have reached
    assert wait_for(lambda: obs.ignored(key) == 51 and any(s.wheel_left_rad_s == 20.0 for s in list(obs.robot)),
                    timeout=15.0), (obs.ignored(key), len(obs.robot))
    bad, seen = _check_outputs(obs, OutputLimits(), since, rejected_before)
    assert bad == ["robot speed out of limits: 20.0, -20.0, 0.3"], bad
    assert seen["robot"] == 1
    assert all(not math.isclose(abs(s.wheel_left_rad_s), 500.0) for s in obs.robot)


def test_a_services_undecodable_output_is_reported_the_fuzzers_are_not(setup):
    obs, fz, service, robot = setup
    key = DRIVE.key(RIG)
    rejected_before = obs.bus.rejects.snapshot()
    for _, payload in BadPayloads(DRIVE.message, seed=5).stream(40):
        fz.put(key, payload)
    assert wait_for(lambda: obs.ignored(key) == 40, timeout=15.0), obs.ignored(key)
    assert _check_outputs(obs, OutputLimits(), 0.0, rejected_before)[0] == []
    # the same kind of payload from the setup's side reaches the decoder and is reported
    raw = service.publisher(DRIVE)
    raw.put_bytes(next(iter(BadPayloads(DRIVE.message, seed=6).stream(1, kinds=("nonfinite",))))[1])
    assert wait_for(lambda: obs.bus.rejects.total() > sum(rejected_before.values()), timeout=15.0)
    bad, _ = _check_outputs(obs, OutputLimits(), 0.0, rejected_before)
    assert len(bad) == 1 and "could not decode" in bad[0] and key in bad[0], bad
    assert obs.ignored(key) == 40
