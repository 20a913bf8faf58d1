"""Recorder service over a real Zenoh bus: channels, counts, order, values, manifest,
rejected payloads, health, and a full disk."""

from __future__ import annotations

import errno
import json
import time
from itertools import pairwise

import pytest
from lbg_net.services.recorder import RecorderParams, RecorderService

from lbg_net.bus.messages import DRIVE, WHEEL_STATE, Health, WheelPedalState, decode, encode, health_topic
from lbg_net.record.reader import RecordingReader
from lbg_net.record.recorder import Recorder
from lbg_net.record.writer import FileSink, WriterOptions


def _start_recorder(loopback, run_service, wait, path, **params):
    rec_bus = loopback.bus()
    svc = RecorderService("recorder", "rig1", RecorderParams(path=path, **params), rec_bus)
    thread = run_service(svc)
    assert wait(lambda: hasattr(svc, "recorder"))
    return svc, thread


def _until_recorded(pub_bus, svc, wait):
    """Probe until the recorder's subscription sees this publisher (Zenoh declares propagate)."""
    probe = pub_bus.session.declare_publisher("lbg/rig1/probe/x")
    seen = lambda: any(k.startswith("lbg/rig1/probe/x:") for k in svc.bus.rejects.snapshot())
    assert wait(lambda: (probe.put(b"probe"), seen())[1], timeout=10)
    probe.undeclare()
    time.sleep(0.3)  # let gossip finish connecting the peers directly


def _run_watched(loopback, run_service, wait, svc):
    """Run ``svc`` with its health collected; returns (thread, healths, a publishing bus it hears)."""
    thread = run_service(svc)
    healths: list[Health] = []
    loopback.bus().subscriber(health_topic("recorder"), healths.append)
    assert wait(lambda: hasattr(svc, "recorder"))
    pub_bus = loopback.bus()
    _until_recorded(pub_bus, svc, wait)
    return thread, healths, pub_bus


