"""The bus contract as data: each message's fields in wire order with type, unit and
range, its zenoh Encoding, and its JSON Schemas; docs/wire.md is generated from here
(``python -m lbg_net.bus.wire > docs/wire.md``).

Two JSON Schemas per message: :func:`wire_schema` describes the payload as it is on the
bus and in recordings (a msgpack array ``[schema, version, field_1, ...]``), and
:func:`object_schema` the same fields as a JSON object (``"type": "object"``), the shape
JSON exports use and tools such as Foxglove require.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields
from typing import Any, get_type_hints

from lbg_net.bus import catalog
from lbg_net.bus.messages import MAX_PAYLOAD_BYTES, REGISTRY, TOPICS, Message, Topic, health_topic, param_topic

#: msgpack payloads, the schema name after the ``;`` (zenoh has no predefined msgpack id)
ENCODING_PREFIX = "application/msgpack"
#: a name ending picks the unit; longest first so ``_rad_s`` wins over ``_s``
_SUFFIX_UNITS = (("_rad_s", "rad/s"), ("_m_s", "m/s"), ("_rad", "rad"), ("_nm", "N·m"), ("_hz", "Hz"),
                 ("_m", "m"), ("_n", "N"), ("_s", "s"), ("_j", "J"))
#: units of fields whose name has no unit ending ("-": a count, flag, label or name)
_UNITS: dict[tuple[str, str], str] = {
    ("ImpedanceCommand", "stiffness"): "N·m/rad", ("ImpedanceCommand", "damping"): "N·m·s/rad",
    ("ImpedanceCommand", "force_limit"): "N·m",
    ("StylusImpedanceCommand", "stiffness"): "N/m", ("StylusImpedanceCommand", "damping"): "N·s/m",
    ("StylusImpedanceCommand", "force_limit"): "N",
    ("Similarity", "stiffness"): "N·m/rad (wheel) or N/m (stylus)",
    ("Similarity", "damping"): "N·m·s/rad (wheel) or N·s/m (stylus)",
    ("Similarity", "scores"): "nats (log-likelihood)",
}
_MSGPACK_TYPES = {float: "float", int: "uint", bool: "bool", str: "str", tuple[float, ...]: "array of float",
                  tuple[str, ...]: "array of str", dict[str, int]: "map str -> uint"}
_JSON_TYPES = {
    float: {"type": "number"},
    int: {"type": "integer"},
    bool: {"type": "boolean"},
    str: {"type": "string"},
    tuple[float, ...]: {"type": "array", "items": {"type": "number"}},
    tuple[str, ...]: {"type": "array", "items": {"type": "string"}},
    dict[str, int]: {"type": "object", "additionalProperties": {"type": "integer"}},
}


@dataclass(frozen=True)
class FieldSpec:
    """One field of a message: ``index`` is its position in the msgpack array."""

    index: int
    name: str
    type: Any
    unit: str
    lo: float | None
    hi: float | None
    finite: bool
    max_items: int
    choices: tuple[str, ...] | None

    @property
    def msgpack_type(self) -> str:
        return _MSGPACK_TYPES[self.type]

    def range_text(self) -> str:
        parts = []
        if self.lo is not None or self.hi is not None:
            lo = "-inf" if self.lo is None else f"{self.lo:g}"
            hi = "inf" if self.hi is None else f"{self.hi:g}"
            parts.append(f"[{lo}, {hi}]")
        if self.type in (float, tuple[float, ...]):
            parts.append("finite" if self.finite else "may be ±inf/NaN")
        if self.max_items:
            parts.append(f"≤ {self.max_items} items")
        if self.choices:
            parts.append(" \\| ".join(self.choices))
        return ", ".join(parts) or "-"


def unit_of(cls: type[Message], name: str) -> str:
    unit = _UNITS.get((cls.__name__, name))
    if unit is not None:
        return unit
    for suffix, unit in _SUFFIX_UNITS:
        if name.endswith(suffix):
            return unit
    return "-"


def field_specs(cls: type[Message]) -> tuple[FieldSpec, ...]:
    """The fields of ``cls`` in wire order (index 2 onwards: 0 is the schema, 1 the version)."""
    hints = get_type_hints(cls)
    out = []
    for i, f in enumerate(fields(cls)):
        meta = f.metadata
        choices = meta.get("choices")
        out.append(FieldSpec(i + 2, f.name, hints[f.name], unit_of(cls, f.name), meta.get("lo"), meta.get("hi"),
                             meta.get("finite", True), meta.get("n_max", 0), tuple(choices) if choices else None))
    return tuple(out)


def encoding(cls: type[Message]) -> str:
    """The zenoh Encoding a publisher of ``cls`` sets: ``application/msgpack;<SCHEMA>``."""
    return f"{ENCODING_PREFIX};{cls.SCHEMA}"


def schema_key(rig: str, cls: type[Message]) -> str:
    """Where the JSON Schema of ``cls`` is answered: ``lbg/<rig>/@schema/<SCHEMA>``."""
    return f"lbg/{rig}/@schema/{cls.SCHEMA}"


def _describe(cls: type[Message]) -> str:
    return " ".join((cls.__doc__ or "").split())


def _field_json(spec: FieldSpec) -> dict:
    out = dict(_JSON_TYPES[spec.type], title=spec.name)
    if spec.unit != "-":
        out["x-unit"] = spec.unit
    # bounds apply to the number, or to each number of a list
    target = out
    if spec.type == tuple[float, ...]:
        target = out["items"] = dict(out["items"])
    if spec.lo is not None:
        target["minimum"] = spec.lo
    if spec.hi is not None:
        target["maximum"] = spec.hi
    if spec.max_items:
        out["maxItems"] = spec.max_items
    if spec.choices:
        out["enum"] = list(spec.choices)
    return out


def wire_schema(cls: type[Message]) -> dict:
    """JSON Schema of the payload of ``cls`` as on the bus: a positional array."""
    items = [{"title": "schema", "const": cls.SCHEMA}, {"title": "version", "const": cls.VERSION}]
    items += [_field_json(s) for s in field_specs(cls)]
    return {
        "$schema": "https://json-schema.org/draft/2020-12/schema",
        "title": cls.SCHEMA,
        "description": _describe(cls),
        "version": cls.VERSION,
        "type": "array",
        "prefixItems": items,
        "items": False,
    }


def _nullable(spec: dict) -> dict:
    """JSON has no infinities or NaN: such values are written as null."""
    spec = dict(spec)
    if spec.get("type") == "number":
        spec["type"] = ["number", "null"]
    elif spec.get("type") == "array" and spec["items"].get("type") == "number":
        spec["items"] = dict(spec["items"], type=["number", "null"])
    return spec


def object_schema(cls: type[Message]) -> dict:
    """JSON Schema of ``cls`` as a JSON object of its fields (exports, Foxglove).
    Fields that may be ±inf/NaN accept null, which is how they are written."""
    props = {}
    for s in field_specs(cls):
        spec = _field_json(s)
        props[s.name] = spec if s.finite else _nullable(spec)
    return {
        "$schema": "https://json-schema.org/draft/2020-12/schema",
        "title": cls.SCHEMA,
        "description": _describe(cls),
        "version": cls.VERSION,
        "type": "object",
        "properties": props,
        "required": list(props),
        "additionalProperties": False,
    }


def json_value(v: Any) -> Any:
    """A decoded field value as JSON data (tuples as lists, non-finite floats as null)."""
    if type(v) is float:
        return v if math.isfinite(v) else None
    if type(v) is tuple:
        return [json_value(x) for x in v]
    return v


def json_fields(msg: Message, names: list[str] | None = None) -> dict[str, Any]:
    """The fields of ``msg`` (or only ``names``) as a JSON object, values as :func:`json_value`
    gives them: what ``lbg-net echo --json``, the json export and the ROS 2 export's generic
    fallback (``lbg_msgs/msg/LbgMessage``) write."""
    d = msg.__dict__
    return {k: json_value(d[k]) for k in (d if names is None else names)}


def message_text(msg: Message, names: list[str] | None = None) -> str:
    """``name=value ...`` of the fields of ``msg`` (or only ``names``), floats to 6 digits: one
    line for people (``lbg-net echo``, the viewer's entity of a type it has no view of)."""
    d = msg.__dict__
    return " ".join(f"{k}={d[k]:.6g}" if type(d[k]) is float else f"{k}={d[k]}"
                    for k in (d if names is None else names))


# --------------------------------------------------------------------------- docs/wire.md


def contract_topics() -> list[Topic]:
    """Every topic of the contract, health and live parameter changes included once
    (``<segment>/health``, ``<segment>/param``)."""
    return [*TOPICS, health_topic("<segment>"), param_topic("<segment>")]


def _qos(t: Topic) -> str:
    if t.control:
        return "express, priority REAL_TIME, congestion DROP"
    return "priority DATA, congestion BLOCK"


def topic_rows() -> list[dict[str, str]]:
    """One row per topic: key (after ``lbg/<rig>/``), schema, encoding, QoS, who publishes."""
    rows = []
    for t in contract_topics():
        pubs = [s.kind for s in catalog.SPECS if t in s.publishes] or ["every service"]
        rows.append({"key": f"{t.service}/{t.name}", "schema": t.message.SCHEMA, "version": str(t.message.VERSION),
                     "encoding": encoding(t.message), "qos": _qos(t), "publishers": ", ".join(pubs)})
    return rows


def _topic_table() -> str:
    out = ["| key (`lbg/<rig>/...`) | schema | version | zenoh encoding | QoS | published by |",
           "|---|---|---|---|---|---|"]
    for r in topic_rows():
        out.append(f"| `{r['key']}` | `{r['schema']}` | {r['version']} | `{r['encoding']}` | {r['qos']} "
                   f"| {r['publishers']} |")
    return "\n".join(out)


def _message_section(cls: type[Message]) -> str:
    out = [f"### `{cls.SCHEMA}` (version {cls.VERSION})", "", _describe(cls), "",
           "| # | field | msgpack type | unit | range |", "|---|---|---|---|---|",
           f"| 0 | schema | str | - | `{cls.SCHEMA}` |", f"| 1 | version | uint | - | {cls.VERSION} |"]
    for s in field_specs(cls):
        out.append(f"| {s.index} | `{s.name}` | {s.msgpack_type} | {s.unit} | {s.range_text()} |")
    return "\n".join(out)


_EXAMPLE = '''```python
import msgpack
import zenoh

FIELDS = ["seq", "stamp_s", "steer_rad", "steer_rate_rad_s", "pedal_rad", "pedal_rate_rad_s",
          "steer_torque_nm", "pedal_torque_nm", "fault", "steer_tank_j", "pedal_tank_j"]  # lbg.WheelPedalState, from the table above

conf = zenoh.Config()
conf.insert_json5("mode", '"client"')
conf.insert_json5("connect/endpoints", '["tcp/127.0.0.1:7447"]')  # the hub: `lbg-net list` prints it
with zenoh.open(conf) as session:
    sub = session.declare_subscriber("lbg/rig1/wheel/state")
    sample = sub.recv()
    schema, version, *values = msgpack.unpackb(sample.payload.to_bytes())
    assert (schema, version) == ("lbg.WheelPedalState", 2), (schema, version)
    print(str(sample.encoding), dict(zip(FIELDS, values)))
    # the JSON Schema of the same message, from any process that publishes it
    for reply in session.get("lbg/rig1/@schema/lbg.WheelPedalState"):
        print(reply.ok.payload.to_string())
```'''


def wire_doc() -> str:
    """docs/wire.md."""
    parts = [
        "# The lbg bus on the wire",
        "",
        "Generated from `lbg_net/bus/messages.py` and `lbg_net/bus/catalog.py` by `lbg_net/bus/wire.py`; "
        "regenerate, do not edit by hand: `python -m lbg_net.bus.wire > docs/wire.md`.",
        "",
        "## Payloads",
        "",
        "Every sample is one msgpack array `[schema, version, field_1, ..., field_n]`, fields in the "
        "order of the tables below (index 0 is the schema name, 1 the version). Every message starts "
        "with `seq` (per-publisher sequence number) and `stamp_s` (the sender's `time.monotonic()`, s: "
        "comparable between processes of one host, not across hosts). Floats are msgpack float64, "
        f"integers unsigned. A payload is at most {MAX_PAYLOAD_BYTES} bytes.",
        "",
        "Receivers validate type, finiteness and range of every field and drop (and count, in their "
        "`Health.rejected` as `<key>:<kind>`) anything else: `malformed`, `schema`, `version`, `type`, "
        "`nonfinite`, `range`, `size`.",
        "",
        "**Schema and version rules.** The schema name never changes meaning. Any change to a message's "
        "field list (a field added, removed, reordered, retyped, or its unit or meaning changed) bumps "
        "its version; receivers reject versions other than the one they were built with (`version`), "
        "so a mixed rig fails loudly instead of misreading fields. Recordings keep each channel's schema "
        "and version, so old files are still read with the field names they were written with.",
        "",
        "**Encoding.** Each publisher declares the zenoh Encoding `application/msgpack;<schema>` "
        "(e.g. `application/msgpack;lbg.WheelPedalState`; zenoh has no predefined msgpack encoding, so "
        "it travels as that string).",
        "",
        "**Time.** Sessions run with zenoh timestamping on: each sample carries the publisher "
        "session's hybrid logical clock (HLC) timestamp, wall-clock time (NTP64) plus the session id, "
        "monotonic per session and causally ordered across hosts (a session's HLC moves past every "
        "timestamp it receives). The recorder stores it as the MCAP publish time and uses it to order "
        "messages from several hosts.",
        "",
        "## Topics",
        "",
        "Key expressions are `lbg/<rig>/<segment>/<topic>`; `<segment>/health` is published by every "
        "service on its segment (see docs/topics.md for the services and subscribers).",
        "",
        _topic_table(),
        "",
        "## QoS",
        "",
        "- **control** topics: `express` (no batching), priority `REAL_TIME`, congestion control `DROP` "
        "(a late sample is worth less than the next one); subscribers keep the latest valid sample.",
        "- **data** topics (health, param): priority `DATA`, congestion control `BLOCK`.",
        "- Reliability is zenoh's default (reliable); no history: a late joiner sees the next sample.",
        "",
        "## Liveliness and schemas",
        "",
        "- `lbg/<rig>/@alive/<service>`: a liveliness token each running service declares under its "
        "name in the setup file (e.g. `lbg/rig1/@alive/wheel`); it disappears when the service stops or "
        "its session's lease (200 ms by default) expires. The robot proxy stops the robot when the "
        "operator station's token goes; `lbg-net list` shows them.",
        "- `lbg/<rig>/@schema/<schema>`: a queryable each publishing process declares for the message "
        "types it publishes; the reply is that type's JSON Schema (the array layout above, with "
        "`x-unit` per field), from the build that publishes it. Several processes answer the same "
        "key; zenoh's default query consolidation hands one reply per key.",
        "- `lbg/<rig>/@param/<service>/**`: each service's live parameters (docs/parameters.md): a query "
        "without payload gets them (or the sub-tree the rest of the key names) as JSON, a query with a "
        "JSON payload sets that sub-tree; refusals are error replies carrying the reason. Each accepted "
        "change is published as `lbg.ParamChange` on `<segment>/param`.",
        "",
        "## Decoding without lbg_net",
        "",
        _EXAMPLE,
        "",
        "## Messages",
        "",
        "\n\n".join(_message_section(cls) for cls in REGISTRY.values()),
    ]
    return "\n".join(parts) + "\n"


if __name__ == "__main__":  # python -m lbg_net.bus.wire > docs/wire.md
    print(wire_doc(), end="")
