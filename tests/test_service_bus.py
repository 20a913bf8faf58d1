"""Service runtime and transport over real Zenoh sessions on loopback."""

import threading
import time

import msgpack
import pytest

from lbg_net.bus import messages as m
from lbg_net.services.teleop import TeleopParams, TeleopService
from lbg_net.bus.transport import Bus
from lbg_net.testing import connector_config, wait_for, wait_quiet


def wheel_state(seq, steer=0.3, pedal=0.2):
    return m.WheelPedalState(seq=seq, stamp_s=time.monotonic(), steer_rad=steer, steer_rate_rad_s=0.0,
                             pedal_rad=pedal, pedal_rate_rad_s=0.0, steer_torque_nm=0.0,
                             pedal_torque_nm=0.0, fault=0)


def test_typed_pub_sub_and_reject_counting(bus_pair):
    a, b, _ = bus_pair
    got = []
    sub = b.subscriber(m.DRIVE, got.append)
    assert sub.latest() is None and sub.latest_if_fresh(1.0) is None
    pub = a.publisher(m.DRIVE)
    time.sleep(0.3)
    raw = a.session.declare_publisher(m.DRIVE.key("test"))
    raw.put(b"\xc1garbage")
    raw.put(m.encode(wheel_state(1)))  # wrong schema on this key
    body = list(msgpack.unpackb(m.encode(m.DriveCommand(seq=1, stamp_s=1.0, linear_m_s=0.1, angular_rad_s=0.0))))
    body[4] = float("nan")
    raw.put(msgpack.packb(body))
    for i in range(3):
        pub.put(m.DriveCommand(seq=i, stamp_s=1.0, linear_m_s=0.1 * i, angular_rad_s=0.0))
    assert wait_for(lambda: len(got) == 3 and b.rejects.total() == 3)
    assert [c.seq for c in got] == [0, 1, 2]
    latest = sub.latest()
    assert latest.msg == got[-1] and 0 <= time.monotonic() - latest.received_s < 5
    assert sub.latest_if_fresh(5.0) == got[-1] and sub.latest_if_fresh(0.0, now=time.monotonic() + 1) is None
    with pytest.raises(TypeError, match="expected DriveCommand"):
        pub.put(wheel_state(9))  # a publisher sends its topic's type only
    counts = b.rejects.snapshot()
    key = m.DRIVE.key("test")
    assert counts == {f"{key}:malformed": 1, f"{key}:schema": 1, f"{key}:nonfinite": 1}
    raw.undeclare()


@pytest.mark.smoke
def test_service_runs_maps_and_stops_cleanly_undeclaring_token(bus_pair):
    a, observer, endpoint = bus_pair
    alive = []
    observer.watch_alive("teleop", alive.append)
    drives = []
    observer.subscriber(m.DRIVE, drives.append)
    health = []
    observer.subscriber(m.health_topic("teleop"), health.append)
    svc_bus = Bus.open(connector_config(endpoint), "test")
    svc = TeleopService("teleop", "test", TeleopParams(rate_hz=100.0), svc_bus)
    thread = threading.Thread(target=svc.run)
    thread.start()
    pub = a.publisher(m.WHEEL_STATE)
    try:
        assert wait_for(lambda: alive == [True], timeout=30)  # the service started
        deadline = time.monotonic() + 3
        while time.monotonic() < deadline and len(drives) < 5:
            pub.put(wheel_state(1))
            time.sleep(0.01)
        assert len(drives) >= 5
        expect_v, expect_w = TeleopParams().mapping.drive(0.3, 0.2)
        assert abs(drives[-1].linear_m_s - expect_v) < 1e-12 and abs(drives[-1].angular_rad_s - expect_w) < 1e-12
        # stale state -> no more drive commands: the 100 Hz stream stops (three state
        # timeouts without one), however late a loaded host delivers its last commands
        assert wait_quiet(lambda: len(drives), quiet_s=0.3, timeout=10.0), len(drives)
        assert wait_for(lambda: any(h.state == "running" and h.cycles > 0 for h in health))
    finally:
        svc.request_stop()
        thread.join(5)
    assert not thread.is_alive()
    assert wait_for(lambda: alive[-1] is False), alive
    assert health[-1].state == "stopping"
    # the service's session is closed: its threads are gone
    assert svc_bus.session.is_closed()


