"""Every message type of the catalog (``lbg_net.bus.messages.REGISTRY``, enumerated: a type
added later is in these tests without editing them) through every export format: valid
messages of each type written into a real MCAP file by the project's writer, exported as
ros2, json, csv and parquet, and read back with the reference readers (mcap-ros2-support
and rosbags for ROS 2, mcap + jsonschema for JSON, the csv module, pyarrow), each value
equal to the original. Every current type must have a ROS 2 mapping of its own; a type
without one (a synthetic new type) goes through the documented generic fallback
(``lbg_msgs/msg/LbgMessage``, docs/recording.md) in every format, with no traceback."""

from __future__ import annotations

import math

import pytest

from lbg_net.bus import messages as m
from lbg_net.bus.wire import field_specs
from lbg_net.record import ros2_types
from lbg_net.testing import BASE_NS, catalog, catalog_samples, synthetic_message_type, write_recording

from .export_checks import (check_csv, check_json, check_parquet, check_ros2, export_all, mcap_ros2_decode,
                            rosbags_decode)

CATALOG = catalog()
by_name = pytest.mark.parametrize("cls", CATALOG, ids=lambda c: c.__name__)


def key_of(cls: type[m.Message]) -> str:
    return f"lbg/rig1/catalog/{cls.__name__}"


@pytest.fixture(scope="module")
def exported(tmp_path_factory):
    """(what was written, format -> (output, report)) of one recording of the whole catalog."""
    folder = tmp_path_factory.mktemp("catalog")
    written = write_recording(folder / "catalog.mcap", {key_of(c): catalog_samples(c) for c in CATALOG})
    return written, export_all(folder / "catalog.mcap", folder)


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
