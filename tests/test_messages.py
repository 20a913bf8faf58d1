import math

import msgpack
import pytest

from lbg_net.bus import messages as m
from lbg_net.errors import DecodeError

SAMPLES = [
    m.WheelPedalState(seq=1, stamp_s=1.5, steer_rad=0.2, steer_rate_rad_s=-1.0, pedal_rad=0.1,
                      pedal_rate_rad_s=0.3, steer_torque_nm=0.5, pedal_torque_nm=-0.2, fault=0),
    m.ImpedanceCommand(seq=2, stamp_s=2.0, axis="steer", stiffness=10.0, damping=0.5, setpoint_rad=0.1,
                       setpoint_rate_rad_s=0.0, force_limit=2.0, valid_until_s=2.1),
    m.StylusState(seq=3, stamp_s=3.0, position_m=(0.1, 0.2, 0.3), velocity_m_s=(0.0, 0.0, 1.0),
                  force_n=(0.1, 0.0, 0.0), buttons=1, fault=0),
    m.StylusImpedanceCommand(seq=4, stamp_s=4.0, stiffness=118.0, damping=1.0, force_limit=3.3,
                             valid_until_s=4.1, path_m=(0.0, 0.0, 0.0, 0.1, 0.0, 0.0)),
    m.DriveCommand(seq=5, stamp_s=5.0, linear_m_s=0.4, angular_rad_s=-0.3),
    m.RobotState(seq=6, stamp_s=6.0, x_m=1.0, y_m=-1.0, heading_rad=0.5, linear_m_s=0.3, angular_rad_s=0.1,
                 wheel_left_rad_s=5.0, wheel_right_rad_s=6.0, collision=True, collisions=2, finished=False,
                 stop_reason=""),
    m.UltrasonicReading(seq=7, stamp_s=7.0, distance_m=1.2, angle_rad=-0.3, range_m=3.0, valid=True),
    m.Similarity(seq=8, stamp_s=8.0, models=("expert", "novice"), scores=(-12.5, -math.inf),
                 stiffness=50.0, damping=1.0),
    m.Setpoints(seq=9, stamp_s=9.0, steer_rad=0.1, steer_rate_rad_s=0.0, pedal_rad=0.2, pedal_rate_rad_s=0.0),
    m.Health(seq=10, stamp_s=10.0, service="wheel", state="running", rate_hz=500.0, cycles=100,
             late_cycles=1, max_late_s=0.002, p99_late_s=0.0005, rejected={"lbg/x:range": 3}, detail="ok"),
    m.ParamChange(seq=11, stamp_s=11.0, service="guidance", path="mode", value_json='"sg_vic"',
                  previous_json='"none"', source="experimenter"),
    m.EstopEngage(seq=12, stamp_s=12.0, issuer="operator.rig1", reason="button"),
    m.EstopRelease(seq=13, stamp_s=13.0, issuer="experimenter.rig1", wall_time_s=1.7e9, nonce="ab" * 16,
                   certificate_pem="-----BEGIN CERTIFICATE-----", signature_hex="3045"),
    m.EstopState(seq=14, stamp_s=14.0, service="robot", latched=True, since_s=13.5, engaged_by="operator.rig1",
                 releases_refused=2, last_refusal="unsigned"),
    m.StudyTrial(seq=15, stamp_s=15.0, study="ch4", subject="S03", condition="MG-VIC", guidance="mg_vic",
                 study_phase="test", index=2, repetition=0, phase="end", end_reason="goal_line"),
]


def test_every_message_type_is_sampled():
    assert {type(s) for s in SAMPLES} == set(m.REGISTRY.values())


@pytest.mark.smoke
@pytest.mark.parametrize("msg", SAMPLES, ids=lambda s: type(s).__name__)
def test_round_trip(msg):
    out = m.decode(m.encode(msg), type(msg))
    assert out == msg
    assert m.decode(m.encode(msg)) == msg  # schema-dispatched decode


def _body(msg):
    return list(msgpack.unpackb(m.encode(msg)))


def _kind(payload, expected=None):
    """The rejection kind; a payload naming a known schema is also decoded through that
    schema's generated decoder (a subscriber's path), which must reject it the same way."""
    with pytest.raises(DecodeError) as info:
        m.decode(payload, expected)
    try:
        cls = m.REGISTRY.get(msgpack.unpackb(payload)[0])
    except Exception:  # noqa: BLE001 - not even a schema name: only the general path applies
        cls = None
    if expected is None and cls is not None:
        with pytest.raises(DecodeError) as typed:
            m.decoder_for(cls)(payload)
        assert typed.value.kind == info.value.kind
    return info.value.kind


def test_rejects_malformed_bytes():
    assert _kind(b"\xc1\xff\x00") == "malformed"
    assert _kind(b"") == "malformed"
    assert _kind(msgpack.packb({"a": 1})) == "malformed"
    assert _kind(m.encode(SAMPLES[0])[:-3]) == "malformed"


