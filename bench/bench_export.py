"""Export speed of a full simulated session, against baselines in the same run.

The session is synthesised through the recorder's writer (``McapLog``, as the recorder
writes: one channel per key, zstd chunks, the header fast path) at the full simulated
setup's rates: stylus state 1 kHz, wheel state 500 Hz, drive, robot state, ultrasonic,
impedance steer/pedal/stylus (a 64-point path), similarity and set-points at 50 Hz,
health of 8 services at 2 Hz (1.9 kHz in all), values varying as a drive would, log
and publish times on a wall clock 0.3 ms apart.

Then, timed: the read floor (``RecordingReader`` + decode of every message, what any
export costs at least), each export format, and the ROS 2 export with rosbags'
typestore serialising (``--cdr typestore``, the reference the direct packer is
checked against) on the first ``--typestore-s`` seconds. Real-time factor = session
length / time (target >= 20x for the ROS 2 export), both per wall second and per CPU
second of this process (the machine is shared: on a loaded one the wall figure says
more about the other jobs than about the exporter).

    python bench/bench_export.py [--minutes 10] [--formats ros2 json csv parquet] [--typestore-s 60]
"""

from __future__ import annotations

import argparse
import math
import tempfile
import time
from pathlib import Path

from lbg_net.bus import messages as m
from lbg_net.bus.messages import decoder_for
from lbg_net.record.export import export
from lbg_net.record.reader import RecordingReader
from lbg_net.record.schema import envelope
from lbg_net.record.writer import McapLog, WriterOptions

WALL0_NS = 1_800_000_000 * 10**9
SERVICES = ("wheel", "phantom", "teleop", "robot", "inference", "guidance", "recorder", "viewer")


def _messages(k: int, t: float):
    """(key, message) due at tick ``k`` (1 kHz) at sender time ``t``."""
    s = math.sin(0.5 * t)
    out = [("lbg/rig1/phantom/state", m.StylusState(
        seq=k, stamp_s=t, position_m=(0.05 * s, 0.02 * math.cos(0.5 * t), 0.001 * k % 0.1),
        velocity_m_s=(0.025 * math.cos(0.5 * t), -0.01 * s, 0.0), force_n=(0.3 * s, 0.0, -0.1), buttons=0, fault=0))]
    if k % 2 == 0:
        out.append(("lbg/rig1/wheel/state", m.WheelPedalState(
            seq=k // 2, stamp_s=t, steer_rad=0.4 * s, steer_rate_rad_s=0.2 * math.cos(0.5 * t), pedal_rad=0.1 + 0.05 * s,
            pedal_rate_rad_s=0.0, steer_torque_nm=0.3 * s, pedal_torque_nm=0.0, fault=0)))
    if k % 20 == 0:
        n = k // 20
        out += [
            ("lbg/rig1/teleop/drive", m.DriveCommand(seq=n, stamp_s=t, linear_m_s=0.3 + 0.05 * s, angular_rad_s=0.4 * s)),
            ("lbg/rig1/robot/state", m.RobotState(
                seq=n, stamp_s=t, x_m=0.3 * t, y_m=s, heading_rad=0.5 * s, linear_m_s=0.3, angular_rad_s=0.2 * s,
                wheel_left_rad_s=3.0, wheel_right_rad_s=3.2, collision=False, collisions=0, finished=False,
                stop_reason="")),
            ("lbg/rig1/robot/ultrasonic", m.UltrasonicReading(seq=n, stamp_s=t, distance_m=1.0 + 0.5 * s,
                                                               angle_rad=0.1 * s, range_m=3.0, valid=True)),
            ("lbg/rig1/guidance/impedance/steer", m.ImpedanceCommand(
                seq=n, stamp_s=t, axis="steer", stiffness=2.0 + s, damping=0.05, setpoint_rad=0.4 * s,
                setpoint_rate_rad_s=0.0, force_limit=2.0, valid_until_s=t + 0.1)),
            ("lbg/rig1/guidance/impedance/pedal", m.ImpedanceCommand(
                seq=n, stamp_s=t, axis="pedal", stiffness=1.0, damping=0.02, setpoint_rad=0.1, setpoint_rate_rad_s=0.0,
                force_limit=1.0, valid_until_s=t + 0.1)),
            ("lbg/rig1/guidance/impedance/stylus", m.StylusImpedanceCommand(
                seq=n, stamp_s=t, stiffness=150.0 + 50 * s, damping=2.0, force_limit=3.0, valid_until_s=t + 0.1,
                path_m=tuple(0.001 * (i + n % 10) for i in range(3 * 64)))),
            ("lbg/rig1/inference/similarity", m.Similarity(seq=n, stamp_s=t, models=("expert", "novice"),
                                                           scores=(-10.0 + s, -12.0 - s), stiffness=3.0, damping=0.1)),
            ("lbg/rig1/inference/setpoints", m.Setpoints(seq=n, stamp_s=t, steer_rad=0.4 * s, steer_rate_rad_s=0.0,
                                                         pedal_rad=0.1, pedal_rate_rad_s=0.0)),
        ]
    if k % 500 == 0:
        for name in SERVICES:
            out.append((f"lbg/rig1/{name}/health", m.Health(
                seq=k // 500, stamp_s=t, service=name, state="running", rate_hz=500.0, cycles=k, late_cycles=k // 1000,
                max_late_s=1e-3, p99_late_s=2e-4, rejected={}, detail="")))
    return out


