"""docs/wire.md is the bus contract: generated from the messages and the catalog, every
field with a unit, each publisher's zenoh Encoding and HLC timestamp on its samples, the
@schema queryable, and a subscriber that knows only zenoh-python, msgpack and the doc's
tables decodes every topic of a running setup."""

from __future__ import annotations

import json
import math
import re
import subprocess
import sys
import time
from pathlib import Path

import msgpack
import pytest
import zenoh
from hypothesis import given, settings
from hypothesis import strategies as st

from lbg_net.bus import messages as m
from lbg_net.bus.config import SessionConfig
from lbg_net.bus.transport import Bus, open_session
from lbg_net.bus.wire import encoding, field_specs, wire_schema
from lbg_net.errors import DecodeError
from lbg_net.testing import connector_config, listener_config, wait_for

ROOT = Path(__file__).resolve().parents[1]
DOC = ROOT / "docs" / "wire.md"


def test_doc_is_generated_from_the_code():
    generated = subprocess.run([sys.executable, "-m", "lbg_net.bus.wire"], capture_output=True, text=True,
                               check=True).stdout
    assert DOC.read_text() == generated, "regenerate: python -m lbg_net.bus.wire > docs/wire.md"


@pytest.mark.parametrize("cls", list(m.REGISTRY.values()), ids=lambda c: c.__name__)
def test_every_number_has_a_unit(cls):
    for spec in field_specs(cls):
        if spec.type in (float, tuple[float, ...]):
            assert spec.unit != "-", f"{cls.__name__}.{spec.name}: add its unit (name ending or wire._UNITS)"


floats = st.one_of(st.floats(allow_nan=True, allow_infinity=True), st.integers(-5, 5), st.text(max_size=1))


@settings(max_examples=300, deadline=None)
@given(position=st.lists(floats, max_size=5), scores=st.lists(floats, max_size=4))
def test_fast_list_check_agrees_with_the_checking_path(position, scores):
    """The compiled decoder's fast acceptance of float lists never accepts what the
    general path (:func:`decode` without a type) rejects, and gives the same values."""
    payloads = [
        msgpack.packb(["lbg.StylusState", 2, 1, 1.0, position, [0.0], [0.0], 0, 0, 0.0]),
        msgpack.packb(["lbg.Similarity", 1, 1, 1.0, ["a"] * len(scores), scores, 1.0, 1.0]),
    ]
    for payload, cls in zip(payloads, (m.StylusState, m.Similarity)):
        try:
            general = m.decode(payload)
        except DecodeError as exc:
            with pytest.raises(DecodeError) as fast:
                m.decoder_for(cls)(payload)
            assert fast.value.kind == exc.kind
            continue
        fast = m.decoder_for(cls)(payload)
        assert repr(fast) == repr(general)  # repr: NaN == NaN


def _raw_session(endpoint: str) -> zenoh.Session:
    conf = zenoh.Config()
    conf.insert_json5("mode", '"client"')
    conf.insert_json5("scouting/multicast/enabled", "false")
    conf.insert_json5("connect/endpoints", json.dumps([endpoint]))
    return zenoh.open(conf)


def test_publishers_set_encoding_and_hlc_and_answer_schemas():
    import jsonschema

    cfg, endpoint = listener_config()
    hub = open_session(cfg)
    bus = Bus(open_session(connector_config(endpoint)), "rig1")
    raw = _raw_session(endpoint)
    try:
        samples = []
        sub = raw.declare_subscriber("lbg/rig1/**", samples.append)
        pub = bus.publisher(m.WHEEL_STATE)
        bus.publisher(m.DRIVE)
        msg = m.WheelPedalState(seq=1, stamp_s=2.0, steer_rad=0.1, steer_rate_rad_s=0.0, pedal_rad=0.0,
                                pedal_rate_rad_s=0.0, steer_torque_nm=0.0, pedal_torque_nm=0.0, fault=0)
        assert wait_for(lambda: (pub.put(msg), bool(samples))[1], timeout=10)
        s = samples[0]
        assert str(s.encoding) == "application/msgpack;lbg.WheelPedalState" == encoding(m.WheelPedalState)
        hlc_ns = s.timestamp.get_time_as_ntp64().as_nanos()
        assert abs(hlc_ns - time.time_ns()) < 5e9  # wall clock, Unix epoch
        replies = {str(r.ok.key_expr): json.loads(r.ok.payload.to_string()) for r in raw.get("lbg/rig1/@schema/**")
                   if r.ok is not None}
        assert set(replies) == {"lbg/rig1/@schema/lbg.WheelPedalState", "lbg/rig1/@schema/lbg.DriveCommand"}
        schema = replies["lbg/rig1/@schema/lbg.WheelPedalState"]
        assert schema == wire_schema(m.WheelPedalState)
        jsonschema.validate(list(msgpack.unpackb(s.payload.to_bytes())), schema)
        with pytest.raises(jsonschema.ValidationError):
            jsonschema.validate(["lbg.WheelPedalState", 2, 1, 2.0, 99.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0, 0.5, 0.5], schema)
        one = [r.ok for r in raw.get("lbg/rig1/@schema/lbg.DriveCommand") if r.ok is not None]
        assert [str(r.key_expr) for r in one] == ["lbg/rig1/@schema/lbg.DriveCommand"]
        sub.undeclare()
    finally:
        raw.close()
        bus.close()
        hub.close()


# --------------------------------------------------------------------------- the doc's tables


