"""PhantomService over real Zenoh sessions on loopback."""

import threading
import time

import numpy as np
import pytest
from lbg_net.sim.operators.stylus import GESTURE_LABELS
from lbg_net.devices.phantom.sim import SimStylus, SimStylusParams
from lbg_net.services.phantom import PhantomParams, PhantomService, StylusOperatorConfig

from lbg_net.bus import messages as m
from lbg_net.testing import connector_config, listener_config, wait_for
from lbg_net.bus.transport import Bus




@pytest.fixture
def rig():
    """An observer Bus listening on loopback and a function that runs a PhantomService
    on its own Bus in a thread (stopped at teardown)."""
    cfg, endpoint = listener_config()
    observer = Bus.open(cfg, "test")
    started = []

    def start(params, device=None):
        svc = PhantomService("phantom", "test", params, Bus.open(connector_config(endpoint), "test"),
                             device or SimStylus())
        thread = threading.Thread(target=svc.run)
        thread.start()
        started.append((svc, thread))
        return svc

    yield observer, start
    for svc, thread in started:
        svc.request_stop()
        thread.join(5)
        assert not thread.is_alive()
    observer.close()


def rate_of(sub, seconds):
    c0, t0 = sub.count, time.monotonic()
    time.sleep(seconds)
    return (sub.count - c0) / (time.monotonic() - t0)