def synthesise(path: Path, seconds: float) -> int:
    log = McapLog(path, WriterOptions(), {"operator": "bench", "rig": "rig1"})
    n = 0
    for k in range(int(seconds * 1000)):
        t = 100.0 + k * 1e-3
        for key, msg in _messages(k, t):
            payload = m.encode(msg)
            pub_ns = WALL0_NS + int(t * 1e9)
            log_ns = pub_ns + 300_000
            known = log.parse_known(key, payload)
            if known is not None:
                log.add(known[0], known[1], log_ns, pub_ns, payload)
            else:
                log.write(key, payload, log_ns, envelope(payload), pub_ns)
            n += 1
        log.tick(time.monotonic())
    log.finish({})
    return n


def timed(fn) -> tuple[float, float]:
    """(wall s, CPU s of this process) of ``fn()``."""
    t0, c0 = time.perf_counter(), time.process_time()
    fn()
    return time.perf_counter() - t0, time.process_time() - c0


def read_floor(path: Path) -> int:
    """Read and decode every message as the exporter does (a bound decoder per channel)."""
    n, decoders = 0, {}
    for rec in RecordingReader(path).messages():
        dec = decoders.get(rec.channel.id)
        if dec is None:
            dec = decoders[rec.channel.id] = decoder_for(rec.channel.schema.known_class())
        dec(rec.data)
        n += 1
    return n


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--minutes", type=float, default=10.0)
    ap.add_argument("--formats", nargs="+", default=["ros2", "json", "csv", "parquet"])
    ap.add_argument("--typestore-s", type=float, default=60.0, help="seconds of session for the typestore baseline")
    args = ap.parse_args()
    seconds = args.minutes * 60
    with tempfile.TemporaryDirectory() as tmp:
        src = Path(tmp) / "session.mcap"
        t_gen, _ = timed(lambda: synthesise(src, seconds))
        n = sum(1 for _ in RecordingReader(src).messages())
        print(f"session: {seconds:.0f} s, {n} messages ({n / seconds:.0f} Hz), {src.stat().st_size / 1e6:.1f} MB "
              f"(written in {t_gen:.1f} s)")
        print(f"{'what':<40}{'wall s':>8}{'CPU s':>8}{'CPU us/msg':>11}{'x real time (wall)':>20}"
              f"{'(CPU)':>7}")

        def row(label: str, times: tuple[float, float], count: int, span_s: float) -> None:
            wall, cpu = times
            print(f"{label:<40}{wall:>8.2f}{cpu:>8.2f}{cpu / count * 1e6:>11.2f}{span_s / wall:>20.1f}"
                  f"{span_s / cpu:>7.1f}", flush=True)

        row("read + decode (floor)", timed(lambda: read_floor(src)), n, seconds)
        for fmt in args.formats:
            out = Path(tmp) / f"out.{fmt}"
            try:
                times = timed(lambda: export(src, out, fmt))
            except Exception as exc:  # noqa: BLE001 - e.g. pyarrow missing: report and go on
                print(f"{'export ' + fmt:<40}skipped: {exc}")
                continue
            size = sum(p.stat().st_size for p in out.rglob("*")) if out.is_dir() else out.stat().st_size
            row(f"export {fmt} ({size / 1e6:.0f} MB)", times, n, seconds)
        short = Path(tmp) / "short.mcap"
        n_short = synthesise(short, args.typestore_s)
        for cdr in ("direct", "typestore"):
            times = timed(lambda: export(short, Path(tmp) / f"short.{cdr}.mcap", "ros2", cdr=cdr))
            row(f"export ros2 --cdr {cdr} ({args.typestore_s:.0f} s)", times, n_short, args.typestore_s)


if __name__ == "__main__":
    main()
