"""What aborts a live study trial (lbg_net.ops.study_halt.HaltWatch), over real Zenoh: an
e-stop engage heard after the trial started, a service's real e-stop latch, a service whose
health says fault; and that a latch that is released or a fault that clears lets the next
trial start."""

from __future__ import annotations

import time

from lbg_net.bus.estop import EstopConfig, EstopLatch
from lbg_net.bus.messages import ESTOP_ENGAGE, WHEEL_ESTOP, EstopEngage, EstopState, Health, health_topic
from lbg_net.ops.study_halt import HaltWatch
from lbg_net.testing import wait_for

KINDS = {"wheel": "wheel", "robot": "robot", "guidance": "wheel_guidance"}


def test_engage_latch_and_fault_halt_a_trial(bus_pair):
    service_bus, executor_bus, _ = bus_pair
    heard: list[Health] = []
    watch = HaltWatch(executor_bus, KINDS, on_health=heard.append)
    latch = EstopLatch(service_bus, "wheel", EstopConfig(query_timeout_s=0.2), service_bus.publisher(WHEEL_ESTOP))
    time.sleep(0.3)
    started = time.monotonic()
    assert watch.since(started) is None and watch.latched() is None

    executor_bus.publisher(ESTOP_ENGAGE).put(EstopEngage(seq=1, stamp_s=0.0, issuer="experimenter", reason="test"))
    assert wait_for(lambda: watch.since(started) is not None)
    assert wait_for(lambda: watch.latched() is not None)   # the wheel's own latch, from its EstopState
    assert latch.latched
    # the wheel's latch may be heard before the engage itself: both abort the trial
    assert wait_for(lambda: "e-stop engaged (experimenter: test)" in watch.since(started))
    assert watch.latched() == "wheel e-stop latched (experimenter: test)"
    # an engage before a trial started does not abort it by itself, but the latch still holds it
    assert watch.since(time.monotonic()) == watch.latched()

    # the latch lifted (as a signed release would): the next trial may start
    service_bus.publisher(WHEEL_ESTOP).put(EstopState(seq=99, stamp_s=0.0, service="wheel", latched=False,
                                                                 since_s=0.0, releases_refused=0))
    assert wait_for(lambda: watch.latched() is None)
    assert watch.since(time.monotonic()) is None

    health = service_bus.publisher(health_topic("robot"))
    loop = {"rate_hz": 50.0, "cycles": 10, "late_cycles": 0, "max_late_s": 0.0, "p99_late_s": 0.0}
    health.put(Health(seq=1, stamp_s=0.0, service="robot", state="fault", detail="driver lost", **loop))
    assert wait_for(lambda: watch.latched() == "robot fault: driver lost")
    health.put(Health(seq=2, stamp_s=0.0, service="robot", state="running", **loop))
    assert wait_for(lambda: watch.latched() is None)
    # a service that is not in the setup does not stop the study
    health.put(Health(seq=3, stamp_s=0.0, service="other", state="fault", **loop))
    # ...looked at once a health put after it on the same publisher has been heard
    health.put(Health(seq=4, stamp_s=0.0, service="robot", state="running", **loop))
    assert wait_for(lambda: any(h.seq == 4 for h in heard), timeout=30)
    assert any(h.service == "other" for h in heard) and watch.latched() is None
