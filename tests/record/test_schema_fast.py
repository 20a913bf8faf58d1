"""The recorder's header fast path reads seq and stamp exactly as the full parse does."""

from __future__ import annotations

from hypothesis import given
from hypothesis import strategies as st

from lbg_net.bus.messages import DriveCommand, encode
from lbg_net.record.schema import envelope, envelope_prefix, seq_and_stamp


@given(
    seq=st.integers(min_value=0, max_value=2**64 - 1),
    stamp=st.floats(allow_nan=False, allow_infinity=False, width=64),
)
def test_seq_and_stamp_match_the_full_parse(seq, stamp):
    payload = encode(DriveCommand(seq=seq, stamp_s=stamp, linear_m_s=0.1, angular_rad_s=0.0))
    env = envelope(payload)
    prefix = envelope_prefix(env)
    assert payload.startswith(prefix)
    assert seq_and_stamp(payload, len(prefix)) == (env.seq, env.stamp_s) == (seq, stamp)


def test_other_encodings_fall_back_to_the_full_parse():
    import msgpack

    body = ["lbg.DriveCommand", 1, -1, 2.0, 0.1, 0.0]  # negative seq: not an unsigned int
    payload = msgpack.packb(body)
    prefix = envelope_prefix(envelope(msgpack.packb(["lbg.DriveCommand", 1, 1, 2.0, 0.1, 0.0])))
    assert seq_and_stamp(payload, len(prefix)) is None
    assert seq_and_stamp(payload[: len(prefix) + 1], len(prefix)) is None  # truncated
    int_stamp = msgpack.packb(["lbg.DriveCommand", 1, 5, 2, 0.1, 0.0])
    assert seq_and_stamp(int_stamp, len(prefix)) is None
