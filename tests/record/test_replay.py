"""Replay: a recorded session republished at 1x reaches subscribers as the same
messages in the same order with the same timing; unknown schemas are skipped per
channel; key selection and remapping from the command line; replayed impedance
commands are rendered by a device. (Replay into the inference service:
test_replay_inference.py.)"""

from __future__ import annotations

import json
import threading
import time

import pytest
from mcap.writer import Writer

from lbg_net.cli import main as cli
from lbg_net.bus.messages import DRIVE, WHEEL_STATE, decode, encode
from lbg_net.record.reader import RecordingReader
from lbg_net.record.replay import Replayer, ReplayOptions, is_control_key, remap_key
from lbg_net.record.schema import envelope, schema_bytes
from lbg_net.record.session import wait_connected
from lbg_net.services.recorder import RecorderParams, RecorderService

KEYS = ("lbg/rig1/wheel/state", "lbg/rig1/teleop/drive")


def _replay_session(loopback):
    session = loopback.bus().session
    assert wait_connected(session)
    return session


class Capture:
    """Raw subscriber on a key expression: (key, payload, receive time) in arrival order."""

    def __init__(self, bus, keyexpr):
        self.items: list[tuple[str, bytes, float]] = []
        self._lock = threading.Lock()
        self.sub = bus.session.declare_subscriber(keyexpr, self._on)

    def _on(self, sample):
        with self._lock:
            self.items.append((str(sample.key_expr), sample.payload.to_bytes(), time.monotonic()))

    def of(self, keys):
        return [(k, p) for k, p, _ in self.items if k in keys]


