"""Limits at the edge: the subscriber-side rate limiter and Zenoh's maximum message size."""

import threading
import time

import zenoh

from lbg_net.bus.config import SessionConfig
from lbg_net.ops.launch import free_port
from lbg_net.bus.messages import DRIVE, DriveCommand
from lbg_net.bus.ratelimit import RateLimiter
from lbg_net.bus.transport import Bus, open_session, zenoh_config


def test_rate_limiter_passes_nominal_rate_with_jitter_and_cuts_a_flood():
    lim = RateLimiter(100.0, burst=5)
    t, passed = 0.0, 0
    for i in range(1000):  # 50 Hz with +-8 ms jitter: never limited
        t = i * 0.02 + (0.008 if i % 2 else -0.008)
        passed += lim.allow("k", t)
    assert passed == 1000 and not lim.dropped
    flood = sum(lim.allow("k", t + 1.0 + i * 0.001) for i in range(1000))  # 1 kHz for 1 s
    assert 100 <= flood <= 100 + 5 + 1
    assert lim.dropped["k"] == 1000 - flood
    assert lim.allow("other", t + 1.0)  # keys are independent


def test_subscriber_counts_rate_drops():
    ep = f"tcp/127.0.0.1:{free_port()}"
    a = Bus(open_session(SessionConfig(listen=(ep,))), "r")
    b = Bus(open_session(SessionConfig(connect=(ep,))), "r")
    try:
        got = []
        a.subscriber(DRIVE, got.append, max_rate_hz=50.0)
        time.sleep(0.3)
        pub = b.session.declare_publisher(DRIVE.key("r"), congestion_control=zenoh.CongestionControl.BLOCK)
        from lbg_net.bus.messages import encode

        for i in range(400):
            pub.put(encode(DriveCommand(seq=i, stamp_s=1.0, linear_m_s=0.0, angular_rad_s=0.0)))
        time.sleep(0.3)
        dropped = a.rejects.snapshot().get(f"{DRIVE.key('r')}:rate", 0)
        assert dropped > 300 and len(got) + dropped == 400
    finally:
        b.close()
        a.close()


def test_messages_over_max_message_size_are_not_delivered():
    ep = f"tcp/127.0.0.1:{free_port()}"
    small = 64 * 1024
    # both on the same host: zenoh_config turns off the shared-memory path that would bypass the limit
    rx = zenoh.open(zenoh_config(SessionConfig(listen=(ep,), max_message_size=small)))
    tx = zenoh.open(zenoh_config(SessionConfig(connect=(ep,))))
    sizes, first, done = [], threading.Event(), threading.Event()

    def on(sample):
        sizes.append(len(sample.payload.to_bytes()))
        (done if sizes[-1] == 10 else first).set()

    rx.declare_subscriber("big/x", on)
    try:
        deadline = time.monotonic() + 10
        while not first.wait(0.1) and time.monotonic() < deadline:  # until the route is up
            tx.put("big/x", b"a" * (small // 2))
        assert first.is_set()
        tx.put("big/x", b"a" * (4 * small))   # fragmented, larger than the receiver allows
        tx.put("big/x", b"a" * 10)
        assert done.wait(5)
        assert set(sizes) == {small // 2, 10}
    finally:
        tx.close()
        rx.close()