def test_rejects_wrong_schema_and_version():
    assert _kind(m.encode(SAMPLES[0]), m.DriveCommand) == "schema"
    assert _kind(msgpack.packb(["lbg.Nope", 1, 2])) == "schema"
    body = _body(SAMPLES[4])
    body[1] = 99
    assert _kind(msgpack.packb(body)) == "version"


def test_rejects_wrong_field_count():
    body = _body(SAMPLES[4])
    assert _kind(msgpack.packb(body + [1.0])) == "malformed"


@pytest.mark.parametrize("bad,kind", [("x", "type"), (True, "type"), (math.nan, "nonfinite"),
                                      (math.inf, "nonfinite"), (50.0, "range")])
def test_rejects_bad_float_field(bad, kind):
    body = _body(SAMPLES[4])
    body[4] = bad  # linear_m_s
    assert _kind(msgpack.packb(body)) == kind


def test_rejects_bad_int_bool_str_fields():
    body = _body(SAMPLES[5])
    body[2 + 9] = 1  # collision must be a bool
    assert _kind(msgpack.packb(body)) == "type"
    body = _body(SAMPLES[0])
    body[2] = -1  # seq below 0
    assert _kind(msgpack.packb(body)) == "range"
    body = _body(SAMPLES[1])
    body[4] = 5  # axis must be a string
    assert _kind(msgpack.packb(body)) == "type"


def test_rejects_bad_sequences():
    body = _body(SAMPLES[2])
    body[4] = [0.0, math.nan, 0.0]
    assert _kind(msgpack.packb(body)) == "nonfinite"
    body = _body(SAMPLES[3])
    body[-1] = [0.0] * (3 * m.MAX_PATH_POINTS + 3)
    assert _kind(msgpack.packb(body)) == "size"
    body = _body(SAMPLES[7])
    body[4] = ["a", 1]
    assert _kind(msgpack.packb(body)) == "type"


def test_similarity_scores_may_be_minus_inf_but_gains_finite():
    body = _body(SAMPLES[7])
    body[6] = math.nan  # stiffness
    assert _kind(msgpack.packb(body)) == "nonfinite"


def test_rejects_oversized_and_bad_health_state():
    assert _kind(b"\x00" * (m.MAX_PAYLOAD_BYTES + 1)) == "size"
    body = _body(SAMPLES[9])
    body[5] = "exploded"  # state
    assert _kind(msgpack.packb(body)) == "range"
    body = _body(SAMPLES[9])
    body[-2] = {"k": "x"}
    assert _kind(msgpack.packb(body)) == "type"


def test_open_ended_finite_fields_reject_inf():
    # stamp_s has a lower bound only; inf must still fail as nonfinite, not pass as "in range"
    for bad in (math.inf, -math.inf, math.nan):
        body = _body(SAMPLES[0])
        body[3] = bad
        assert _kind(msgpack.packb(body)) == "nonfinite"


def test_ints_are_accepted_as_floats_and_converted():
    body = _body(SAMPLES[4])
    body[4] = 1  # linear_m_s sent as an integer by a non-Python sender
    out = m.decode(msgpack.packb(body), m.DriveCommand)
    assert out.linear_m_s == 1.0 and type(out.linear_m_s) is float


def test_generated_init_keeps_the_dataclass_contract():
    import dataclasses

    with pytest.raises(TypeError, match="missing"):
        m.DriveCommand(seq=1, stamp_s=0.0, linear_m_s=0.1)  # angular_rad_s missing
    with pytest.raises(TypeError):
        m.DriveCommand(1, 0.0, 0.1, 0.2)  # keyword-only
    a = m.Health(seq=1, stamp_s=0.0, service="s", state="running", rate_hz=1.0, cycles=0, late_cycles=0,
                 max_late_s=0.0, p99_late_s=0.0)
    b = dataclasses.replace(a, seq=2)
    assert b.seq == 2 and b.service == "s" and b != a
    c = dataclasses.replace(a, rejected={})
    assert c == a
    fresh = m.Health(seq=1, stamp_s=0.0, service="s", state="running", rate_hz=1.0, cycles=0, late_cycles=0,
                     max_late_s=0.0, p99_late_s=0.0)
    assert a.rejected == {} and a.rejected is not fresh.rejected  # default_factory per instance
    with pytest.raises(dataclasses.FrozenInstanceError):
        a.seq = 3  # type: ignore[misc]


def test_bound_encoder_refuses_another_type():
    drive = m.DriveCommand(seq=1, stamp_s=0.0, linear_m_s=0.1, angular_rad_s=0.0)
    assert m.encoder_for(m.DriveCommand)(drive) == m.encode(drive)
    with pytest.raises(TypeError, match="expected WheelPedalState, got DriveCommand"):
        m.encoder_for(m.WheelPedalState)(drive)


def test_key_expressions():
    assert m.WHEEL_STATE.key("rig1") == "lbg/rig1/wheel/state"
    assert m.ULTRASONIC.key("rig1") == "lbg/rig1/robot/ultrasonic"
    assert m.alive_key("rig1", "teleop") == "lbg/rig1/@alive/teleop"
    for bad in ("", "a*", "x/", "$y"):
        with pytest.raises(ValueError):
            m.key(bad, "s", "t")
