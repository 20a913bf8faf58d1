"""The e-stop latch over real Zenoh sessions: engage latches at once; 100 release
attempts that are not authorised (unsigned, wrong key, another identity, another CA,
replayed, stale, tampered) are refused and counted; malformed bytes are counted and
change nothing; a valid release lifts it; a starting service learns a peer's latch."""

from __future__ import annotations

import dataclasses
import random
import time

import pytest

from lbg_net.bus import messages as m
from lbg_net.bus.estop import RELEASE_MAX_RATE_HZ, EstopConfig, EstopLatch
from lbg_net.bus.estop_auth import make_release
from lbg_net.testing import wait_for
from tests.estop.conftest import RIG


def _engage(pub, issuer="test") -> None:
    pub.put(m.EstopEngage(seq=1, stamp_s=time.monotonic(), issuer=issuer, reason="test"))


def _rejected(bus, topic) -> int:
    """Samples on ``topic`` that ``bus`` counted as rejected (any kind)."""
    return sum(n for k, n in bus.rejects.snapshot().items() if k.startswith(topic.key(RIG)))


def bad_releases(pki, used: m.EstopRelease, n: int, seed: int = 7) -> list[tuple[str, m.EstopRelease]]:
    """``n`` release attempts, none of them authorised, with the refusal kind each must get."""
    exp, op, rogue = pki["experimenter"], pki["operator"], pki["rogue"]
    rng = random.Random(seed)

    def unsigned():
        return "unsigned", dataclasses.replace(make_release(RIG, exp.cert, exp.key), signature_hex="")

    def wrong_key():   # the experimenter's certificate, signed by the operator's key
        good = make_release(RIG, exp.cert, exp.key)
        forged = make_release(RIG, op.cert, op.key, wall_time_s=good.wall_time_s, nonce=good.nonce)
        return "signature", dataclasses.replace(good, signature_hex=forged.signature_hex)

    def other_identity():   # a valid signature of a rig identity that may not release
        return "identity", make_release(RIG, op.cert, op.key)

    def claims_experimenter():   # the operator's own valid release, relabelled
        return "certificate", dataclasses.replace(make_release(RIG, op.cert, op.key), issuer=exp.common_name)

    def other_ca():   # "experimenter.test" issued by another CA
        return "certificate", make_release(RIG, rogue.cert, rogue.key)

    def replayed():
        return "replay", used

    def stale():
        return "stale", make_release(RIG, exp.cert, exp.key, wall_time_s=time.time() - 3600)

    def other_rig():   # signed for another rig: the signature does not cover this one
        return "signature", make_release("other", exp.cert, exp.key)

    def garbage_certificate():
        return "certificate", dataclasses.replace(make_release(RIG, exp.cert, exp.key), certificate_pem="junk")

    makers = [unsigned, wrong_key, other_identity, claims_experimenter, other_ca, replayed, stale, other_rig,
              garbage_certificate]
    return [rng.choice(makers)() for _ in range(n)]


@pytest.fixture
def latch(buses, pki):
    dev, ctl, _ = buses
    changes: list[bool] = []
    latch = EstopLatch(dev, "robot", EstopConfig(ca=pki["ca"]), dev.publisher(m.ROBOT_ESTOP), changes.append)
    engage, release = ctl.publisher(m.ESTOP_ENGAGE), ctl.publisher(m.ESTOP_RELEASE)
    states = ctl.subscriber(m.ROBOT_ESTOP)
    time.sleep(0.2)
    return latch, changes, engage, release, states


def test_engage_latches_and_publishes_the_state(latch):
    lt, changes, engage, _, states = latch
    assert not lt.latched
    _engage(engage, "operator.test")
    # the latch is set first, then the device is told (on_change, on the bus thread): wait
    # for both, not for the flag alone (a loaded host reads between the two)
    assert wait_for(lambda: lt.latched and changes == [True], timeout=30), changes
    assert "operator.test" in lt.engaged_by
    assert wait_for(lambda: states.latest() is not None and states.latest().msg.latched, timeout=30)
    _engage(engage)   # a repeat changes nothing
    # ...proven once a malformed marker put after it on the same publisher is counted
    dev = lt.bus
    before = _rejected(dev, m.ESTOP_ENGAGE)
    engage.put_bytes(b"\xc1")
    assert wait_for(lambda: _rejected(dev, m.ESTOP_ENGAGE) > before, timeout=30)
    assert changes == [True]