def test_records_channels_counts_order_values(
    tmp_path, loopback, run_service, wait, messages, reliable
):
    path = tmp_path / "s.mcap"
    svc, thread = _start_recorder(
        loopback, run_service, wait, path, operator="op7", subject="s3", notes="bench run"
    )
    pub_bus = loopback.bus()
    _until_recorded(pub_bus, svc, wait)
    wheel, drv = reliable(pub_bus, WHEEL_STATE), reliable(pub_bus, DRIVE)
    raw = pub_bus.session.declare_publisher("lbg/rig1/junk/x")
    sent_wheel, sent_drive = [], []
    t0 = time.monotonic()
    for i in range(600):
        m = messages["wheel_state"](i, time.monotonic())
        wheel.put(m)
        sent_wheel.append(m)
        if i % 10 == 0:
            d = messages["drive"](i // 10, time.monotonic())
            drv.put(d)
            sent_drive.append(d)
        if i % 200 == 0:
            raw.put(b"\x93not an lbg message")
        time.sleep(max(0.0, t0 + (i + 1) / 500 - time.monotonic()))
    assert wait(lambda: svc.recorder.stats().written >= 600 + 60 + 3 + 1, timeout=10)
    thread.stop()

    reader = RecordingReader(path)
    got: dict[str, list] = {}
    log_times = []
    for m in reader.messages():
        got.setdefault(m.channel.topic, []).append(m)
        log_times.append(m.log_time_ns)
    assert reader.finalised and reader.complete and reader.damage is None
    wheel_ch = next(c for c in reader.channels.values() if c.topic == "lbg/rig1/wheel/state")
    assert wheel_ch.message_encoding == "msgpack"
    assert wheel_ch.schema.name == "lbg.WheelPedalState" and wheel_ch.schema.version == WheelPedalState.VERSION == 2
    assert wheel_ch.schema.known_class() is WheelPedalState
    # values and order survive byte for byte
    assert [decode(m.data) for m in got["lbg/rig1/wheel/state"]] == sent_wheel
    assert [decode(m.data) for m in got["lbg/rig1/teleop/drive"]] == sent_drive
    assert log_times == sorted(log_times)
    # publish_time is the publisher's HLC timestamp: wall clock (the recorder's host
    # here), increasing per publisher; the log time is the sender's stamp clamped to the
    # arrival window, taken just before the put that the HLC stamps
    first = got["lbg/rig1/wheel/state"][0]
    wheel_pub = [m.publish_time_ns for m in got["lbg/rig1/wheel/state"]]
    assert wheel_pub == sorted(set(wheel_pub))
    assert all(-5e6 < m.log_time_ns - m.publish_time_ns < 2e9 for m in got["lbg/rig1/wheel/state"])
    assert abs(first.publish_time_ns - (time.time_ns() - (time.monotonic() - sent_wheel[0].stamp_s) * 1e9)) < 1e9
    assert first.sequence == 0 and got["lbg/rig1/wheel/state"][-1].sequence == 599
    # undecodable payloads are kept apart and counted
    assert len(got["@rejected/lbg/rig1/junk/x"]) == 3
    assert all(m.data == b"\x93not an lbg message" for m in got["@rejected/lbg/rig1/junk/x"])
    assert svc.recorder.stats().rejected >= 3 + 1  # + the probe
    assert svc.recorder.stats().dropped == 0
    # the recorder's own health was recorded too, and says what it wrote
    assert any(k.endswith("/recorder/health") for k in got)
    man = reader.session
    assert (man["operator"], man["subject"], man["notes"], man["rig"]) == (
        "op7",
        "s3",
        "bench run",
        "rig1",
    )
    assert json.loads(man["keys"]) == ["lbg/**"]
    assert json.loads(man["software"])["mcap"]
    end = reader.session_end
    assert end["reason"] == "stopped" and int(end["dropped"]) == 0
    assert json.loads(end["channel_counts"])["lbg/rig1/wheel/state"] == 600


def test_flushes_chunks_on_time_and_fsyncs_periodically(tmp_path, messages):
    """Without finishing, the file holds every message older than the flush period,
    and it is fsync'd about every fsync_period_s."""
    from lbg_net.bus.messages import encode

    syncs = []

    class CountingSink(FileSink):
        def sync(self):
            syncs.append(time.monotonic())
            super().sync()

    path = tmp_path / "t.mcap"
    rec = Recorder(
        path,
        {},
        options=WriterOptions(flush_period_s=0.2, chunk_size=1 << 20, fsync_period_s=0.5),
        open_sink=CountingSink,
    )
    t0 = time.monotonic()
    for i in range(50):
        rec.offer("lbg/rig1/wheel/state", encode(messages["wheel_state"](i, time.monotonic())))
    time.sleep(0.6)
    reader = RecordingReader(path)
    n = sum(1 for _ in reader.messages())  # the writer is still open: read what is on disk
    time.sleep(1.0)
    rec.stop()
    assert not reader.finalised
    assert n == 50
    periodic = [t for t in syncs if t > t0]
    assert 2 <= len(periodic) <= 5  # ~1.6 s at a 0.5 s period, plus the one at finish


class FullDisk(FileSink):
    """A disk with room for ``capacity`` bytes: writes past it fail with ENOSPC."""

    capacity = 60_000

    def _os_write(self, data):
        room = self.capacity - self._offset
        if room <= 0:
            raise OSError(errno.ENOSPC, "No space left on device")
        return super()._os_write(data[:room])


def test_full_disk_stops_with_fault_and_readable_file(
    tmp_path, loopback, run_service, wait, messages, reliable
):
    class FullDiskRecorder(RecorderService):
        open_sink = FullDisk

    path = tmp_path / "full.mcap"
    rec_bus = loopback.bus()
    svc = FullDiskRecorder(
        "recorder",
        "rig1",
        RecorderParams(path=path, flush_period_s=0.05, compression="none"),
        rec_bus,
    )
    thread, healths, pub_bus = _run_watched(loopback, run_service, wait, svc)
    wheel = reliable(pub_bus, WHEEL_STATE)
    for i in range(3000):
        wheel.put(messages["wheel_state"](i, time.monotonic()))
        time.sleep(0.001)
        if svc.recorder.fault:
            break
    assert wait(lambda: any(h.state == "fault" for h in healths), timeout=5)
    fault = next(h for h in healths if h.state == "fault")
    assert "ENOSPC" in fault.detail
    thread.stop()
    reader = RecordingReader(path)
    recorded = [
        decode(m.data) for m in reader.messages() if m.channel.topic == "lbg/rig1/wheel/state"
    ]
    assert reader.damage is None and reader.finalised  # closed cleanly at the last flush
    assert path.stat().st_size <= FullDisk.capacity
    assert recorded, "everything up to the last flush is kept"
    seqs = [m.seq for m in recorded]
    assert seqs == list(range(seqs[0], seqs[0] + len(seqs)))


def test_params_validation():
    with pytest.raises(ValueError):
        RecorderParams(flush_period_s=2.0)
    with pytest.raises(ValueError):
        RecorderParams(keys=())
    with pytest.raises(ValueError):
        RecorderParams(poll_period_s=0.0)
    with pytest.raises(ValueError):
        RecorderParams(max_backlog_mb=0.0)


def test_never_overwrites_an_existing_recording(tmp_path):
    from lbg_net.services.recorder import expand_path

    (tmp_path / "rig1-x.mcap").write_bytes(b"precious")
    first = expand_path(tmp_path / "{rig}-x.mcap", "rig1")
    assert first == tmp_path / "rig1-x-1.mcap"
    first.write_bytes(b"")
    assert expand_path(tmp_path / "{rig}-x.mcap", "rig1") == tmp_path / "rig1-x-2.mcap"
    assert (tmp_path / "rig1-x.mcap").read_bytes() == b"precious"


def test_unwritable_path_is_a_clear_error(tmp_path, capsys):
    from lbg_net.cli import main as cli

    blocker = tmp_path / "file"
    blocker.write_text("")
    code = cli(
        ["record", "--connect", "tcp/127.0.0.1:9", "-o", str(blocker / "x.mcap"), "--duration", "1"]
    )
    assert code == 2
    assert "cannot create" in capsys.readouterr().err


def test_full_queue_drops_and_counts_without_blocking(tmp_path, messages):
    from lbg_net.bus.messages import encode

    rec = Recorder(tmp_path / "q.mcap", {}, max_queue=5)
    payload = encode(messages["wheel_state"](1, 1.0))
    for _ in range(20_000):
        rec.offer("lbg/rig1/wheel/state", payload)
    rec.stop()
    s = rec.stats()
    assert s.dropped > 0 and s.received == 20_000
    assert s.written + s.dropped == s.received
    assert rec.rejects.snapshot()["recorder:dropped"] == s.dropped
    # the callback side never waits for the writer: one that waited for room would drop
    # nothing (dropped > 0 above); how fast an offer is, no bench measures yet
    assert RecordingReader(tmp_path / "q.mcap").scan().channels[1].count == s.written


class SlowDisk(FileSink):
    """A disk that takes 0.2 s per write: the backlog grows while samples keep coming."""

    BUFFER_BYTES = 1024

    def _os_write(self, data):
        time.sleep(0.2)
        return super()._os_write(data)


def test_slow_disk_drops_are_counted_in_health_and_the_bus_never_waits(
    tmp_path, loopback, run_service, wait, messages, reliable
):
    class SlowRecorder(RecorderService):
        open_sink = SlowDisk

    path = tmp_path / "slow.mcap"
    svc = SlowRecorder(
        "recorder",
        "rig1",
        RecorderParams(path=path, flush_period_s=0.05, compression="none", max_backlog_mb=0.004),
        loopback.bus(),
    )
    thread, healths, pub_bus = _run_watched(loopback, run_service, wait, svc)
    wheel = reliable(pub_bus, WHEEL_STATE)
    n_sent = 1500
    t0 = time.monotonic()
    for i in range(n_sent):
        wheel.put(messages["wheel_state"](i, time.monotonic()))
        time.sleep(max(0.0, t0 + (i + 1) / 500 - time.monotonic()))
    publish_s = time.monotonic() - t0
    assert wait(lambda: svc.recorder.stats().dropped > 0, timeout=5)
    # health says so: the count in its detail and recorder:dropped in its rejects
    assert wait(
        lambda: any(h.rejected.get("recorder:dropped", 0) > 0 for h in healths), timeout=5
    )
    last = next(h for h in reversed(healths) if h.rejected.get("recorder:dropped", 0) > 0)
    n_dropped_in_detail = int(last.detail.split(" dropped")[0].rsplit(", ", 1)[-1])
    assert n_dropped_in_detail > 0
    thread.stop(timeout=30)
    s = svc.recorder.stats()
    assert s.received == s.written + s.dropped  # every sample taken is written or counted
    reader = RecordingReader(path)
    in_file = [decode(m.data).seq for m in reader.messages() if m.channel.topic.endswith("wheel/state")]
    assert reader.finalised and reader.damage is None
    assert 0 < len(in_file) < n_sent
    # (not "sent - in file == dropped": under heavy machine load the bus itself can
    # lose samples before they reach the recorder; bench_recorder.py reports those)
    assert in_file == sorted(in_file)
    assert int(reader.session_end["dropped"]) == s.dropped
    # the recorder kept taking samples off Zenoh: a BLOCK publisher never waited. Had it
    # waited on this disk, publishing would have taken the disk's time for what was sent
    # (0.2 s a write of BUFFER_BYTES); a busy host slows the 3 s schedule, never to half that
    per_write = max(1, SlowDisk.BUFFER_BYTES // len(encode(messages["wheel_state"](0, 0.0))))
    blocked_s = n_sent / per_write * 0.2
    assert publish_s < 0.5 * blocked_s, (publish_s, blocked_s)


def test_offer_drops_when_the_disk_is_behind(tmp_path, messages):
    """Without a bus: a slow disk and a small backlog limit; received = written + dropped."""
    from lbg_net.bus.messages import encode

    rec = Recorder(
        tmp_path / "b.mcap",
        {},
        options=WriterOptions(flush_period_s=0.05, compression="none"),
        max_backlog_bytes=2048,
        open_sink=SlowDisk,
    )
    for i in range(3000):
        rec.offer("lbg/rig1/wheel/state", encode(messages["wheel_state"](i, 1.0 + i * 1e-3)))
        if i % 100 == 0:
            time.sleep(0.05)
    rec.stop(timeout_s=30)
    s = rec.stats()
    assert s.dropped > 0 and s.received == 3000 == s.written + s.dropped
    assert rec.rejects.snapshot()["recorder:dropped"] == s.dropped
    seqs = [decode(m.data).seq for m in RecordingReader(tmp_path / "b.mcap").messages()]
    assert len(seqs) == s.written and seqs == sorted(seqs)


def test_file_reads_back_through_the_mcap_summary(tmp_path, messages):
    """mcap's own indexed reader (summary, chunk and message indexes) sees the same
    messages, statistics and metadata as a linear read."""
    from mcap.reader import make_reader

    from lbg_net.bus.messages import encode

    path = tmp_path / "i.mcap"
    rec = Recorder(path, {"operator": "x"}, options=WriterOptions(chunk_size=4096))
    for i in range(400):
        rec.offer("lbg/rig1/wheel/state", encode(messages["wheel_state"](i, 5.0 + i * 1e-3)))
        if i % 10 == 0:
            rec.offer("lbg/rig1/teleop/drive", encode(messages["drive"](i, 5.0 + i * 1e-3)))
        if i % 100 == 0:
            rec.offer("lbg/rig1/junk", b"\xc1")
            time.sleep(0.02)
    rec.stop()
    with path.open("rb") as f:
        r = make_reader(f)
        summary = r.get_summary()
        by_topic = {c.id: c.topic for c in summary.channels.values()}
        counts = {by_topic[c]: n for c, n in summary.statistics.channel_message_counts.items()}
        assert counts == {
            "lbg/rig1/wheel/state": 400,
            "lbg/rig1/teleop/drive": 40,
            "@rejected/lbg/rig1/junk": 4,
        }
        assert len(summary.chunk_indexes) > 3  # 4 KiB chunks
        wheel = [m for _, _, m in r.iter_messages(topics=["lbg/rig1/wheel/state"])]
        assert [m.sequence for m in wheel] == list(range(400))
        # offered samples carry no HLC timestamp: publish time = log time
        assert [m.publish_time for m in wheel] == [m.log_time for m in wheel]
        assert {m.name for m in r.iter_metadata()} == {"lbg.session", "lbg.session_end"}
    linear = [m.sequence for m in RecordingReader(path).messages() if "wheel" in m.channel.topic]
    assert linear == list(range(400))


def test_header_fast_path_keeps_bytes_and_rejects_other_headers(tmp_path, messages):
    """After one valid message on a key, payloads with its header are filed under its
    channel by their header alone (bytes kept exactly; decode validates later);
    anything else is parsed in full and rejected if it is not a message."""
    from lbg_net.errors import DecodeError
    from lbg_net.bus.messages import encode

    path = tmp_path / "f.mcap"
    rec = Recorder(path, {})
    good = encode(messages["wheel_state"](1, 2.0))
    torn = good[:-3]  # right header, body cut short
    rec.offer("lbg/rig1/wheel/state", good)
    rec.offer("lbg/rig1/wheel/state", torn)
    rec.offer("lbg/rig1/wheel/state", b"\x93\xa3abc\x01\x02")  # another header: parsed, rejected
    rec.offer("lbg/rig1/wheel/state", encode(messages["drive"](7, 3.0)))  # another type, same key
    rec.stop()
    got = [(m.channel.topic, m.data) for m in RecordingReader(path).messages()]
    assert got[:2] == [("lbg/rig1/wheel/state", good), ("lbg/rig1/wheel/state", torn)]
    assert got[2] == ("@rejected/lbg/rig1/wheel/state", b"\x93\xa3abc\x01\x02")
    drive_ch = next(
        c for c in RecordingReader(path).scan().channels.values() if c.schema and "Drive" in c.schema.name
    )
    assert drive_ch.topic == "lbg/rig1/wheel/state" and drive_ch.count == 1
    with pytest.raises(DecodeError):
        decode(torn)
    assert rec.stats().rejected == 1


def test_log_times_follow_same_host_stamps_within_the_poll_window(
    tmp_path, loopback, run_service, wait, messages, reliable
):
    """The recorder takes messages off Zenoh every poll period (here a coarse 20 ms),
    yet a message stamped on this host gets its stamp as log time (it arrived
    within the transport latency of it); one stamped on another clock gets a log
    time inside the poll window it arrived in."""
    path = tmp_path / "t.mcap"
    svc, thread = _start_recorder(loopback, run_service, wait, path, poll_period_s=0.02)
    pub_bus = loopback.bus()
    _until_recorded(pub_bus, svc, wait)
    wheel, drv = reliable(pub_bus, WHEEL_STATE), reliable(pub_bus, DRIVE)
    epoch_ns = time.time_ns() - time.monotonic_ns()
    put_ns, stamps = [], []
    for i in range(100):  # 200 Hz: several messages per poll
        t = time.monotonic()
        wheel.put(messages["wheel_state"](i, t))
        stamps.append(t)
        if i % 10 == 0:
            put_ns.append(time.monotonic_ns())
            drv.put(messages["drive"](i, 1.0 + i))  # a stamp from another clock
        time.sleep(0.005)
    assert wait(lambda: svc.recorder.stats().written >= 110 + 1, timeout=30)
    written_ns = epoch_ns + time.monotonic_ns()  # everything was logged before this
    thread.stop()
    recs = list(RecordingReader(path).messages())
    wheel_log = [m.log_time_ns for m in recs if m.channel.topic == "lbg/rig1/wheel/state"]
    assert len(wheel_log) == 100
    # same-host stamps: the spacing is the senders', not bunched by the 20 ms polls. A
    # message a loaded host delivers after its poll window closed is clamped to the next
    # window (its log time is later), so not every pair keeps its spacing; a recorder that
    # logged poll times would keep none (5 ms apart, polled every 20 ms)
    exact = [abs((b - a) * 1e-9 - (t2 - t1)) < 1e-4
             for (a, b), (t1, t2) in zip(pairwise(wheel_log), pairwise(stamps))]
    assert sum(exact) >= 10, sum(exact)
    # another clock's stamps: logged in the poll window it arrived in, i.e. after its put
    # (the lower bound allows the wall clock to be slewed (NTP) between the recorder's and
    # this test's sampling of the wall-minus-monotonic offset: 4 ms was seen in CI-like
    # runs) and before the recorder had written it; never the sender's own 1 s + i stamp
    drive_log = [m.log_time_ns for m in recs if m.channel.topic == "lbg/rig1/teleop/drive"]
    assert len(drive_log) == len(put_ns)
    late = [(lg - (epoch_ns + p)) * 1e-9 for lg, p in zip(drive_log, put_ns)]
    assert all(-0.01 < d for d in late), late
    assert all(lg <= written_ns + 10_000_000 for lg in drive_log), (late, written_ns)
    assert [m.log_time_ns for m in recs] == sorted(m.log_time_ns for m in recs)