def doc_tables(text: str):
    """(topics: key -> (schema, version, encoding), fields: schema -> [(name, type, range)]) from docs/wire.md."""
    topics = {}
    for key, schema, version, enc in re.findall(r"^\| `([^`]+)` \| `(lbg\.\w+)` \| (\d+) \| `([^`]+)` \|", text, re.M):
        topics[key] = (schema, int(version), enc)
    fields = {}
    for section in re.split(r"^### ", text, flags=re.M)[1:]:
        schema = re.match(r"`([^`]+)`", section).group(1)
        rows = []
        for line in section.splitlines():
            cells = [c.strip() for c in re.split(r"(?<!\\)\|", line)[1:-1]]  # a \| inside a cell is text
            if len(cells) == 5 and cells[0].isdigit() and cells[1].startswith("`"):
                rows.append((cells[1].strip("`"), cells[2], cells[4]))
        fields[schema] = rows
    return topics, fields


def check_value(value, typ: str, rng: str) -> None:
    """``value`` as the doc describes it: msgpack type, then the bounds of an ``[lo, hi]`` range."""
    number = (int, float)
    ok = {"float": lambda v: type(v) is float, "uint": lambda v: type(v) is int and v >= 0,
          "bool": lambda v: type(v) is bool, "str": lambda v: type(v) is str,
          "array of float": lambda v: type(v) is list and all(isinstance(x, number) for x in v),
          "array of str": lambda v: type(v) is list and all(type(x) is str for x in v),
          "map str -> uint": lambda v: type(v) is dict and all(type(n) is int and n >= 0 for n in v.values())}[typ]
    assert ok(value), (value, typ)
    bounds = re.match(r"\[(\S+), (\S+)\]", rng)
    if bounds:
        lo, hi = (float(b) for b in bounds.groups())
        for x in value if isinstance(value, list) else [value]:
            assert lo <= x <= hi or ("may be" in rng and not math.isfinite(x)), (x, rng)


@pytest.mark.slow
def test_zenoh_and_msgpack_alone_decode_every_topic_of_a_running_setup(tmp_path):
    """sim_teleop as shipped (every service a process, clients of the launcher's hub):
    each key its services publish, read with zenoh-python and msgpack only, matches the doc."""
    from lbg_net.bus import catalog
    from lbg_net.ops.demo import shipped_config
    from lbg_net.ops.launch import Launcher

    topics, fields = doc_tables(DOC.read_text())
    launcher = Launcher(shipped_config("sim_teleop.yaml"), on_line=lambda n, l: None)
    launcher.start()
    try:
        session = _raw_session(launcher.hub_endpoint)
        got: dict[str, list] = {}
        sub = session.declare_subscriber("lbg/rig1/**", lambda s: got.setdefault(str(s.key_expr), []).append(s))
        expected = set()
        for entry in launcher.setup.services.values():
            spec = catalog.spec(entry.kind)
            expected |= {f"lbg/rig1/{t.service}/{t.name}" for t in spec.publishes}
            expected.add(f"lbg/rig1/{spec.segment}/health")
        assert wait_for(lambda: expected <= set(got), timeout=30), expected - set(got)
        time.sleep(1.0)
        sub.undeclare()
        for key in sorted(expected):
            schema, version, enc = topics[key.removeprefix("lbg/rig1/").replace(
                key.split("/")[2] + "/health", "<segment>/health")]
            layout = fields[schema]
            for s in got[key][-50:]:
                assert str(s.encoding) == enc and s.timestamp is not None
                body = msgpack.unpackb(s.payload.to_bytes())
                assert body[:2] == [schema, version] and len(body) == 2 + len(layout), key
                for value, (name, typ, rng) in zip(body[2:], layout):
                    check_value(value, typ, rng)
        # the doc's example, as written, against the hub
        example = re.search(r"```python\n(.*?)```", DOC.read_text(), re.S).group(1)
        example = example.replace("tcp/127.0.0.1:7447", launcher.hub_endpoint)
        out = subprocess.run([sys.executable, "-c", example], capture_output=True, text=True, timeout=60)
        assert out.returncode == 0, out.stderr
        assert "application/msgpack;lbg.WheelPedalState {'seq':" in out.stdout and '"prefixItems"' in out.stdout
        session.close()
    finally:
        launcher.stop()


def test_doc_tables_parse_to_the_registry():
    topics, fields = doc_tables(DOC.read_text())
    assert {s for s, _, _ in topics.values()} == set(m.REGISTRY)
    for schema, cls in m.REGISTRY.items():
        assert [n for n, _, _ in fields[schema]] == [s.name for s in field_specs(cls)]
    assert SessionConfig().lease_ms == 200  # the doc says so


def test_list_bounds_apply_to_each_item():
    import jsonschema

    from lbg_net.bus.wire import object_schema

    spec = object_schema(m.StylusState)
    good = {"seq": 1, "stamp_s": 1.0, "position_m": [0.1, 0.2, 0.3], "velocity_m_s": [0.0] * 3,
            "force_n": [0.0] * 3, "buttons": 0, "fault": 0, "tank_j": 0.02}
    jsonschema.validate(good, spec)
    for bad in ({**good, "position_m": [0.1, 0.2, 11.0]}, {**good, "force_n": [0.0] * 4}):
        with pytest.raises(jsonschema.ValidationError):
            jsonschema.validate(bad, spec)
    wire = wire_schema(m.StylusState)
    with pytest.raises(jsonschema.ValidationError):
        jsonschema.validate(["lbg.StylusState", 2, 1, 1.0, [0.0, 0.0, -10.5], [0.0], [0.0], 0, 0, 0.02], wire)