@pytest.mark.parametrize("publish_every, expected_hz", [(1, 1000.0), (2, 500.0)])
def test_stylus_state_published_at_the_expected_rate(rig, publish_every, expected_hz):
    observer, start = rig
    states = observer.subscriber(m.STYLUS_STATE)
    # SCHED_FIFO where permitted (else a warning): the test host may be heavily loaded
    svc = start(PhantomParams(publish_every=publish_every, realtime_priority=10))
    assert wait_for(lambda: states.count > 50, timeout=30)  # startup: joining the bus on a loaded host
    st = svc.loop.stats
    c0, k0, n0, t0 = st.cycles, st.skipped_cycles, states.count, time.monotonic()
    time.sleep(1.0)
    c1, k1, t1 = st.cycles, st.skipped_cycles, time.monotonic()
    assert wait_for(lambda: states.count - n0 >= (c1 - c0) // publish_every - 5, timeout=10.0)
    received = states.count - n0
    # one state every publish_every cycles that ran, all of them delivered ...
    assert abs(received - (c1 - c0) / publish_every) <= 0.03 * received + 5
    # ... never faster than the loop's rate, and the loop kept its 1 kHz schedule: the
    # cycles it ran plus those it skipped after a stall (a loaded host starves it, and
    # bench/bench_phantom_loop.py measures how often) account for the time
    assert received / (t1 - t0) < 1.1 * expected_hz, received / (t1 - t0)
    scheduled = (c1 - c0) + (k1 - k0)
    assert 0.7 * 1000.0 < scheduled / (t1 - t0) < 1.1 * 1000.0, (c1 - c0, k1 - k0, t1 - t0)  # a stall at t1 counts later
    assert c1 - c0 > 0.2 * 1000.0 * (t1 - t0), (c1 - c0, k1 - k0)  # and mostly ran them
    s = states.latest().msg
    assert len(s.position_m) == 3 and s.fault == 0 and s.force_n == (0.0, 0.0, 0.0)


def test_impedance_command_changes_the_force_and_expires(rig):
    observer, start = rig
    states = observer.subscriber(m.STYLUS_STATE)
    pub = observer.publisher(m.IMPEDANCE_STYLUS)
    svc = start(PhantomParams(publish_every=1))
    assert wait_for(lambda: states.count > 20, timeout=30)  # the service started
    assert states.latest().msg.force_n == (0.0, 0.0, 0.0)
    path = (-0.05, 0.01, 0.0, 0.05, 0.01, 0.0)  # a line 1 cm above the tool at rest at the origin
    t_end = time.monotonic() + 0.5
    forces = []
    while time.monotonic() < t_end:  # a 50 Hz guidance stream
        now = time.monotonic()
        pub.put(m.StylusImpedanceCommand(seq=1, stamp_s=now, stiffness=100.0, damping=0.5, force_limit=3.3,
                                         valid_until_s=now + 0.1, path_m=path))
        forces.append(states.latest().msg.force_n)
        time.sleep(0.02)
    f = np.array(forces)
    assert f[:, 1].max() > 0.5  # pulled up towards the line (1 N at the start)
    assert np.allclose(f[:, 0], 0.0, atol=0.05)
    assert svc.device.plant.x[1] > 0.002  # and the simulated tool moved there
    # commands stop: after validity + fade the force is zero again
    time.sleep(0.3)
    assert states.latest().msg.force_n == (0.0, 0.0, 0.0)


def test_malformed_path_is_rejected_and_counted(rig):
    observer, start = rig
    states = observer.subscriber(m.STYLUS_STATE)
    pub = observer.publisher(m.IMPEDANCE_STYLUS)
    svc = start(PhantomParams())
    assert wait_for(lambda: states.count > 20, timeout=30)  # the service started
    now = time.monotonic()
    for _ in range(3):
        pub.put(m.StylusImpedanceCommand(seq=1, stamp_s=now, stiffness=100.0, damping=0.0, force_limit=3.3,
                                         valid_until_s=now + 1.0, path_m=(0.0, 0.01, 0.0, 1.0)))
        time.sleep(0.02)
    key = m.IMPEDANCE_STYLUS.key("test")
    assert wait_for(lambda: svc.bus.rejects.snapshot().get(f"{key}:path", 0) >= 1)
    assert states.latest().msg.force_n == (0.0, 0.0, 0.0)


def test_simulated_operator_moves_the_stylus_and_reports_gestures(rig):
    observer, start = rig
    states = observer.subscriber(m.STYLUS_STATE)
    svc = start(PhantomParams(publish_every=2, operator=StylusOperatorConfig(task="square", skill="expert", seed=1)),
                SimStylus(SimStylusParams()))
    assert wait_for(lambda: states.count > 10, timeout=30)  # the service started
    seen, ys = set(), []
    deadline = time.monotonic() + 2.0
    while time.monotonic() < deadline:
        seen.add(svc.gesture)
        ys.append(states.latest().msg.position_m[1])
        time.sleep(0.01)
    # the square starts at its top-left corner (y = +5 cm) and goes down first, then right
    assert {GESTURE_LABELS.index("down"), GESTURE_LABELS.index("right")} <= seen
    assert ys[0] > 0.04 and min(ys) < -0.04


def test_params_from_config_are_validated():
    from lbg_net.bus.config import build
    from lbg_net.errors import ConfigError

    p = build(PhantomParams, {"publish_every": 2, "operator": {"task": "peg", "skill": "novice"}}, key="params")
    assert p.rate_hz == 1000.0 and p.late_threshold_s == 0.5e-3 and p.operator.task == "peg"
    for bad in ({"publish_every": 0}, {"realtime_priority": 100}, {"operator": {"task": "circle"}}):
        with pytest.raises(ConfigError):
            build(PhantomParams, bad, file="x.yaml", key="params")


def test_self_servoing_openhaptics_driver_over_the_bus(rig):
    from lbg_net.devices.phantom.openhaptics import OpenHapticsParams, OpenHapticsStylus
    from lbg_net.testing import FakeHD

    observer, start = rig
    states = observer.subscriber(m.STYLUS_STATE)
    pub = observer.publisher(m.IMPEDANCE_STYLUS)
    hd = FakeHD(threaded=True, max_force_n=2.0)
    hd.place((10.0, 20.0, 0.0))  # mm
    start(PhantomParams(rate_hz=500.0), OpenHapticsStylus(OpenHapticsParams(ramp_s=0.0), hd=hd))
    assert wait_for(lambda: states.count > 20, timeout=30)  # the service started
    assert np.allclose(states.latest().msg.position_m, (0.01, 0.02, 0.0))
    deadline = time.monotonic() + 1.0
    while time.monotonic() < deadline and states.latest().msg.force_n == (0.0, 0.0, 0.0):
        now = time.monotonic()
        pub.put(m.StylusImpedanceCommand(seq=1, stamp_s=now, stiffness=200.0, damping=0.0, force_limit=3.3,
                                         valid_until_s=now + 0.1, path_m=(-0.05, 0.0, 0.0, 0.05, 0.0, 0.0)))
        time.sleep(0.02)
    # rendered in the (fake) HD scheduler: -200 N/m * 0.02 m = -4 N, clamped to the device's 2 N
    assert np.allclose(states.latest().msg.force_n, (0.0, -2.0, 0.0))
    assert np.allclose(hd.last_force, (0.0, -2.0, 0.0))