def test_handler_exception_is_counted_not_fatal(bus_pair):
    a, b, _ = bus_pair
    seen = []

    def bad_handler(msg):
        seen.append(msg)
        raise RuntimeError("boom")

    b.subscriber(m.DRIVE, bad_handler)
    pub = a.publisher(m.DRIVE)
    time.sleep(0.3)
    for i in range(2):
        pub.put(m.DriveCommand(seq=i, stamp_s=1.0, linear_m_s=0.0, angular_rad_s=0.0))
    assert wait_for(lambda: len(seen) == 2)
    assert b.rejects.snapshot() == {f"{m.DRIVE.key('test')}:handler": 2}


@pytest.mark.parametrize("freeze", [True, False])
def test_a_service_alone_in_its_process_freezes_its_start_up_heap(bus_pair, freeze):
    """Service.freeze_heap (run_service sets it): after setup every object alive is in the
    collector's permanent generation, so a full collection in the loop walks only new ones."""
    import gc

    _, _, endpoint = bus_pair
    svc_bus = Bus.open(connector_config(endpoint), "test")
    svc = TeleopService("teleop", "test", TeleopParams(rate_hz=100.0), svc_bus)
    svc.freeze_heap = freeze
    seen = []
    original_step = svc.step
    svc.step = lambda now: (seen.append(gc.get_freeze_count()), original_step(now))
    gc.unfreeze()
    thread = threading.Thread(target=svc.run)
    thread.start()
    try:
        assert wait_for(lambda: len(seen) > 3)
    finally:
        svc.request_stop()
        thread.join(5)
        frozen = gc.get_freeze_count()
        gc.unfreeze()   # this test process is not the service's own
    if freeze:
        assert min(seen) > 10_000 and frozen > 0   # modules, zenoh, the service: tens of thousands
    else:
        assert max(seen) == 0


def _publish_until(pub, stop, errors):
    msg = m.DriveCommand(seq=1, stamp_s=1.0, linear_m_s=0.1, angular_rad_s=0.0)
    while not stop.is_set():
        try:
            pub.put(msg)
        except Exception as exc:  # noqa: BLE001 - a put after the close: recorded, not raised
            errors.append(exc)
            return


def test_close_while_another_thread_publishes_still_closes_the_session():
    """A service's close() can meet its own loop's put on another thread: zenoh-python
    then refuses the undeclare ("Already borrowed"). The session must close anyway, or its
    callback threads keep the process from exiting (a CI run hung so after the e-stop test)."""
    from lbg_net.bus import transport
    from lbg_net.testing import listener_config

    for _ in range(10):
        bus = Bus.open(listener_config()[0], "test")
        bus.subscriber(m.DRIVE)
        pubs = [bus.publisher(m.DRIVE) for _ in range(4)]
        stop, errors = threading.Event(), []
        threads = [threading.Thread(target=_publish_until, args=(p, stop, errors)) for p in pubs]
        for t in threads:
            t.start()
        time.sleep(0.02)
        assert bus in set(transport._OPEN_BUSES)
        bus.close()  # must not raise
        stop.set()
        for t in threads:
            t.join(5)
        assert bus.session.is_closed() and bus not in set(transport._OPEN_BUSES)


def test_a_bus_left_open_is_closed_by_close_open_buses_so_the_process_exits():
    import subprocess
    import sys
    import textwrap

    script = textwrap.dedent("""
        from lbg_net.bus import messages as m
        from lbg_net.bus.transport import Bus, close_open_buses
        from lbg_net.testing import listener_config
        bus = Bus.open(listener_config()[0], "test")
        bus.subscriber(m.DRIVE, lambda msg: None)  # a Python callback: Zenoh runs it on its own thread
        print(close_open_buses(), bus.session.is_closed(), flush=True)
    """)
    out = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, timeout=60)
    assert out.returncode == 0 and out.stdout.split() == ["1", "True"], out.stderr