def _record_live_session(tmp_path, loopback, run_service, wait, messages, reliable, seconds=1.0):
    path = tmp_path / "live.mcap"
    svc = RecorderService("recorder", "rig1", RecorderParams(path=path), loopback.bus())
    thread = run_service(svc)
    live = Capture(loopback.bus(), "lbg/rig1/**")
    pub_bus = loopback.bus()
    wheel, drv = reliable(pub_bus, WHEEL_STATE), reliable(pub_bus, DRIVE)
    assert wait(lambda: hasattr(svc, "recorder"))
    time.sleep(0.5)
    t0 = time.monotonic()
    n = int(seconds * 500)
    for i in range(n):
        wheel.put(messages["wheel_state"](i, time.monotonic()))
        if i % 10 == 0:
            drv.put(messages["drive"](i // 10, time.monotonic()))
        time.sleep(max(0.0, t0 + (i + 1) / 500 - time.monotonic()))
    assert wait(lambda: sum(1 for k, _ in live.of(KEYS)) >= n + n // 10, timeout=5)
    assert wait(lambda: svc.recorder.stats().queued == 0)
    thread.stop()
    live.sub.undeclare()
    return path, live


def test_replay_1x_reproduces_the_live_sequence_and_timing(
    tmp_path, loopback, run_service, wait, messages, reliable
):
    path, live = _record_live_session(tmp_path, loopback, run_service, wait, messages, reliable)
    recorded = [
        (m.channel.topic, m.data, m.log_time_ns)
        for m in RecordingReader(path).messages()
        if m.channel.topic in KEYS
    ]
    assert [(k, p) for k, p, _ in recorded] == live.of(KEYS)

    rx_bus = loopback.bus()
    replayed = Capture(rx_bus, "lbg/rig1/**")
    typed = []
    rx_bus.subscriber(WHEEL_STATE, typed.append)  # the typed path validates replayed payloads
    time.sleep(0.3)
    # reliable: under load a DROP control topic may lose samples, which is not what this tests
    replayer = Replayer(
        path,
        _replay_session(loopback),
        ReplayOptions(rate=1.0, keys=("lbg/rig1/wheel/**", "lbg/rig1/teleop/**"), reliable=True),
    )
    t_run = time.monotonic()
    report = replayer.run()
    elapsed = time.monotonic() - t_run
    assert wait(lambda: len(replayed.of(KEYS)) >= len(recorded), timeout=30)
    # the typed subscriber is a second callback: it may still be behind the raw capture
    assert wait(lambda: len(typed) >= 500, timeout=30)
    replayer.close()
    assert replayed.of(KEYS) == live.of(KEYS)
    assert [m.seq for m in typed] == list(range(500))
    # timing, on the replayer's own clock: it follows the recorded schedule, never early
    # (each put at or after its recorded offset) and so never faster than the recording's
    # span; how late on a busy host (p50 < 2 ms, p99 < 50 ms) is bench/bench_recorder.py's
    span_s = (recorded[-1][2] - recorded[0][2]) * 1e-9
    assert min(report.lateness_s) >= 0.0, min(report.lateness_s)
    assert elapsed >= span_s, (elapsed, span_s)
    assert report.messages == len(recorded)


def test_rate_zero_is_fast_and_complete(tmp_path, loopback, run_service, wait, messages, reliable):
    path, live = _record_live_session(
        tmp_path, loopback, run_service, wait, messages, reliable, seconds=1.0
    )
    rx = Capture(loopback.bus(), "lbg/rig1/**")
    time.sleep(0.3)
    replayer = Replayer(path, _replay_session(loopback), ReplayOptions(rate=0.0))
    t = time.monotonic()
    report = replayer.run()
    elapsed = time.monotonic() - t
    replayer.close()
    # no schedule: done sooner than the recording's span, which a scheduled replay takes at
    # least (the figure: bench/bench_recorder.py)
    times = [m.log_time_ns for m in RecordingReader(path).messages()]
    assert elapsed < (max(times) - min(times)) * 1e-9, elapsed
    assert report.messages >= 550
    assert wait(lambda: rx.of(KEYS) == live.of(KEYS), timeout=30)  # rate 0 publishes reliably


def test_unknown_schema_version_is_skipped_per_channel(tmp_path, loopback, wait, messages, capsys):
    path = tmp_path / "old.mcap"
    with path.open("wb") as f:
        w = Writer(f)
        w.start("lbg", "test")
        spec = json.loads(schema_bytes(type(messages["drive"](0, 0.0))))
        spec["version"] = 2
        old = w.register_schema("lbg.DriveCommand", "jsonschema", json.dumps(spec).encode())
        good = w.register_schema(
            "lbg.WheelPedalState", "jsonschema", schema_bytes(type(messages["wheel_state"](0, 0)))
        )
        c_old = w.register_channel("lbg/rig1/teleop/drive", "msgpack", old)
        c_good = w.register_channel("lbg/rig1/wheel/state", "msgpack", good)
        for i in range(20):
            w.add_message(c_old, log_time=i * 1_000_000, publish_time=0, data=b"\x93whatever")
            w.add_message(
                c_good,
                log_time=i * 1_000_000,
                publish_time=0,
                data=encode(messages["wheel_state"](i, 1.0)),
            )
        w.finish()
    rx = Capture(loopback.bus(), "lbg/rig1/**")
    time.sleep(0.3)
    notes = []
    replayer = Replayer(
        path, _replay_session(loopback), ReplayOptions(rate=0), on_note=notes.append
    )
    report = replayer.run()
    replayer.close()
    assert report.skipped == {
        "lbg/rig1/teleop/drive": "lbg.DriveCommand version 2 recorded, this build knows version 1"
    }
    assert len(notes) == 1 and "teleop/drive" in notes[0]
    assert cli(["info", str(path)]) == 0
    out = capsys.readouterr().out
    assert (
        "lbg.DriveCommand v2 ?" in out and "version 2 recorded, this build knows version 1" in out
    )
    assert wait(lambda: len(rx.items) >= 20)
    assert {k for k, _, _ in rx.items} == {"lbg/rig1/wheel/state"}


def test_cli_keys_and_remap(tmp_path, loopback, run_service, wait, messages, capsys, reliable):
    path, _ = _record_live_session(
        tmp_path, loopback, run_service, wait, messages, reliable, seconds=0.4
    )
    rx = Capture(loopback.bus(), "lbg/**")
    time.sleep(0.3)
    code = cli(
        [
            "replay",
            str(path),
            "--rate",
            "0",
            "--connect",
            loopback.endpoint,
            "--keys",
            "lbg/rig1/teleop/**",
            "--remap",
            "lbg/rig1=lbg/rig9",
        ]
    )
    assert code == 0
    assert "replayed 20 messages on 1 keys" in capsys.readouterr().out
    assert wait(lambda: len(rx.items) >= 20)
    time.sleep(0.2)
    assert {k for k, _, _ in rx.items} == {"lbg/rig9/teleop/drive"}
    assert [decode(p).seq for _, p, _ in rx.items] == list(range(20))


def test_remap_and_qos_helpers():
    assert remap_key("lbg/rig1/wheel/state", (("lbg/rig1", "lbg/r2"),)) == "lbg/r2/wheel/state"
    assert remap_key("lbg/rig10/wheel/state", (("lbg/rig1", "lbg/r2"),)) == "lbg/rig10/wheel/state"
    assert is_control_key("lbg/x/wheel/state") and not is_control_key("lbg/x/wheel/health")


def test_cli_replay_errors(tmp_path, capsys):
    bad = tmp_path / "bad.mcap"
    bad.write_bytes(b"nope")
    assert cli(["replay", str(bad), "--connect", "tcp/127.0.0.1:1"]) == 2
    assert "not an MCAP file" in capsys.readouterr().err
    assert cli(["replay", str(bad), "--remap", "nonsense", "--connect", "tcp/127.0.0.1:1"]) == 2
    assert "OLD=NEW" in capsys.readouterr().err


@pytest.mark.slow
def test_replayed_impedance_commands_drive_a_device(tmp_path, loopback, run_service, wait):
    """The re-stamping decision, end to end: replayed commands carry stamps seconds
    in the past, yet the wheel renders them, because validity is the duration
    valid_until_s - stamp_s counted from arrival; once the replay ends they expire."""
    from lbg_net.devices.wheel.sim import SimWheelPedal
    from lbg_net.services.wheel import WheelPedalParams, WheelPedalService

    from lbg_net.bus.messages import IMPEDANCE_STEER, ImpedanceCommand

    path = tmp_path / "guidance.mcap"
    rec = RecorderService(
        "recorder",
        "rig1",
        RecorderParams(path=path, keys=("lbg/rig1/guidance/**",)),
        loopback.bus(),
    )
    rec_thread = run_service(rec)
    assert wait(lambda: hasattr(rec, "recorder"))
    pub = loopback.bus().publisher(IMPEDANCE_STEER)
    time.sleep(0.5)
    for i in range(100):  # 2 s of guidance at 50 Hz, each command valid for 0.1 s
        now = time.monotonic()
        pub.put(
            ImpedanceCommand(
                seq=i,
                stamp_s=now,
                axis="steer",
                stiffness=5.0,
                damping=0.0,
                setpoint_rad=0.5,
                setpoint_rate_rad_s=0.0,
                force_limit=2.0,
                valid_until_s=now + 0.1,
            )
        )
        time.sleep(0.02)
    assert wait(lambda: rec.recorder.stats().written >= 90)
    rec_thread.stop()
    time.sleep(1.0)  # every recorded stamp is now > 1 s old

    wheel = WheelPedalService(
        "wheel", "rig1", WheelPedalParams(rate_hz=500.0), loopback.bus(), SimWheelPedal()
    )
    states = []
    watcher = loopback.bus()
    watcher.subscriber(WHEEL_STATE, lambda s: states.append((time.monotonic(), s)))
    run_service(wheel)
    assert wait(lambda: len(states) > 100, timeout=10)
    before = [s.steer_torque_nm for _, s in states]
    assert all(t == 0.0 for t in before), "no guidance yet"
    replayer = Replayer(path, _replay_session(loopback), ReplayOptions(rate=1.0, reliable=True))
    t_start = time.monotonic()
    report = replayer.run()
    t_end = time.monotonic()
    replayer.close()
    time.sleep(0.4)

    def law(s):  # what the wheel renders for the recorded command: -K (angle - set-point), clamped
        return min(max(-5.0 * (s.steer_rad - 0.5), -2.0), 2.0)

    during = [s for t, s in states if t_start + 0.2 < t < t_end - 0.1]
    after = [s for t, s in states if t > t_end + 0.2]
    assert report.messages >= 90
    rendered = sum(
        abs(s.steer_torque_nm - law(s)) < 1e-9 and s.steer_torque_nm != 0.0 for s in during
    )
    assert during and rendered > 0.9 * len(during), "replayed commands are rendered"
    assert after and all(s.steer_torque_nm == 0.0 for s in after), "and expire after the replay"


def test_loop_repeats_until_stopped(tmp_path, loopback, messages):
    from lbg_net.record.writer import McapLog, WriterOptions

    path = tmp_path / "loop.mcap"
    log = McapLog(path, WriterOptions(), {})
    for i in range(10):  # 10 messages over 90 ms
        m = messages["wheel_state"](i, 1.0 + 0.01 * i)
        log.write("lbg/rig1/wheel/state", encode(m), 10**12 + i * 10_000_000, envelope(encode(m)))
    log.finish({})
    stop = threading.Event()
    replayer = Replayer(path, _replay_session(loopback), ReplayOptions(rate=1.0, loop=True))
    threading.Timer(1.5, stop.set).start()
    done = []
    runner = threading.Thread(target=lambda: done.append(replayer.run(stop)), daemon=True)
    runner.start()
    runner.join(30)  # a loop replay never ends on its own: returning at all is stopping when asked
    assert done and stop.is_set(), "the loop replay did not stop when asked"
    report = done[0]
    replayer.close()
    assert report.passes >= 3  # 1.5 s of a 90 ms recording, even on a loaded machine
    assert report.messages >= 10 * (report.passes - 1)
