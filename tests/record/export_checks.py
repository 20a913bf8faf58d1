"""Checks of an export against what was recorded, shared by the export tests of a recorded
session, of the whole catalog and of every shipped setup: what an lbg message's ROS 2
export must hold, written out field by field (not through the mapping code); a rosbags
typestore built only from an exported file's own schemas; and, per format, the export
read back with the reference reader (mcap-ros2-support, rosbags, mcap + jsonschema, csv,
pyarrow) and compared with the recording: the same keys, one record per message, equal
values and times. ``written`` is key -> [(message, log ns, publish ns)] in file order."""

from __future__ import annotations

import csv
import json
import math
from pathlib import Path

from mcap.reader import make_reader

from lbg_net.bus import messages as m
from lbg_net.bus.wire import field_specs, json_fields, object_schema
from lbg_net.record import ros2_types
from lbg_net.record.export import FORMATS, export, table_name


def _stamp(h, ns):
    assert (h.stamp.sec, h.stamp.nanosec) == divmod(ns, 10**9)


def check_ros(msg: m.Message, main, extras, ns: int) -> None:
    """The ROS 2 message(s) of ``msg``, written out field by field (not through the mapping code)."""
    if hasattr(main, "fields_json"):  # the generic fallback: lbg_msgs/msg/LbgMessage
        _stamp(main.header, ns)
        assert extras is None
        assert (main.schema, main.version, main.seq, main.stamp_s) == (msg.SCHEMA, msg.VERSION, msg.seq, msg.stamp_s)
        assert json.loads(main.fields_json) == json_fields(msg)
    elif isinstance(msg, m.WheelPedalState):
        _stamp(main.header, ns)
        assert list(main.name) == ["steer", "pedal"]
        assert list(main.position) == [msg.steer_rad, msg.pedal_rad]
        assert list(main.velocity) == [msg.steer_rate_rad_s, msg.pedal_rate_rad_s]
        assert list(main.effort) == [msg.steer_torque_nm, msg.pedal_torque_nm]
        assert (extras.seq, extras.stamp_s, extras.fault, extras.steer_tank_j, extras.pedal_tank_j) == (
            msg.seq, msg.stamp_s, msg.fault, msg.steer_tank_j, msg.pedal_tank_j)
    elif isinstance(msg, m.StylusState):
        assert list(main.name) == ["x", "y", "z"][: len(msg.position_m)] and main.header.frame_id == "phantom"
        assert list(main.position) == list(msg.position_m) and list(main.velocity) == list(msg.velocity_m_s)
        assert list(main.effort) == list(msg.force_n)
        assert (extras.seq, extras.stamp_s, extras.buttons, extras.fault, extras.tank_j) == (
            msg.seq, msg.stamp_s, msg.buttons, msg.fault, msg.tank_j)
    elif isinstance(msg, m.RobotState):
        _stamp(main.header, ns)
        assert (main.header.frame_id, main.child_frame_id) == ("odom", "base_link")
        p, q = main.pose.pose.position, main.pose.pose.orientation
        assert (p.x, p.y, p.z) == (msg.x_m, msg.y_m, 0.0)
        assert math.isclose(2 * math.atan2(q.z, q.w), math.remainder(msg.heading_rad, 2 * math.pi), abs_tol=1e-12) \
            or math.isclose(abs(2 * math.atan2(q.z, q.w) - math.remainder(msg.heading_rad, 2 * math.pi)), 2 * math.pi)
        assert (q.x, q.y) == (0.0, 0.0) and math.isclose(q.z ** 2 + q.w ** 2, 1.0)
        tw = main.twist.twist
        assert (tw.linear.x, tw.linear.y, tw.angular.z) == (msg.linear_m_s, 0.0, msg.angular_rad_s)
        assert (extras.seq, extras.stamp_s, extras.heading_rad, extras.wheel_left_rad_s, extras.wheel_right_rad_s,
                extras.collision, extras.collisions, extras.finished, extras.stop_reason) == (
            msg.seq, msg.stamp_s, msg.heading_rad, msg.wheel_left_rad_s, msg.wheel_right_rad_s, msg.collision,
            msg.collisions, msg.finished, msg.stop_reason)
    elif isinstance(msg, m.UltrasonicReading):
        assert main.radiation_type == 0 and main.header.frame_id == "ultrasonic"
        f32 = lambda x: float(__import__("numpy").float32(x))  # noqa: E731 - Range is float32
        assert main.max_range == f32(msg.range_m)
        assert main.range == (f32(msg.distance_m) if msg.valid else math.inf)
        assert (extras.seq, extras.stamp_s, extras.distance_m, extras.angle_rad, extras.valid) == (
            msg.seq, msg.stamp_s, msg.distance_m, msg.angle_rad, msg.valid)
    elif isinstance(msg, m.DriveCommand):
        assert (main.linear.x, main.linear.y, main.linear.z) == (msg.linear_m_s, 0.0, 0.0)
        assert (main.angular.x, main.angular.y, main.angular.z) == (0.0, 0.0, msg.angular_rad_s)
        _stamp(extras.header, ns)
        assert (extras.seq, extras.stamp_s) == (msg.seq, msg.stamp_s)
    elif isinstance(msg, m.StylusImpedanceCommand):
        _stamp(main.header, ns)
        assert [c for pt in main.path for c in (pt.x, pt.y, pt.z)] == list(msg.path_m)
        assert (main.seq, main.stamp_s, main.stiffness, main.damping, main.force_limit, main.valid_until_s) == (
            msg.seq, msg.stamp_s, msg.stiffness, msg.damping, msg.force_limit, msg.valid_until_s)
    elif isinstance(msg, m.Health):
        assert dict(zip(main.rejected_keys, [int(n) for n in main.rejected_counts])) == msg.rejected
        for name in ("seq", "stamp_s", "service", "state", "rate_hz", "cycles", "late_cycles", "max_late_s",
                     "p99_late_s", "detail"):
            assert getattr(main, name) == getattr(msg, name), name
    else:  # ImpedanceCommand, Similarity, Setpoints and ros2_types.MIRRORED: the same fields by name
        _stamp(main.header, ns)
        for name, value in msg.__dict__.items():
            got = getattr(main, name)
            assert (list(got) if isinstance(value, tuple) else got) == (list(value) if isinstance(value, tuple)
                                                                        else value), name


