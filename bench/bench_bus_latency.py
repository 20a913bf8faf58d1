"""Round trip through our codec + transport vs raw Zenoh ping-pong, same run.

Loopback, peer mode, multicast off; one answering process per mode:
 * raw: a bare Zenoh session returns the bytes of ``bench/raw/ping`` on ``bench/raw/pong``
   (same QoS as our control topics);
 * echo: a WheelPedalState on lbg/bench/wheel/state -> the EchoService publishes an
   ImpedanceCommand from its Zenoh callback (decode, validate, build, encode);
 * guidance: the real WheelGuidanceService (``mode: mg_vic``, ``trigger: state``) on rig
   ``benchg``, fed fresh similarity, set-points, ultrasonic and robot state at 50 Hz by a
   stand-in inference thread, answers each wheel state with the steering command.
The modes alternate ping by ping so machine noise hits them alike. Prints p50/p99 and
the ratios of the p50s (targets: echo <= 1.3 x raw, issue 2; guidance <= 1.5 x raw, issue 4).

``--topology hub`` runs every session (raw ones too) as a client of a Zenoh router in a
process of its own, with its threads at SCHED_FIFO 15 where permitted: the shipped
single-host setups' path through the launcher's hub (one more hop each way).

    python bench/bench_bus_latency.py [--n 3000] [--rounds 5] [--topology peer|hub]
"""

from __future__ import annotations

import argparse
import subprocess
import sys
import threading
import time

import numpy as np
import zenoh

from lbg_net.bus import messages as m
from lbg_net.bus.config import SessionConfig
from lbg_net.testing import connector_config, listener_config
from lbg_net.bus.transport import Bus, open_session

QOS = dict(
    congestion_control=zenoh.CongestionControl.DROP, priority=zenoh.Priority.REAL_TIME, express=True
)


def session_for(endpoint: str, topology: str) -> SessionConfig:
    """A peer connecting to the pinging process, or a client of the router."""
    if topology == "hub":
        return SessionConfig(mode="client", listen=(), connect=(endpoint,))
    return connector_config(endpoint)


def router_main(endpoint: str, topology: str) -> None:
    """The launcher's hub as it ships: a router, its threads raised."""
    import signal

    from lbg_net.ops.launch import ZenohThreadBoost, open_hub

    hub, _ = open_hub(SessionConfig(), int(endpoint.rsplit(":", 1)[1]))
    boost = ZenohThreadBoost(15)
    stop = threading.Event()
    signal.signal(signal.SIGTERM, lambda *_: stop.set())
    while not stop.wait(0.5):
        boost.scan()
    hub.close()


def raw_main(endpoint: str, topology: str) -> None:
    """Plain Zenoh: the same bytes back, from a bare callback, on a session with the same config."""
    import signal

    session = open_session(session_for(endpoint, topology))
    pong = session.declare_publisher("bench/raw/pong", **QOS)
    session.declare_subscriber("bench/raw/ping", lambda s: pong.put(s.payload.to_bytes()))
    stop = threading.Event()
    signal.signal(signal.SIGTERM, lambda *_: stop.set())
    stop.wait()
    session.close()


def echo_main(endpoint: str, topology: str) -> None:
    from lbg_net.services.echo import EchoParams, EchoService

    svc = EchoService("echo", "bench", EchoParams(), Bus.open(session_for(endpoint, topology), "bench"))
    svc.install_signal_handlers()
    svc.run()


def guidance_main(endpoint: str, topology: str) -> None:
    from lbg_net.services.wheel_guidance import WheelGuidanceParams, WheelGuidanceService

    bus = Bus.open(session_for(endpoint, topology), "benchg")
    params = WheelGuidanceParams(mode="mg_vic", trigger="state", rate_hz=1.0)
    svc = WheelGuidanceService("guidance", "benchg", params, bus)
    inputs = threading.Thread(target=inference_stand_in, args=(bus, svc.stop_event), daemon=True)
    svc.install_signal_handlers()
    inputs.start()
    svc.run()


def inference_stand_in(bus: Bus, stop: threading.Event) -> None:
    """What the inference service and the robot proxy would keep fresh, at 50 Hz."""
    pubs = [bus.publisher(t) for t in (m.SIMILARITY, m.SETPOINTS, m.ULTRASONIC, m.ROBOT_STATE)]
    seq = 0
    while not stop.wait(0.02):
        now, seq = time.monotonic(), seq + 1
        msgs = (
            m.Similarity(seq=seq, stamp_s=now, models=("expert", "novice"), scores=(-40.0, -35.0),
                         stiffness=5.0, damping=0.2),
            m.Setpoints(seq=seq, stamp_s=now, steer_rad=0.05, steer_rate_rad_s=0.0, pedal_rad=0.1,
                        pedal_rate_rad_s=0.0),
            m.UltrasonicReading(seq=seq, stamp_s=now, distance_m=1.0, angle_rad=0.1, range_m=3.0, valid=True),
            m.RobotState(seq=seq, stamp_s=now, x_m=0.0, y_m=0.0, heading_rad=0.0, linear_m_s=0.3,
                         angular_rad_s=0.0, wheel_left_rad_s=0.0, wheel_right_rad_s=0.0, collision=False,
                         collisions=0, finished=False, stop_reason=""),
        )
        for pub, msg in zip(pubs, msgs):
            pub.put(msg)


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


