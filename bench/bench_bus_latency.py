"""Round trip through our codec + transport vs raw Zenoh ping-pong, same run.

Two processes on loopback (peer mode, multicast off). The echo process answers
 * raw: bytes on ``bench/raw/ping`` -> the same bytes on ``bench/raw/pong`` (same QoS), and
 * ours: a WheelPedalState on lbg/bench/wheel/state -> the EchoService publishes an
   ImpedanceCommand from its Zenoh callback (decode, validate, build, encode).
Raw and ours alternate ping by ping so machine noise hits both alike. Prints p50/p99 and
the ratio of the p50s (target: ours <= 1.3 x raw).

    python bench/bench_bus_latency.py [--n 3000] [--rounds 5]
"""

from __future__ import annotations

import argparse
import subprocess
import sys
import threading
import time

import numpy as np
import zenoh

from lbg_net import messages as m
from lbg_net.testing_bus import connector_config, listener_config
from lbg_net.transport import Bus

QOS = dict(
    congestion_control=zenoh.CongestionControl.DROP, priority=zenoh.Priority.REAL_TIME, express=True
)


def echo_main(endpoint: str) -> None:
    from lbg_net.services.echo import EchoParams, EchoService

    bus = Bus.open(connector_config(endpoint), "bench")
    pong = bus.session.declare_publisher("bench/raw/pong", **QOS)
    bus.session.declare_subscriber("bench/raw/ping", lambda s: pong.put(s.payload.to_bytes()))
    svc = EchoService("echo", "bench", EchoParams(), bus)
    svc.install_signal_handlers()
    import os

    if os.environ.get("ECHO_SETUP_ONLY"):
        svc.setup()
        while not svc.stop_event.wait(1.0):
            pass
        bus.close()
        return
    svc.run()


def state(seq: int) -> m.WheelPedalState:
    return m.WheelPedalState(
        seq=seq,
        stamp_s=time.monotonic(),
        steer_rad=0.1,
        steer_rate_rad_s=0.2,
        pedal_rad=0.05,
        pedal_rate_rad_s=0.0,
        steer_torque_nm=0.0,
        pedal_torque_nm=0.0,
        fault=0,
    )


class PingPong:
    def __init__(self, bus: Bus):
        self.got = threading.Event()
        s = bus.session
        self.raw_pub = s.declare_publisher("bench/raw/ping", **QOS)
        s.declare_subscriber("bench/raw/pong", lambda _: self.got.set())
        self.pub = bus.publisher(m.WHEEL_STATE)
        bus.subscriber(m.IMPEDANCE_STEER, lambda _: self.got.set())
        self.payload = m.encode(state(0))

    def once(self, ours: bool, seq: int) -> float:
        self.got.clear()
        t0 = time.perf_counter()
        if ours:
            self.pub.put(state(seq))
        else:
            self.raw_pub.put(self.payload)
        if not self.got.wait(1.0):
            return float("nan")
        return time.perf_counter() - t0


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--n", type=int, default=3000)
    ap.add_argument("--rounds", type=int, default=5)
    ap.add_argument("--echo", help=argparse.SUPPRESS)
    args = ap.parse_args()
    if args.echo:
        echo_main(args.echo)
        return
    cfg, endpoint = listener_config()
    bus = Bus.open(cfg, "bench")
    proc = subprocess.Popen([sys.executable, __file__, "--echo", endpoint])
    try:
        pp = PingPong(bus)
        deadline = time.monotonic() + 20
        while np.isnan(pp.once(True, 0)) or np.isnan(pp.once(False, 0)):
            if time.monotonic() > deadline:
                raise SystemExit("echo process did not answer")
        for i in range(200):  # warm up
            pp.once(False, i), pp.once(True, i)
        # interleave one raw and one ours round trip, so bursts of machine noise hit both alike
        pairs = np.array(
            [(pp.once(False, i), pp.once(True, i)) for i in range(args.n * args.rounds)]
        )
        raw, ours = pairs[:, 0], pairs[:, 1]
        lost = int(np.isnan(raw).sum() + np.isnan(ours).sum())
        raw, ours = raw[~np.isnan(raw)] * 1e6, ours[~np.isnan(ours)] * 1e6
        print(
            f"round trips: {raw.size} raw, {ours.size} ours, {lost} lost; payload {len(pp.payload)} B"
        )
        print(f"{'':<28}{'p50 us':>10}{'p99 us':>10}")
        print(f"{'raw zenoh ping-pong':<28}{np.median(raw):>10.1f}{np.percentile(raw, 99):>10.1f}")
        print(
            f"{'lbg codec + transport':<28}{np.median(ours):>10.1f}{np.percentile(ours, 99):>10.1f}"
        )
        ratio = np.median(ours) / np.median(raw)
        print(
            f"ratio of p50 (ours / raw): {ratio:.3f}  (target <= 1.30: {'PASS' if ratio <= 1.3 else 'FAIL'})"
        )
    finally:
        proc.terminate()
        proc.wait(10)
        bus.close()


if __name__ == "__main__":
    main()
