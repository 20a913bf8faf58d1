"""The e-stop behind a real router with the rig's ACL (mutual TLS): every member may
stop the rig and a starting service learns a latch from its peers; a release put by
anyone but the experimenter is not delivered at all (the signature check is the
second wall), the experimenter's is."""

from __future__ import annotations

import time

from lbg_net.bus import messages as m
from lbg_net.bus.estop import EstopConfig, EstopLatch
from lbg_net.bus.estop_auth import make_release
from lbg_net.testing import wait_for


def test_only_the_experimenter_puts_a_release_and_every_member_may_engage(pki, acl_bus):
    bus = acl_bus  # a real mTLS router with the rig's ACL (tests/security/conftest.py)
    robot = bus("robot")
    latch = EstopLatch(robot, "robot", EstopConfig(ca=pki["ca"]), robot.publisher(m.ROBOT_ESTOP))
    operator, experimenter = bus("operator"), bus("experimenter")
    engage = operator.publisher(m.ESTOP_ENGAGE)
    op_release, exp_release = operator.publisher(m.ESTOP_RELEASE), experimenter.publisher(m.ESTOP_RELEASE)

    def try_engage() -> bool:
        engage.put(m.EstopEngage(seq=1, stamp_s=time.monotonic(), issuer="operator.rig1"))
        return latch.latched

    assert wait_for(try_engage, timeout=15, period=0.2), "the operator's engage never arrived"
    # a peer starting now learns the latch through the ACL's estop-state rule
    wheel_host = bus("operator")
    late = EstopLatch(wheel_host, "wheel", EstopConfig(query_timeout_s=2.0), wheel_host.publisher(m.WHEEL_ESTOP))
    assert late.latched and "peer robot" in late.engaged_by

    # the operator forwards a valid release the experimenter signed: the router drops it
    ids = pki["ids"]["experimenter"]
    stolen = make_release("rig1", ids.cert, ids.key)
    for _ in range(5):
        op_release.put(stolen)
        time.sleep(0.1)
    # then a malformed engage from the same session at the same (control) priority, which
    # the ACL lets through and the robot counts: once it is counted, the releases put
    # before it would have been handled too
    def engage_rejects() -> int:
        return sum(n for k, n in robot.rejects.snapshot().items() if k.startswith(m.ESTOP_ENGAGE.key("rig1")))

    before = engage_rejects()
    engage.put_bytes(b"\xc1")
    assert wait_for(lambda: engage_rejects() > before, timeout=30), robot.rejects.snapshot()
    assert latch.latched and latch.releases_refused == 0   # never even reached the robot
    # the same release from the experimenter's session goes through
    assert wait_for(lambda: exp_release.put(stolen) or not latch.latched, timeout=10, period=0.3)