MODES = ("raw", "echo", "guidance")


class PingPong:
    def __init__(self, bus: Bus):
        self.got = threading.Event()
        s = bus.session
        self.raw_pub = s.declare_publisher("bench/raw/ping", **QOS)
        s.declare_subscriber("bench/raw/pong", lambda _: self.got.set())
        self.pubs = {"echo": bus.publisher(m.WHEEL_STATE), "guidance": bus.publisher(m.WHEEL_STATE, rig="benchg")}
        bus.subscriber(m.IMPEDANCE_STEER, lambda _: self.got.set())
        bus.subscriber(m.IMPEDANCE_STEER, lambda _: self.got.set(), rig="benchg")
        self.payload = m.encode(state(0))

    def once(self, mode: str, seq: int) -> float:
        self.got.clear()
        t0 = time.perf_counter()
        if mode == "raw":
            self.raw_pub.put(self.payload)
        else:
            self.pubs[mode].put(state(seq))
        if not self.got.wait(1.0):
            return float("nan")
        return time.perf_counter() - t0


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--n", type=int, default=3000)
    ap.add_argument("--rounds", type=int, default=5)
    ap.add_argument("--topology", choices=("peer", "hub"), default="peer")
    ap.add_argument("--role", choices=(*MODES, "router"), help=argparse.SUPPRESS)
    ap.add_argument("--endpoint", help=argparse.SUPPRESS)
    args = ap.parse_args()
    roles = {"raw": raw_main, "echo": echo_main, "guidance": guidance_main, "router": router_main}
    if args.role:
        roles[args.role](args.endpoint, args.topology)
        return

    def spawn(role: str, endpoint: str) -> subprocess.Popen:
        return subprocess.Popen([sys.executable, __file__, "--role", role, "--endpoint", endpoint,
                                 "--topology", args.topology])

    cfg, endpoint = listener_config()
    procs = []
    if args.topology == "hub":
        procs.append(spawn("router", endpoint))
        cfg = session_for(endpoint, "hub")
    print(f"topology: {'clients of a router process' if args.topology == 'hub' else 'peers'}")
    bus = Bus.open(cfg, "bench")
    # one answering process per mode, pinged in turn, so each is equally idle (cold) before its
    # ping: sharing a process would let one mode's ping warm the caches for the next
    procs += [spawn(role, endpoint) for role in MODES]
    try:
        pp = PingPong(bus)
        deadline = time.monotonic() + 20
        while any(np.isnan(pp.once(mode, 0)) for mode in MODES):
            if time.monotonic() > deadline:
                raise SystemExit("an answering process did not answer")
        for i in range(200):  # warm up
            for mode in MODES:
                pp.once(mode, i)
        # interleave the modes, so bursts of machine noise hit all alike
        rows = np.array([[pp.once(mode, i) for mode in MODES] for i in range(args.n * args.rounds)])
        lost = int(np.isnan(rows).sum())
        us = {mode: rows[:, j][~np.isnan(rows[:, j])] * 1e6 for j, mode in enumerate(MODES)}
        print(f"round trips: {rows.shape[0]} per mode, {lost} lost; payload {len(pp.payload)} B")
        print(f"{'':<40}{'p50 us':>10}{'p99 us':>10}{'ratio p50':>11}")
        raw50 = np.median(us["raw"])
        labels = {"raw": "raw zenoh ping-pong", "echo": "lbg codec + transport (echo service)",
                  "guidance": "guidance service (mg_vic, trigger state)"}
        for mode in MODES:
            v = us[mode]
            print(f"{labels[mode]:<40}{np.median(v):>10.1f}{np.percentile(v, 99):>10.1f}"
                  f"{np.median(v) / raw50:>11.3f}")
        for mode, target in (("echo", 1.3), ("guidance", 1.5)):
            ratio = np.median(us[mode]) / raw50
            print(f"{mode}: ratio {ratio:.3f} (target <= {target}: {'PASS' if ratio <= target else 'FAIL'})")
    finally:
        for proc in procs:
            proc.terminate()
        for proc in procs:
            proc.wait(10)
        bus.close()


if __name__ == "__main__":
    main()
