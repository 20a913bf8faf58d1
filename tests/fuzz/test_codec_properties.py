"""Property-based tests of the codec: valid messages round-trip; anything else is a
DecodeError with a known kind, never another exception and never a message with a
non-finite or out-of-range field."""

import math

import msgpack
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from lbg_net.errors import DecodeError
from lbg_net.bus.messages import _CHECKS, REGISTRY, Health, decode, encode

SLOW_OK = [HealthCheck.too_slow, HealthCheck.function_scoped_fixture]  # the CI machine is busy

KINDS = {"malformed", "schema", "version", "type", "nonfinite", "range", "size"}
CLASSES = list(REGISTRY.values())


def _field(cls, c):
    if c.kind in ("float", "floats"):
        lo = c.lo if c.lo is not None else -1e6
        hi = c.hi if c.hi is not None else 1e6
        num = st.floats(lo, hi, allow_nan=False, allow_infinity=False)
        if c.kind == "float":
            return num
        return st.lists(num, max_size=min(c.n_max or 16, 24)).map(tuple)
    if c.kind == "int":
        return st.integers(int(c.lo) if c.lo is not None else -(2**31), int(c.hi) if c.hi is not None else 2**31)
    if c.kind == "bool":
        return st.booleans()
    if c.kind == "str":
        if cls is Health and c.name == "state":
            return st.sampled_from(["starting", "running", "fault", "stopping"])
        return st.text(max_size=20)
    if c.kind == "strs":
        return st.lists(st.text(max_size=8), max_size=5).map(tuple)
    return st.dictionaries(st.text(max_size=10), st.integers(0, 2**31), max_size=4)


@st.composite
def messages(draw):
    cls = draw(st.sampled_from(CLASSES))
    return cls(**{c.name: draw(_field(cls, c)) for c in _CHECKS[cls]})


def _assert_valid(msg):
    for c in _CHECKS[type(msg)]:
        v = getattr(msg, c.name)
        vals = v if c.kind == "floats" else (v,) if c.kind in ("float", "int") else ()
        for x in vals:
            if c.finite:
                assert math.isfinite(x), (c.name, x)
            if math.isfinite(x):
                assert c.lo is None or x >= c.lo
                assert c.hi is None or x <= c.hi


@given(messages())
@settings(max_examples=400, deadline=None, suppress_health_check=SLOW_OK)
def test_valid_messages_round_trip(msg):
    out = decode(encode(msg), type(msg))
    assert out == msg


@given(st.binary(max_size=256))
@settings(max_examples=1000, deadline=None, suppress_health_check=SLOW_OK)
def test_random_bytes_never_crash(data):
    try:
        msg = decode(data)
    except DecodeError as exc:
        assert exc.kind in KINDS
    else:
        _assert_valid(msg)


_leaf = st.one_of(st.none(), st.booleans(), st.integers(-(2**63), 2**64 - 1), st.floats(), st.text(max_size=8),
                  st.binary(max_size=8))
_values = st.recursive(_leaf, lambda inner: st.lists(inner, max_size=4) | st.dictionaries(st.text(max_size=4), inner,
                                                                                          max_size=3), max_leaves=8)


@given(st.sampled_from(CLASSES), st.data())
@settings(max_examples=600, deadline=None, suppress_health_check=SLOW_OK)
def test_mutated_fields_are_rejected_or_valid(cls, data):
    """Take a valid body, replace one field by an arbitrary msgpack value."""
    checks = _CHECKS[cls]
    msg = cls(**{c.name: data.draw(_field(cls, c)) for c in checks})
    body = [cls.SCHEMA, cls.VERSION, *(getattr(msg, c.name) for c in checks)]
    i = data.draw(st.integers(0, len(body) - 1))
    body[i] = data.draw(_values)
    payload = msgpack.packb(body, use_bin_type=True)
    try:
        out = decode(payload, cls)
    except DecodeError as exc:
        assert exc.kind in KINDS
    else:
        assert type(out) is cls
        _assert_valid(out)


@given(messages(), st.data())
@settings(max_examples=300, deadline=None, suppress_health_check=SLOW_OK)
def test_truncated_payloads_are_malformed(msg, data):
    payload = encode(msg)
    cut = data.draw(st.integers(0, len(payload) - 1))
    try:
        decode(payload[:cut], type(msg))
    except DecodeError as exc:
        assert exc.kind == "malformed"
    else:
        raise AssertionError("a truncated payload decoded")


@given(messages(), st.sampled_from(CLASSES))
@settings(max_examples=200, deadline=None, suppress_health_check=SLOW_OK)
def test_wrong_expected_schema(msg, other):
    if other is type(msg):
        return
    try:
        decode(encode(msg), other)
    except DecodeError as exc:
        assert exc.kind == "schema"
    else:
        raise AssertionError("decoded as the wrong class")
