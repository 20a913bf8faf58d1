"""Exports of a real recorded session (every message type published through the bus,
recorded by the recorder over loopback zenoh), decoded by other tools: the ROS 2 MCAP
by mcap-ros2-support and by rosbags (its types built from the file's own schemas),
the JSON MCAP validated with jsonschema, csv and parquet tables; each field equal to
what lbg_net's own reader decodes. Plus damaged files, ordering by publish time, the
decoder factory for the native channels and the CDR packer against rosbags' typestore."""

from __future__ import annotations

import json
import math
import time
from pathlib import Path

import pytest
from mcap.reader import make_reader

from lbg_net.bus import messages as m
from lbg_net.bus.messages import decode
from lbg_net.record import ros2_types
from lbg_net.record.export import ExportError, export
from lbg_net.record.reader import RecordingReader
from lbg_net.record.recorder import Recorder
from lbg_net.record.writer import WriterOptions
from lbg_net.testing import LoopbackHub, wait_for

from .export_checks import check_ros, rosbags_store_from_file

N_PER_TOPIC = 60


def _samples(i: int, t: float) -> list[tuple[m.Topic, m.Message]]:
    """One message of every type at step ``i``, values varying with ``i`` (edge cases included)."""
    health = m.health_topic("wheel")
    return [
        (m.WHEEL_STATE, m.WheelPedalState(seq=i, stamp_s=t, steer_rad=0.01 * i, steer_rate_rad_s=-0.5 + 0.01 * i,
                                          pedal_rad=0.2, pedal_rate_rad_s=-0.1, steer_torque_nm=0.03 * (i % 7),
                                          pedal_torque_nm=-0.25, fault=i % 3)),
        (m.STYLUS_STATE, m.StylusState(seq=i, stamp_s=t, position_m=(0.01 * i, -0.02, 0.03),
                                       velocity_m_s=(0.1, 0.2 * (i % 5), -0.3), force_n=(0.5, 0.0, -0.2),
                                       buttons=i % 4, fault=0)),
        (m.IMPEDANCE_STEER, m.ImpedanceCommand(seq=i, stamp_s=t, axis="steer", stiffness=10.0 + i, damping=0.5,
                                               setpoint_rad=0.1, setpoint_rate_rad_s=-0.2, force_limit=2.0,
                                               valid_until_s=t + 0.1)),
        (m.IMPEDANCE_STYLUS, m.StylusImpedanceCommand(
            seq=i, stamp_s=t, stiffness=200.0, damping=2.0, force_limit=3.0, valid_until_s=t + 0.1,
            path_m=tuple(0.001 * (i + k) for k in range(3 * (i % 4))))),
        (m.DRIVE, m.DriveCommand(seq=i, stamp_s=t, linear_m_s=0.3, angular_rad_s=0.01 * i)),
        (m.ROBOT_STATE, m.RobotState(seq=i, stamp_s=t, x_m=0.1 * i, y_m=-0.05 * i, heading_rad=0.2 * i - 3.0,
                                     linear_m_s=0.3, angular_rad_s=0.1, wheel_left_rad_s=1.5, wheel_right_rad_s=1.7,
                                     collision=i % 10 == 0, collisions=i // 10, finished=i == N_PER_TOPIC - 1,
                                     stop_reason="deadman" if i % 9 == 0 else "")),
        (m.ULTRASONIC, m.UltrasonicReading(seq=i, stamp_s=t, distance_m=3.0 if i % 4 == 0 else 0.4 + 0.01 * i,
                                           angle_rad=0.1, range_m=3.0, valid=i % 4 != 0)),
        (m.SIMILARITY, m.Similarity(seq=i, stamp_s=t, models=("expert", "novice"),
                                    scores=(-1.5 * i, -math.inf if i % 5 == 0 else -2.0), stiffness=40.0, damping=1.0)),
        (m.SETPOINTS, m.Setpoints(seq=i, stamp_s=t, steer_rad=0.05, steer_rate_rad_s=0.01 * i, pedal_rad=0.3,
                                  pedal_rate_rad_s=0.0)),
        (health, m.Health(seq=i, stamp_s=t, service="wheel", state="running" if i % 2 else "fault",
                          rate_hz=500.0, cycles=500 * i, late_cycles=i, max_late_s=1e-3, p99_late_s=2e-4,
                          rejected={"lbg/rig1/x:range": i} if i % 3 else {}, detail="ok" if i % 2 else "")),
    ]


