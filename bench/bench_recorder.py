"""Recorder throughput and CPU, and replay timing, against baselines in the same run.

1. A publisher process sends the full simulated setup's traffic on loopback:
   stylus state 1 kHz, wheel state 500 Hz, and at 50 Hz drive, robot state,
   ultrasonic, impedance steer/pedal/stylus (with a 64-point path), similarity,
   set-points, plus health at 2 Hz, with congestion control BLOCK (the bus's
   control topics DROP under congestion, and this machine is shared: BLOCK makes
   "sent == in the file" a test of the recorder, not of the machine's load).
   Three subscribers on lbg/**, in turn, in this process:
   - callback: a Python callback per sample that only counts (what the first
     recorder's delivery alone cost: Zenoh runs it on a thread of its own);
   - channel: a Zenoh FIFO channel drained by one thread every poll period, only
     counting (the delivery the recorder uses, without writing anything);
   - recorder: lbg_net.record.Recorder, as the service runs it.
   CPU of this process (utime+stime from /proc/self/stat, all threads) per wall
   second, and of the recorder thread alone; counted drops; messages sent but
   not in the file (lost before the recorder: the bus under load).
2. Replay of the recording at 1x: how late each message goes out against its
   schedule (p50/p99/max), against a plain ``time.sleep`` loop on the same schedule.

    python bench/bench_recorder.py [--duration 10]
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

import numpy as np

from lbg_net.bus import messages as m
from lbg_net.testing import connector_config, listener_config
from lbg_net.bus.transport import open_session

CLK_TCK = os.sysconf("SC_CLK_TCK")


def cpu_seconds() -> float:
    """utime + stime of this process (all threads), from /proc/self/stat."""
    fields = Path("/proc/self/stat").read_text().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / CLK_TCK


# --------------------------------------------------------------------------- publisher process


def _traffic(t: float, seq: int):
    """(topic, message) pairs due at tick ``seq`` of a 1 kHz clock."""
    out = [
        (
            m.STYLUS_STATE,
            m.StylusState(
                seq=seq,
                stamp_s=t,
                position_m=(0.01, 0.02, 0.03),
                velocity_m_s=(0.1, 0.0, 0.0),
                force_n=(0.5, 0.0, -0.2),
                buttons=0,
                fault=0,
            ),
        )
    ]
    if seq % 2 == 0:
        out.append(
            (
                m.WHEEL_STATE,
                m.WheelPedalState(
                    seq=seq,
                    stamp_s=t,
                    steer_rad=0.1,
                    steer_rate_rad_s=0.2,
                    pedal_rad=0.05,
                    pedal_rate_rad_s=0.0,
                    steer_torque_nm=0.3,
                    pedal_torque_nm=0.1,
                    fault=0,
                ),
            )
        )
    if seq % 20 == 0:
        imp = dict(
            seq=seq,
            stamp_s=t,
            stiffness=10.0,
            damping=1.0,
            setpoint_rad=0.1,
            setpoint_rate_rad_s=0.0,
            force_limit=2.0,
            valid_until_s=t + 0.1,
        )
        out += [
            (m.DRIVE, m.DriveCommand(seq=seq, stamp_s=t, linear_m_s=0.4, angular_rad_s=0.1)),
            (
                m.ROBOT_STATE,
                m.RobotState(
                    seq=seq,
                    stamp_s=t,
                    x_m=1.0,
                    y_m=0.2,
                    heading_rad=0.1,
                    linear_m_s=0.4,
                    angular_rad_s=0.1,
                    wheel_left_rad_s=5.0,
                    wheel_right_rad_s=5.2,
                    collision=False,
                    collisions=0,
                    finished=False,
                    stop_reason="",
                ),
            ),
            (
                m.ULTRASONIC,
                m.UltrasonicReading(
                    seq=seq, stamp_s=t, distance_m=1.2, angle_rad=0.1, range_m=3.0, valid=True
                ),
            ),
            (m.IMPEDANCE_STEER, m.ImpedanceCommand(axis="steer", **imp)),
            (m.IMPEDANCE_PEDAL, m.ImpedanceCommand(axis="pedal", **imp)),
            (
                m.IMPEDANCE_STYLUS,
                m.StylusImpedanceCommand(
                    seq=seq,
                    stamp_s=t,
                    stiffness=200.0,
                    damping=5.0,
                    force_limit=3.0,
                    valid_until_s=t + 0.1,
                    path_m=tuple(np.linspace(0, 0.1, 192)),
                ),
            ),
            (
                m.SIMILARITY,
                m.Similarity(
                    seq=seq,
                    stamp_s=t,
                    models=("expert", "novice"),
                    scores=(-3.2, -7.9),
                    stiffness=20.0,
                    damping=2.0,
                ),
            ),
            (
                m.SETPOINTS,
                m.Setpoints(
                    seq=seq,
                    stamp_s=t,
                    steer_rad=0.1,
                    steer_rate_rad_s=0.0,
                    pedal_rad=0.05,
                    pedal_rate_rad_s=0.0,
                ),
            ),
        ]
    if seq % 500 == 0:
        out.append(
            (
                m.health_topic("bench"),
                m.Health(
                    seq=seq,
                    stamp_s=t,
                    service="bench",
                    state="running",
                    rate_hz=1000.0,
                    cycles=seq,
                    late_cycles=0,
                    max_late_s=0.0,
                    p99_late_s=0.0,
                    rejected={},
                    detail="",
                ),
            )
        )
    return out


def publisher_main(endpoint: str, duration: float) -> None:
    import zenoh

    session = open_session(connector_config(endpoint))
    pubs = {}
    time.sleep(1.0)  # let the session meet the subscriber
    sent: dict[str, int] = {}
    t0 = time.monotonic()
    seq = 0
    while True:
        now = time.monotonic()
        if now - t0 >= duration:
            break
        for topic, msg in _traffic(now, seq):
            pub = pubs.get(topic.key("bench"))
            if pub is None:
                pub = pubs[topic.key("bench")] = session.declare_publisher(
                    topic.key("bench"), congestion_control=zenoh.CongestionControl.BLOCK
                )
            pub.put(m.encode(msg))
            sent[topic.key("bench")] = sent.get(topic.key("bench"), 0) + 1
        seq += 1
        delay = t0 + seq / 1000 - time.monotonic()
        if delay > 0:
            time.sleep(delay)
    time.sleep(0.5)
    print(json.dumps({"sent": sent, "wall": time.monotonic() - t0}), flush=True)
    session.close()


# --------------------------------------------------------------------------- measured side


def _run_publisher(endpoint: str, duration: float) -> dict:
    proc = subprocess.run(
        [sys.executable, __file__, "--publisher", endpoint, "--duration", str(duration)],
        capture_output=True,
        text=True,
        timeout=duration + 60,
        check=False,
    )
    if proc.returncode != 0:
        raise SystemExit(f"publisher failed:\n{proc.stderr}")
    return json.loads(proc.stdout.strip().splitlines()[-1])


def thread_cpu_seconds(native_id: int) -> float:
    """utime + stime of one thread of this process."""
    fields = Path(f"/proc/self/task/{native_id}/stat").read_text().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / CLK_TCK


def measure(mode: str, duration: float, path: Path, poll_period_s: float) -> dict:
    import zenoh

    from lbg_net.record.recorder import Recorder

    cfg, endpoint = listener_config()
    session = open_session(cfg)
    # a transport to the publisher closed mid-run (a lease expired under load) loses
    # what was in flight before any subscriber sees it: count such events
    closed = []
    events = session.info.declare_transport_events_listener(
        lambda e: closed.append(time.monotonic()) if e.kind == zenoh.SampleKind.DELETE else None
    )
    count = [0]
    recorder = None
    sub = None
    stop = threading.Event()
    if mode == "recorder":
        recorder = Recorder(path, {"bench": "recorder"}, poll_period_s=poll_period_s)
        recorder.subscribe(session, ["lbg/**"])
    elif mode == "callback":

        def on_sample(sample, count=count):
            sample.payload.to_bytes()
            count[0] += 1

        sub = session.declare_subscriber("lbg/**", on_sample)
    else:
        sub = session.declare_subscriber("lbg/**", zenoh.handlers.FifoChannel(50_000))

        def drain(recv=sub.try_recv):
            while not stop.is_set():
                while (s := recv()) is not None:
                    str(s.key_expr), s.payload.to_bytes()
                    count[0] += 1
                time.sleep(poll_period_s)

        drainer = threading.Thread(target=drain, daemon=True)
        drainer.start()
    result = {}
    done = threading.Event()

    def run():
        result.update(_run_publisher(endpoint, duration))
        done.set()

    threading.Thread(target=run, daemon=True).start()
    time.sleep(1.0)  # publisher start-up: not measured
    tid = recorder._thread.native_id if recorder is not None else None
    c0, w0 = cpu_seconds(), time.monotonic()
    t0 = thread_cpu_seconds(tid) if tid else 0.0
    done.wait(duration + 60)
    c1, w1 = cpu_seconds(), time.monotonic()
    t1 = thread_cpu_seconds(tid) if tid else 0.0
    out = {
        "cpu_pct": 100.0 * (c1 - c0) / (w1 - w0),
        "thread_pct": 100.0 * (t1 - t0) / (w1 - w0),
        "sent": sum(result["sent"].values()),
        "dropped": 0,
        "closed": 0,
    }
    if recorder is not None:
        recorder.stop()
        s = recorder.stats()
        out.update(received=s.received, written=s.written, dropped=s.dropped, rejected=s.rejected)
    else:
        time.sleep(0.1)
        stop.set()
        out.update(received=count[0])
    # the publisher's own exit (0.5 s after its last put) closes it once more
    out["closed"] = sum(1 for t in closed if t < w1 - 0.4)
    if mode == "callback":
        sub.undeclare()
    events.undeclare()
    session.close()  # (a channel subscription goes with its session)
    return out


def replay_timing(path: Path, limit_s: float) -> tuple[np.ndarray, np.ndarray]:
    """Lateness of replayed messages, and of a plain sleep loop on the same schedule (s)."""
    from lbg_net.record.reader import RecordingReader
    from lbg_net.record.replay import Replayer, ReplayOptions

    times = []
    for msg in RecordingReader(path).messages():
        if msg.channel.rejected:
            continue
        times.append(msg.log_time_ns)
        if (msg.log_time_ns - times[0]) * 1e-9 > limit_s:
            break
    sched = (np.asarray(times) - times[0]) * 1e-9
    base = np.empty(len(sched))
    t0 = time.monotonic()
    for i, s in enumerate(sched):
        delay = t0 + s - time.monotonic()
        if delay > 0:
            time.sleep(delay)
        base[i] = time.monotonic() - (t0 + s)

    cfg, _ = listener_config()
    session = open_session(cfg)
    replayer = Replayer(path, session, ReplayOptions(rate=1.0))
    stop = threading.Event()
    threading.Timer(limit_s + 0.05, stop.set).start()
    report = replayer.run(stop)
    replayer.close()
    session.close()
    return np.asarray(report.lateness_s), base


def fmt(a: np.ndarray) -> str:
    p50, p99 = np.percentile(a, [50, 99]) * 1e3
    return f"p50 {p50:.3f} ms  p99 {p99:.3f} ms  max {a.max() * 1e3:.3f} ms  (n={len(a)})"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument(
        "--duration", type=float, default=10.0, help="seconds of traffic per measurement"
    )
    ap.add_argument("--repeat", type=int, default=3, help="baseline/recorder pairs and replay runs")
    ap.add_argument(
        "--poll", type=float, default=0.005, help="recorder / channel poll period, s (default 0.005, the service default)"
    )
    ap.add_argument("--publisher", default=None, help=argparse.SUPPRESS)
    args = ap.parse_args()
    if args.publisher:
        publisher_main(args.publisher, args.duration)
        return
    from lbg_net.record.reader import RecordingReader

    print(
        f"publisher: stylus 1 kHz + wheel 500 Hz + 8 topics at 50 Hz + health, {args.duration:.0f} s, "
        f"another process; {os.cpu_count()} cores"
    )
    with tempfile.TemporaryDirectory() as tmp:
        cpu: dict[str, list[float]] = {"callback": [], "channel": [], "recorder": []}
        rec_thread, drops, missing = [], [], []
        for r in range(args.repeat):  # interleaved so machine noise hits all alike
            path = Path(tmp) / f"bench{r}.mcap"
            line = [f"  run {r + 1}"]
            for mode in cpu:
                load = os.getloadavg()[0]
                res = measure(mode, args.duration, path, args.poll)
                cpu[mode].append(res["cpu_pct"])
                line.append(
                    f"{mode} {res['cpu_pct']:.1f} % (load {load:.1f}, "
                    f"{res['received']}/{res['sent']} received"
                    + (f", transport to the publisher lost {res['closed']}x" if res["closed"] else "")
                    + ")"
                )
            in_file = sum(c.count for c in RecordingReader(path).scan().channels.values())
            rec_thread.append(res["thread_pct"])
            drops.append(res["dropped"])
            missing.append(res["sent"] - in_file)
            print(
                "; ".join(line) + f"; recorder thread {res['thread_pct']:.1f} %, in file {in_file}, "
                f"counted drops {res['dropped']}, rejected {res['rejected']}, sent but not in file "
                f"{res['sent'] - in_file}, {path.stat().st_size / 1e6:.2f} MB"
            )
        med = {k: float(np.median(v)) for k, v in cpu.items()}
        print(
            f"median CPU of one core: recorder {med['recorder']:.1f} % "
            f"(its recorder thread {float(np.median(rec_thread)):.1f} %); baselines: callback counter "
            f"{med['callback']:.1f} %, channel-draining counter {med['channel']:.1f} %; ratio recorder / "
            f"callback {med['recorder'] / max(med['callback'], 1e-9):.2f}x, recorder / channel "
            f"{med['recorder'] / max(med['channel'], 1e-9):.2f}x; counted drops {sum(drops)}, "
            f"sent but not in file {sum(missing)} (poll {args.poll * 1e3:.0f} ms)"
        )
        p99s, base99s = [], []
        for r in range(args.repeat):
            late, sleep_base = replay_timing(path, min(args.duration - 2, 8.0))
            p99s.append(np.percentile(late, 99))
            base99s.append(np.percentile(sleep_base, 99))
            print(
                f"  replay run {r + 1} (load {os.getloadavg()[0]:.1f}): replay {fmt(late)}; "
                f"sleep loop {fmt(sleep_base)}"
            )
        p99, b99 = float(np.median(p99s)) * 1e3, float(np.median(base99s)) * 1e3
        print(
            f"median p99 timing error at 1x: replay {p99:.3f} ms, plain sleep loop {b99:.3f} ms, "
            f"ratio {p99 / max(b99, 1e-9):.2f}"
        )


if __name__ == "__main__":
    main()