def rosbags_store_from_file(path: Path):
    """An empty rosbags typestore given only the definitions the exported file carries."""
    from rosbags.typesys import Stores, get_types_from_msg, get_typestore

    store = get_typestore(Stores.EMPTY)
    with path.open("rb") as f:
        for schema in make_reader(f).get_summary().schemas.values():
            types = {}
            name, text = schema.name, schema.data.decode()
            for part in text.split("=" * 80 + "\n"):
                if part.startswith("MSG: "):
                    head, _, body = part.partition("\n")
                    name = head[5:].strip()
                    name = name if "/msg/" in name else name.replace("/", "/msg/")
                    text_ = body
                else:
                    text_ = part
                types.update(get_types_from_msg(text_, name))
                name = None
            store.register(types)
    return store


def ros2_messages(path: Path, decode) -> dict[str, dict[str, list]]:
    """key -> suffix ('' or '/extras') -> [(decoded, schema name, log ns, publish ns, sequence)]."""
    out: dict[str, dict[str, list]] = {}
    with path.open("rb") as f:
        reader = make_reader(f)
        assert reader.get_header().profile == "ros2"
        for schema, channel, message in reader.iter_messages(log_time_order=False):
            assert channel.message_encoding == "cdr" and schema.encoding == "ros2msg"
            key, suffix = channel.topic[1:], ""
            if key.endswith(ros2_types.EXTRAS):
                key, suffix = key[: -len(ros2_types.EXTRAS)], ros2_types.EXTRAS
            out.setdefault(key, {}).setdefault(suffix, []).append(
                (decode(schema, message), schema.name, message.log_time, message.publish_time, message.sequence))
    return out


def mcap_ros2_decode():
    from mcap_ros2.decoder import DecoderFactory

    factory = DecoderFactory()
    return lambda schema, message: factory.decoder_for("cdr", schema)(message.data)


def rosbags_decode(path: Path):
    store = rosbags_store_from_file(path)
    return lambda schema, message: store.deserialize_cdr(message.data, schema.name)


def check_ros2(path: Path, written, decode, keys) -> None:
    got = ros2_messages(path, decode)
    assert set(got) == set(written)  # every channel of the recording, and nothing else
    for key in keys:
        msgs = written[key]
        cls = type(msgs[0][0])
        names = [c.typename for c in ros2_types.channels(cls)]
        suffixes = [c.suffix for c in ros2_types.channels(cls)]
        assert sorted(got[key]) == sorted(suffixes)
        for suffix, typename in zip(suffixes, names):
            assert len(got[key][suffix]) == len(msgs), (key, suffix)  # one record per message
            assert {s for _, s, _, _, _ in got[key][suffix]} == {typename}
        for i, (msg, log_ns, pub_ns) in enumerate(msgs):
            main = got[key][""][i]
            extras = got[key][ros2_types.EXTRAS][i] if ros2_types.EXTRAS in got[key] else None
            for rec in (main, extras) if extras else (main,):
                assert rec[2:] == (log_ns, pub_ns, msg.seq)
            check_ros(msg, main[0], extras[0] if extras else None, pub_ns)


