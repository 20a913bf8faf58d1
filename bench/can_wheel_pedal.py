"""CAN wheel/pedal driver costs, on python-can's virtual bus (no hardware).

1. Frame coding: DbcCodec (cantools + range checks) per frame vs struct pack/unpack of
   the same layout (baseline).
2. Receive latency: a state frame sent by another node until CanWheelPedal.read() shows
   it, vs the bare virtual bus (blocking recv in a thread, no decoding) as baseline.

    python bench/can_wheel_pedal.py [--n 20000]
"""

from __future__ import annotations

import argparse
import statistics
import struct
import threading
import time

import numpy as np
from lbg_net.devices.wheel.can import CanWheelPedal, CanWheelPedalParams
from lbg_net.devices.wheel.can_bus import CanBusConfig
from lbg_net.devices.wheel.can_codec import DbcCodec

#: both latency loops poll with a short sleep: a busy loop would hold the GIL for
#: Python's 5 ms switch interval and measure that instead
POLL_S = 20e-6


def per_call_us(fn, n: int) -> float:
    t = time.perf_counter()
    for _ in range(n):
        fn()
    return (time.perf_counter() - t) / n * 1e6


def coding(n: int) -> None:
    host, ecu = DbcCodec(None, "HOST"), DbcCodec(None, "ECU")
    msg, _ = ecu.encode("ECU_SteerState", {"SteerAngle": 0.5, "SteerRate": -1.0})
    layout = struct.Struct("<hh")
    data = bytes(msg.data)
    rows = [
        ("decode DbcCodec", per_call_us(lambda: host.decode(msg), n)),
        (
            "decode struct (baseline)",
            per_call_us(lambda: [v * s for v, s in zip(layout.unpack(data), (5e-4, 5e-3))], n),
        ),
        (
            "encode DbcCodec",
            per_call_us(
                lambda: host.encode(
                    "HOST_TorqueCmd", {"SteerTorqueCmd": 1.0, "PedalTorqueCmd": 0.5}
                ),
                n,
            ),
        ),
        (
            "encode struct (baseline)",
            per_call_us(lambda: layout.pack(round(1.0 / 1e-3), round(0.5 / 1e-3)), n),
        ),
    ]
    for name, us in rows:
        print(f"{name:<28}{us:8.2f} us/frame")
    print(
        f"decode ratio {rows[0][1] / rows[1][1]:.1f}x, encode ratio {rows[2][1] / rows[3][1]:.1f}x"
    )


def latency(samples: int) -> None:
    chan = f"bench-{time.monotonic_ns()}"
    cfg = CanBusConfig("virtual", chan, None)
    dev = CanWheelPedal(CanWheelPedalParams(bus=cfg, open_wait_s=0.0))
    dev.open()
    raw = cfg.open()
    ecu = DbcCodec(None, "ECU")
    driver = []
    for i in range(samples):
        angle = (i % 1000) * 0.001 + 0.001
        msg, _ = ecu.encode("ECU_SteerState", {"SteerAngle": angle, "SteerRate": 0.0})
        t0 = time.perf_counter()
        raw.send(msg)
        while abs(dev.read().steer_rad - angle) > 1e-4:
            time.sleep(POLL_S)
        driver.append(time.perf_counter() - t0)
        time.sleep(0.001)
    dev.close()
    # baseline: the same send on a bare virtual bus, received by a thread blocked in recv
    rx = cfg.open()
    got = threading.Event()
    stop = threading.Event()

    def receiver():
        while not stop.is_set():
            if rx.recv(timeout=0.05) is not None:
                got.set()

    th = threading.Thread(target=receiver, daemon=True)
    th.start()
    bare = []
    for _ in range(samples):
        got.clear()
        t0 = time.perf_counter()
        raw.send(msg)
        while not got.is_set():
            time.sleep(POLL_S)
        bare.append(time.perf_counter() - t0)
        time.sleep(0.001)
    stop.set()
    th.join()
    rx.shutdown()
    raw.shutdown()
    for name, xs in (("driver (send -> read())", driver), ("bare virtual bus (baseline)", bare)):
        a = np.array(xs) * 1e6
        print(f"{name:<30} median {np.median(a):7.1f} us  p99 {np.percentile(a, 99):7.1f} us")
    print(f"latency ratio (median) {statistics.median(driver) / statistics.median(bare):.2f}x")


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--n", type=int, default=20000, help="coding iterations")
    ap.add_argument("--samples", type=int, default=1000, help="latency samples")
    args = ap.parse_args()
    coding(args.n)
    latency(args.samples)


if __name__ == "__main__":
    main()