def test_unauthorised_releases_are_refused_and_counted_then_a_valid_one_releases(latch, pki, buses):
    dev, _, _ = buses
    lt, changes, engage, release, states = latch
    exp = pki["experimenter"]
    # a release that was valid once, to replay later
    _engage(engage)
    assert wait_for(lambda: lt.latched, timeout=30)
    used = make_release(RIG, exp.cert, exp.key)
    release.put(used)
    assert wait_for(lambda: not lt.latched, timeout=30)
    _engage(engage)
    assert wait_for(lambda: lt.latched, timeout=30)

    attempts = bad_releases(pki, used, 100)
    spacing = 1.5 / RELEASE_MAX_RATE_HZ   # below the rate limit: every attempt is checked
    for _, msg in attempts:
        release.put(msg)
        time.sleep(spacing)
    assert wait_for(lambda: lt.releases_refused == 100, timeout=5), lt.releases_refused
    assert lt.latched and changes == [True, False, True]
    counts = dev.rejects.snapshot()
    rate = counts.get("estop/release:rate", 0)   # a burst on a loaded host: refused unchecked, still counted
    assert rate <= 10, counts
    for kind in {k for k, _ in attempts}:
        want = sum(1 for k, _ in attempts if k == kind)
        assert want - rate <= counts.get(f"estop/release:{kind}", 0) <= want, (kind, counts)
    assert states.latest().msg.latched and states.latest().msg.releases_refused == 100
    health = lt.health(m.Health(seq=1, stamp_s=1.0, service="robot", state="running", rate_hz=50.0, cycles=1,
                                late_cycles=0, max_late_s=0.0, p99_late_s=0.0))
    assert health.state == "estop" and "100 releases refused" in health.detail

    release.put(make_release(RIG, exp.cert, exp.key))
    assert wait_for(lambda: not lt.latched, timeout=30)
    assert changes[-1] is False
    assert wait_for(lambda: not states.latest().msg.latched, timeout=30)


def test_release_issued_before_the_latch_is_refused(latch, pki):
    lt, _, engage, release, _ = latch
    exp = pki["experimenter"]
    early = make_release(RIG, exp.cert, exp.key, wall_time_s=time.time() - 10.0)   # within the window
    _engage(engage)
    assert wait_for(lambda: lt.latched, timeout=30)
    release.put(early)
    assert wait_for(lambda: lt.releases_refused == 1, timeout=30)
    assert lt.latched and lt.last_refusal.startswith("before_latch")


def test_malformed_estop_bytes_are_counted_and_change_nothing(latch, buses):
    dev, ctl, _ = buses
    lt, changes, engage, release, _ = latch
    raw_engage = ctl.session.declare_publisher(m.ESTOP_ENGAGE.key(RIG))
    raw_release = ctl.session.declare_publisher(m.ESTOP_RELEASE.key(RIG))
    for payload in (b"\xc1", b"", b"\x93\xa3abc\x01\x02", m.encode(m.DriveCommand(seq=1, stamp_s=1.0, linear_m_s=0.0, angular_rad_s=0.0))):
        raw_engage.put(payload)
        raw_release.put(payload)
    # every one counted: all of them were handled (none pending) when the latch is looked at
    assert wait_for(lambda: _rejected(dev, m.ESTOP_ENGAGE) >= 4 and _rejected(dev, m.ESTOP_RELEASE) >= 4,
                    timeout=30), dev.rejects.snapshot()
    assert not lt.latched and changes == []
    assert _rejected(dev, m.ESTOP_ENGAGE) == 4 and _rejected(dev, m.ESTOP_RELEASE) == 4, dev.rejects.snapshot()
    _engage(engage)   # and the latch still works
    assert wait_for(lambda: lt.latched, timeout=30)
    raw_release.put(b"\x00garbage")
    assert wait_for(lambda: _rejected(dev, m.ESTOP_RELEASE) == 5, timeout=30)  # handled, and:
    assert lt.latched


def test_without_a_ca_no_release_is_accepted(buses, pki):
    dev, ctl, _ = buses
    lt = EstopLatch(dev, "wheel", EstopConfig(), dev.publisher(m.WHEEL_ESTOP))
    engage, release = ctl.publisher(m.ESTOP_ENGAGE), ctl.publisher(m.ESTOP_RELEASE)
    time.sleep(0.2)
    _engage(engage)
    assert wait_for(lambda: lt.latched, timeout=30)
    exp = pki["experimenter"]
    release.put(make_release(RIG, exp.cert, exp.key))
    assert wait_for(lambda: lt.releases_refused == 1, timeout=30)
    assert lt.latched and lt.last_refusal.startswith("no_ca")


def test_a_service_starting_during_an_estop_starts_latched(latch, buses):
    _, ctl, _ = buses
    lt, _, engage, _, _ = latch
    _engage(engage, "operator.test")
    assert wait_for(lambda: lt.latched, timeout=30)
    late = EstopLatch(ctl, "wheel", EstopConfig(), ctl.publisher(m.WHEEL_ESTOP))
    assert late.latched and "peer robot" in late.engaged_by


def test_start_latched_needs_a_release(buses, pki):
    dev, ctl, _ = buses
    lt = EstopLatch(dev, "robot", EstopConfig(ca=pki["ca"], start="latched"), dev.publisher(m.ROBOT_ESTOP))
    assert lt.latched
    release = ctl.publisher(m.ESTOP_RELEASE)
    time.sleep(0.2)
    exp = pki["experimenter"]
    release.put(make_release(RIG, exp.cert, exp.key))
    assert wait_for(lambda: not lt.latched, timeout=30)


def test_a_service_starting_with_no_latched_peer_starts_unlatched(buses):
    dev, _, _ = buses
    lt = EstopLatch(dev, "teleop", EstopConfig(query_timeout_s=0.2), dev.publisher(m.TELEOP_ESTOP))
    assert not lt.latched


def test_make_release_refuses_a_key_that_is_not_the_certificates(pki):
    from lbg_net.errors import ConfigError

    with pytest.raises(ConfigError, match="does not match"):
        make_release(RIG, pki["experimenter"].cert, pki["operator"].key)