def json_rows(path: Path) -> dict[str, list[tuple[dict, dict, int, int]]]:
    """key -> [(body, JSON Schema, log ns, publish ns)] of a json export."""
    out: dict[str, list] = {}
    with path.open("rb") as f:
        for schema, channel, message in make_reader(f).iter_messages(log_time_order=False):
            assert schema.encoding == "jsonschema" and channel.message_encoding == "json"
            out.setdefault(channel.topic, []).append((json.loads(message.data), json.loads(schema.data),
                                                      message.log_time, message.publish_time))
    return out


def check_json(path: Path, written, keys) -> None:
    import jsonschema

    rows = json_rows(path)
    assert set(rows) == set(written)
    for key in keys:
        msgs = written[key]
        assert len(rows[key]) == len(msgs)
        spec = rows[key][0][1]
        assert spec == object_schema(type(msgs[0][0]))
        validator = jsonschema.validators.validator_for(spec)(spec)
        for (body, spec_, log_ns, pub_ns), (msg, want_log, want_pub) in zip(rows[key], msgs):
            assert spec_ == spec and type(msg) is type(msgs[0][0])  # one channel, one type
            validator.validate(body)
            assert body == json_fields(msg)  # field by field; non-finite floats are null
            assert (log_ns, pub_ns) == (want_log, want_pub)


def plain(v):
    """A field value as a reader of a table gives it back: tuples as lists."""
    return list(v) if type(v) is tuple else v


def csv_value(tp, cell: str):
    if tp is float:
        return float(cell)
    if tp is int:
        return int(cell)
    if tp is bool:
        assert cell in ("True", "False")
        return cell == "True"
    if tp is str:
        return cell
    return json.loads(cell)  # tuples and maps are JSON cells (-inf as -Infinity)


def check_table_columns(cls, columns) -> None:
    assert list(columns) == ["log_time_ns", "publish_time_ns", *(s.name for s in field_specs(cls))]


def check_csv(folder: Path, written, keys) -> None:
    assert {p.stem for p in folder.glob("*.csv")} == {table_name(k) for k in written}
    for key in keys:
        msgs = written[key]
        cls = type(msgs[0][0])
        with (folder / f"{table_name(key)}.csv").open(newline="") as f:
            reader = csv.DictReader(f)
            rows = list(reader)
        check_table_columns(cls, reader.fieldnames)
        assert len(rows) == len(msgs)
        for row, (msg, log_ns, pub_ns) in zip(rows, msgs):
            assert (int(row["log_time_ns"]), int(row["publish_time_ns"])) == (log_ns, pub_ns)
            for s in field_specs(cls):
                assert csv_value(s.type, row[s.name]) == plain(getattr(msg, s.name)), s.name


def check_parquet(folder: Path, written, keys) -> None:
    import pyarrow.parquet as pq

    assert {p.stem for p in folder.glob("*.parquet")} == {table_name(k) for k in written}
    for key in keys:
        msgs = written[key]
        cls = type(msgs[0][0])
        table = pq.read_table(folder / f"{table_name(key)}.parquet")
        meta = table.schema.metadata
        assert (meta[b"lbg.schema"], meta[b"lbg.version"]) == (cls.SCHEMA.encode(), str(cls.VERSION).encode())
        check_table_columns(cls, table.column_names)
        rows = table.to_pylist()
        assert len(rows) == len(msgs)
        for row, (msg, log_ns, pub_ns) in zip(rows, msgs):
            assert (row["log_time_ns"], row["publish_time_ns"]) == (log_ns, pub_ns)
            for s in field_specs(cls):
                value = row[s.name]
                if s.type == dict[str, int]:  # a parquet map reads back as (key, value) pairs
                    value = dict(value)
                assert value == plain(getattr(msg, s.name)), s.name


def export_all(source: Path, folder: Path) -> dict[str, tuple[Path, object]]:
    """format -> (output, report) for every format."""
    out = {}
    for fmt in FORMATS:
        target = folder / (f"out.{fmt}.mcap" if fmt in ("ros2", "json") else f"out_{fmt}")
        out[fmt] = (target, export(source, target, fmt))
    return out