@pytest.fixture(scope="module")
def recording(tmp_path_factory) -> Path:
    """A real session: every message type published on a loopback bus, recorded."""
    path = tmp_path_factory.mktemp("export") / "session.mcap"
    lb = LoopbackHub()
    try:
        rec_bus, pub_bus = lb.bus(), lb.bus()
        # small chunks: a cut file keeps some of them
        recorder = Recorder(path, {"operator": "test"}, options=WriterOptions(chunk_size=4096))
        recorder.subscribe(rec_bus.session, ["lbg/**"])
        pubs = {t.key("rig1"): pub_bus.publisher(t) for t, _ in _samples(0, 0.0)}
        junk = pub_bus.session.declare_publisher("lbg/rig1/junk/x")
        # until the recorder hears this publisher
        assert wait_for(lambda: (junk.put(b"\xc1"), recorder.stats().received > 0)[1], timeout=10)
        for i in range(N_PER_TOPIC):
            for topic, msg in _samples(i, time.monotonic()):
                pubs[topic.key("rig1")].put(msg)
            time.sleep(0.004)
        # control topics DROP under congestion: wait until nothing more arrives
        counts = []
        assert wait_for(lambda: (counts.append(recorder.stats().written), counts[-10:] == [counts[-1]] * 10)[1],
                        timeout=10, period=0.05)
        recorder.stop()
    finally:
        lb.close()
    per_key = RecordingReader(path).scan().channels.values()
    # control topics may DROP on a loaded machine; every type must be there, edge cases included
    assert {c.topic for c in per_key if c.count >= N_PER_TOPIC // 3} >= set(pubs), [(c.topic, c.count) for c in per_key]
    return path


def _recorded(path: Path) -> dict[tuple[str, int], tuple[m.Message, int, int]]:
    """(key, seq) -> (lbg message, log ns, publish ns) as lbg_net's own reader decodes them."""
    out = {}
    for rec in RecordingReader(path).messages():
        if not rec.channel.rejected:
            msg = decode(rec.data)
            out[(rec.channel.topic, msg.seq)] = (msg, rec.log_time_ns, rec.publish_time_ns)
    return out


def _pairs(path: Path, decode_record):
    """(topic, seq) -> {suffix: decoded} over the exported ROS 2 file."""
    out: dict[tuple[str, int], dict[str, object]] = {}
    with path.open("rb") as f:
        reader = make_reader(f)
        summary = reader.get_summary()
        assert reader.get_header().profile == "ros2"
        for schema, channel, message in reader.iter_messages():
            assert channel.message_encoding == "cdr" and schema.encoding == "ros2msg"
            key = channel.topic[1:]
            suffix = ""
            if key.endswith("/extras"):
                key, suffix = key[: -len("/extras")], "/extras"
            out.setdefault((key, message.sequence), {})[suffix] = (decode_record(schema, message),
                                                                   message.publish_time, message.log_time)
    return out, summary


def _check_export(path: Path, recorded, decode_record) -> int:
    pairs, _ = _pairs(path, decode_record)
    assert set(pairs) == set(recorded)
    for key, (msg, log_ns, pub_ns) in recorded.items():
        got = pairs[key]
        for _, got_pub, got_log in got.values():
            assert (got_pub, got_log) == (pub_ns, log_ns)
        main = got[""][0]
        extras = got["/extras"][0] if "/extras" in got else None
        assert (extras is not None) == (len(ros2_types.channels(type(msg))) == 2)
        check_ros(msg, main, extras, pub_ns)
    return len(pairs)


def test_ros2_export_decodes_with_mcap_ros2_support(recording, tmp_path):
    from mcap_ros2.decoder import DecoderFactory

    out = tmp_path / "s.ros2.mcap"
    report = export(recording, out, "ros2")
    recorded = _recorded(recording)
    factory = DecoderFactory()
    n = _check_export(out, recorded, lambda s, msg: factory.decoder_for("cdr", s)(msg.data))
    assert n == len(recorded) == report.exported
    assert report.skipped == {"rejected by the recorder (not an lbg message)": report.read - report.exported}
    assert report.read - report.exported >= 1 and report.damage is None


def test_ros2_export_decodes_with_rosbags(recording, tmp_path):
    out = tmp_path / "s.ros2.mcap"
    export(recording, out, "ros2")
    store = rosbags_store_from_file(out)
    recorded = _recorded(recording)
    assert _check_export(out, recorded, lambda s, msg: store.deserialize_cdr(msg.data, s.name)) == len(recorded)


def test_cdr_packer_equals_rosbags_typestore(recording):
    """The direct CDR packer writes exactly the bytes rosbags' typestore serialises."""
    for msg, _, pub_ns in _recorded(recording).values():
        direct = ros2_types.cdr_encoder(type(msg))(msg, pub_ns)
        reference = ros2_types.typestore_encoder(type(msg))(msg, pub_ns)
        assert direct == reference, type(msg).__name__
    odd = m.StylusState(seq=1, stamp_s=1.0, position_m=(0.1, 0.2), velocity_m_s=(0.0,), force_n=(), buttons=0,
                        fault=0)
    assert ros2_types.cdr_encoder(m.StylusState)(odd, 5) == ros2_types.typestore_encoder(m.StylusState)(odd, 5)


def test_json_export_is_object_shaped_and_valid(recording, tmp_path):
    import jsonschema

    out = tmp_path / "s.json.mcap"
    export(recording, out, "json")
    recorded = _recorded(recording)
    seen = 0
    with out.open("rb") as f:
        for schema, channel, message in make_reader(f).iter_messages():
            spec = json.loads(schema.data)
            assert schema.encoding == "jsonschema" and channel.message_encoding == "json"
            assert spec["type"] == "object"
            body = json.loads(message.data)
            jsonschema.validate(body, spec)
            msg, log_ns, pub_ns = recorded[(channel.topic, body["seq"])]
            assert (message.log_time, message.publish_time) == (log_ns, pub_ns)
            for name, value in msg.__dict__.items():
                want = list(value) if isinstance(value, tuple) else value
                if isinstance(value, tuple) and value and isinstance(value[0], float):
                    want = [v if math.isfinite(v) else None for v in value]
                assert body[name] == want, name
            seen += 1
    assert seen == len(recorded)


def test_json_schema_rejects_what_the_bus_rejects():
    import jsonschema

    from lbg_net.bus.wire import object_schema

    spec = object_schema(m.WheelPedalState)
    good = {"seq": 1, "stamp_s": 1.0, "steer_rad": 0.1, "steer_rate_rad_s": 0.0, "pedal_rad": 0.0,
            "pedal_rate_rad_s": 0.0, "steer_torque_nm": 0.0, "pedal_torque_nm": 0.0, "fault": 0,
            "steer_tank_j": 0.5, "pedal_tank_j": -1.0}
    jsonschema.validate(good, spec)
    for bad in ({**good, "steer_rad": 11.0}, {**good, "seq": -1}, {k: v for k, v in good.items() if k != "fault"},
                {**good, "extra": 1}):
        with pytest.raises(jsonschema.ValidationError):
            jsonschema.validate(bad, spec)


def test_csv_and_parquet_tables(recording, tmp_path):
    import csv

    import pyarrow.parquet as pq

    recorded = _recorded(recording)
    export(recording, tmp_path / "csv", "csv")
    export(recording, tmp_path / "pq", "parquet")
    wheel = [v for (k, _), v in sorted(recorded.items()) if k == "lbg/rig1/wheel/state"]
    with (tmp_path / "csv" / "lbg.rig1.wheel.state.csv").open() as f:
        rows = list(csv.DictReader(f))
    assert [int(r["seq"]) for r in rows] == [msg.seq for msg, _, _ in wheel]
    assert [float(r["steer_rad"]) for r in rows] == [msg.steer_rad for msg, _, _ in wheel]
    assert [int(r["publish_time_ns"]) for r in rows] == [p for _, _, p in wheel]
    table = pq.read_table(tmp_path / "pq" / "lbg.rig1.phantom.state.parquet").to_pydict()
    stylus = [v for (k, _), v in sorted(recorded.items()) if k == "lbg/rig1/phantom/state"]
    assert table["position_m"] == [list(msg.position_m) for msg, _, _ in stylus]
    assert table["log_time_ns"] == [log for _, log, _ in stylus]
    health = pq.read_table(tmp_path / "pq" / "lbg.rig1.wheel.health.parquet").to_pydict()
    assert [dict(r) for r in health["rejected"]] == [msg.rejected for (k, _), (msg, _, _) in sorted(recorded.items())
                                                     if k == "lbg/rig1/wheel/health"]
    assert len(list((tmp_path / "csv").glob("*.csv"))) == 10  # every key but the rejected one


def test_damaged_recording_exports_the_readable_part(recording, tmp_path):
    data = recording.read_bytes()
    cut = tmp_path / "cut.mcap"
    cut.write_bytes(data[: int(len(data) * 0.6)])
    readable = [r for r in RecordingReader(cut).messages() if not r.channel.rejected]
    assert 0 < len(readable) < len(_recorded(recording))
    report = export(cut, tmp_path / "cut.ros2.mcap", "ros2")
    assert report.damage is not None and report.exported == len(readable)
    assert "exported the readable part" in report.describe() and f"{report.damage.offset} bytes" in report.describe()
    with (tmp_path / "cut.ros2.mcap").open("rb") as f:
        assert sum(1 for _ in make_reader(f).iter_messages()) == report.records


def test_export_orders_by_publish_time(tmp_path):
    """Two publishers whose messages arrived out of publish order (file order): --order
    publish writes them as they were sent."""
    from lbg_net.record.schema import envelope
    from lbg_net.record.writer import McapLog

    path = tmp_path / "two.mcap"
    log = McapLog(path, WriterOptions(), {})
    base = 1_800_000_000 * 10**9
    arrivals = []  # (key, seq, publish ns) in arrival order: b's messages arrive 3 ms late
    for i in range(50):
        arrivals.append(("lbg/rig1/a/drive", i, base + i * 2_000_000))
    for i in range(50):
        arrivals.append(("lbg/rig1/b/drive", i, base + i * 2_000_000 + 1_000_000))
    arrivals.sort(key=lambda a: a[2] + (3_000_000 if a[0].startswith("lbg/rig1/b") else 0))
    for n, (key, seq, pub) in enumerate(arrivals):
        payload = m.encode(m.DriveCommand(seq=seq, stamp_s=1.0, linear_m_s=0.0, angular_rad_s=0.0))
        log.write(key, payload, base + 10_000_000 + n * 1000, envelope(payload), pub)
    log.finish({})
    for order, expect_sorted in (("log", False), ("publish", True)):
        export(path, tmp_path / f"{order}.json.mcap", "json", order=order)
        with (tmp_path / f"{order}.json.mcap").open("rb") as f:
            pubs = [msg.publish_time for _, _, msg in make_reader(f).iter_messages(log_time_order=False)]
        assert len(pubs) == 100 and (pubs == sorted(pubs)) is expect_sorted


def test_native_channels_decode_with_mcap_and_the_decoder_factory(recording):
    from mcap.exceptions import DecoderNotFoundError

    from lbg_net.record.mcap_decoder import DecoderFactory

    recorded = _recorded(recording)
    with recording.open("rb") as f:
        with pytest.raises(DecoderNotFoundError, match="msgpack"):  # why the factory exists
            next(iter(make_reader(f).iter_decoded_messages(topics=["lbg/rig1/wheel/state"])))
    with recording.open("rb") as f:
        everything = [(ch.topic, d) for _, ch, _, d in
                      make_reader(f, decoder_factories=[DecoderFactory()]).iter_decoded_messages()]
    rejected = [d for topic, d in everything if topic.startswith("@rejected/")]
    decoded = [(topic, d) for topic, d in everything if not topic.startswith("@rejected/")]
    assert rejected and all(d == b"\xc1" for d in rejected)  # the junk publisher's bytes, as sent
    assert len(decoded) == len(recorded)
    assert all(recorded[(topic, d.seq)][0] == d for topic, d in decoded)


def test_decoder_factory_reads_another_version_as_a_dict(tmp_path):
    from mcap.records import Schema

    from lbg_net.record.mcap_decoder import DecoderFactory
    from lbg_net.record.schema import schema_bytes

    spec = json.loads(schema_bytes(m.DriveCommand))
    spec["version"] = 2
    schema = Schema(id=1, name="lbg.DriveCommand", encoding="jsonschema", data=json.dumps(spec).encode())
    import msgpack

    dec = DecoderFactory().decoder_for("msgpack", schema)
    assert dec(msgpack.packb(["lbg.DriveCommand", 2, 3, 1.5, 0.2, 0.1])) == {
        "schema": "lbg.DriveCommand", "version": 2, "seq": 3, "stamp_s": 1.5, "linear_m_s": 0.2, "angular_rad_s": 0.1}
    assert DecoderFactory().decoder_for("cdr", schema) is None


def test_bad_input_names_what(recording, tmp_path):
    from lbg_net.record.reader import RecordingError

    with pytest.raises(RecordingError, match="file not found"):
        export(tmp_path / "missing.mcap", tmp_path / "x.mcap", "json")
    with pytest.raises(ExportError, match="unknown format 'xml'"):
        export(recording, tmp_path / "x", "xml")
    (tmp_path / "taken.mcap").write_bytes(b"")
    with pytest.raises(ExportError, match="exists"):
        export(recording, tmp_path / "taken.mcap", "json")
    with pytest.raises(ExportError, match="recording itself"):
        export(recording, recording, "json", overwrite=True)


def test_ros2_export_opens_with_rosbags_anyreader(recording, tmp_path):
    """rosbags' own reader opens the exported file (types from the file's definitions) and
    deserialises every message; each lbg_msgs/extras message carries its recorded seq and stamp."""
    from rosbags.highlevel import AnyReader

    out = tmp_path / "s.ros2.mcap"
    report = export(recording, out, "ros2")
    recorded = _recorded(recording)
    seen = 0
    with AnyReader([out]) as reader:
        assert reader.message_count == report.records
        for conn, log_ns, raw in reader.messages():
            msg = reader.deserialize(raw, conn.msgtype)
            seen += 1
            if hasattr(msg, "seq"):  # lbg_msgs types and the extras
                key = conn.topic[1:].removesuffix("/extras")
                original, rec_log, pub = recorded[(key, msg.seq)]
                assert (msg.stamp_s, log_ns) == (original.stamp_s, rec_log)
                assert (msg.header.stamp.sec, msg.header.stamp.nanosec) == divmod(pub, 10**9)
    assert seen == report.records
