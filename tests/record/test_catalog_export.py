"""Every message type of the catalog (``lbg_net.bus.messages.REGISTRY``, enumerated: a type
added later is in these tests without editing them) through every export format: valid
messages of each type written into a real MCAP file by the project's writer, exported as
ros2, json, csv and parquet, and read back with the reference readers (mcap-ros2-support
and rosbags for ROS 2, mcap + jsonschema for JSON, the csv module, pyarrow), each value
equal to the original. Every current type must have a ROS 2 mapping of its own; a type
without one (a synthetic new type) goes through the documented generic fallback
(``lbg_msgs/msg/LbgMessage``, docs/recording.md) in every format, with no traceback."""

from __future__ import annotations

import csv
import json
import math
from pathlib import Path

import pytest
from mcap.reader import make_reader

from lbg_net.bus import messages as m
from lbg_net.bus.wire import field_specs, json_fields, object_schema
from lbg_net.record import ros2_types
from lbg_net.record.export import FORMATS, export, table_name
from lbg_net.testing import BASE_NS, catalog, catalog_samples, synthetic_message_type, write_recording

from .ros2_expect import check_ros, rosbags_store_from_file

CATALOG = catalog()
by_name = pytest.mark.parametrize("cls", CATALOG, ids=lambda c: c.__name__)


def key_of(cls: type[m.Message]) -> str:
    return f"lbg/rig1/catalog/{cls.__name__}"


def export_all(source: Path, folder: Path) -> dict[str, tuple[Path, object]]:
    """format -> (output, report) for every format."""
    out = {}
    for fmt in FORMATS:
        target = folder / (f"out.{fmt}.mcap" if fmt in ("ros2", "json") else f"out_{fmt}")
        out[fmt] = (target, export(source, target, fmt))
    return out


@pytest.fixture(scope="module")
def exported(tmp_path_factory):
    """(what was written, format -> (output, report)) of one recording of the whole catalog."""
    folder = tmp_path_factory.mktemp("catalog")
    written = write_recording(folder / "catalog.mcap", {key_of(c): catalog_samples(c) for c in CATALOG})
    return written, export_all(folder / "catalog.mcap", folder)


# --------------------------------------------------------------------------- readers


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
        for (body, spec, log_ns, pub_ns), (msg, want_log, want_pub) in zip(rows[key], msgs):
            jsonschema.validate(body, spec)
            assert spec == object_schema(type(msg))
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


# --------------------------------------------------------------------------- every type of the catalog


def test_the_catalog_is_enumerated():
    """The types these tests run over are the registry's, which is what the bus decodes."""
    assert {c.SCHEMA for c in CATALOG} == set(m.REGISTRY) and len(CATALOG) >= 15
    assert m.EstopState in CATALOG


@by_name
def test_every_type_has_a_ros2_mapping_of_its_own(cls):
    """No current type relies on the generic fallback; the shipped lbg_msgs definition of a
    type mirrored field for field has exactly its fields, in order."""
    assert ros2_types.has_mapping(cls), f"{cls.__name__}: no ROS 2 mapping (lbg_net/record/ros2_types.py)"
    assert all(c.typename != ros2_types.FALLBACK for c in ros2_types.channels(cls))
    if cls in ros2_types.MIRRORED:
        store = ros2_types.typestore()
        fields = [name for name, _ in store.fielddefs[ros2_types.channels(cls)[0].typename][1]]
        assert fields == ["header", *(s.name for s in field_specs(cls))]


@by_name
def test_ros2_export_decodes_with_mcap_ros2_support(cls, exported):
    written, out = exported
    check_ros2(out["ros2"][0], written, mcap_ros2_decode(), [key_of(cls)])


@by_name
def test_ros2_export_decodes_with_rosbags(cls, exported):
    """rosbags, given only the definitions the exported file carries."""
    written, out = exported
    path = out["ros2"][0]
    check_ros2(path, written, rosbags_decode(path), [key_of(cls)])


@by_name
def test_cdr_packer_equals_rosbags_typestore(cls):
    for msg in catalog_samples(cls, n=20, seed=1):
        assert ros2_types.cdr_encoder(cls)(msg, BASE_NS + 7) == ros2_types.typestore_encoder(cls)(msg, BASE_NS + 7)


@by_name
def test_json_export(cls, exported):
    written, out = exported
    check_json(out["json"][0], written, [key_of(cls)])


@by_name
def test_csv_export(cls, exported):
    written, out = exported
    check_csv(out["csv"][0], written, [key_of(cls)])


@by_name
def test_parquet_export(cls, exported):
    written, out = exported
    check_parquet(out["parquet"][0], written, [key_of(cls)])


def test_every_message_is_exported_in_every_format(exported):
    written, out = exported
    total = sum(len(v) for v in written.values())
    for fmt, (_, report) in out.items():
        assert (report.read, report.exported, dict(report.skipped)) == (total, total, {}), fmt
        assert report.fallback == {}, fmt


# --------------------------------------------------------------------------- a type added later


def test_a_type_without_a_mapping_is_exported_through_the_generic_fallback(tmp_path):
    """A new type (every kind of field, non-finite floats included) recorded beside a known
    one: ros2 writes it as lbg_msgs/msg/LbgMessage (both reference readers decode it, its
    fields JSON equal to the original's), json/csv/parquet as any other type; the report
    says which types took the fallback."""
    with synthetic_message_type() as new:
        assert not ros2_types.has_mapping(new)
        samples = catalog_samples(new, n=5)
        samples[1] = new(**{**samples[1].__dict__, "values": (1.5, -math.inf, math.inf), "tallies": {}})
        written = write_recording(tmp_path / "new.mcap", {key_of(new): samples,
                                                          key_of(m.EstopState): catalog_samples(m.EstopState)})
        out = export_all(tmp_path / "new.mcap", tmp_path)
        keys = list(written)
        ros2 = out["ros2"][0]
        check_ros2(ros2, written, mcap_ros2_decode(), keys)
        check_ros2(ros2, written, rosbags_decode(ros2), keys)
        check_json(out["json"][0], written, keys)
        check_csv(out["csv"][0], written, keys)
        check_parquet(out["parquet"][0], written, keys)
        report = out["ros2"][1]
        assert report.exported == report.read == 5 + 6 and report.fallback == {new.SCHEMA: 5}
        assert f"5 messages of {new.SCHEMA} exported as {ros2_types.FALLBACK}" in report.describe()
        assert all(r.fallback == {} for fmt, (_, r) in out.items() if fmt != "ros2")
