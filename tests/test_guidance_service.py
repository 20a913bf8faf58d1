"""Guidance service over real Zenoh: ``trigger: state`` answers each device state sample."""

import threading
import time

from lbg_net.bus import messages as m
from lbg_net.guidance.wheel import ConstantAxis, WheelGuidanceConfig
from lbg_net.services.wheel_guidance import WheelGuidanceParams, WheelGuidanceService
from lbg_net.testing import connector_config, wait_for
from lbg_net.bus.transport import Bus


def _state(seq):
    return m.WheelPedalState(seq=seq, stamp_s=time.monotonic(), steer_rad=0.1, steer_rate_rad_s=0.0,
                             pedal_rad=0.2, pedal_rate_rad_s=0.0, steer_torque_nm=0.0, pedal_torque_nm=0.0,
                             fault=0)


def _run(bus_pair, trigger):
    a, observer, endpoint = bus_pair
    steer = []
    observer.subscriber(m.IMPEDANCE_STEER, steer.append)
    wheel = WheelGuidanceConfig(mode="constant", steer=ConstantAxis(stiffness=3.0, damping=0.1))
    # the timer runs at 1 Hz: any burst of commands comes from the state trigger
    params = WheelGuidanceParams(mode="constant", rate_hz=1.0, trigger=trigger, wheel=wheel)
    svc = WheelGuidanceService("guidance", "test", params, Bus.open(connector_config(endpoint), "test"))
    thread = threading.Thread(target=svc.run)
    thread.start()
    pub = a.publisher(m.WHEEL_STATE)
    alive = []
    observer.watch_alive("guidance", alive.append)
    try:
        assert wait_for(lambda: alive == [True], timeout=30)  # the service started
        time.sleep(0.2)
        steer.clear()
        for i in range(30):
            pub.put(_state(i))
            time.sleep(0.01)
        time.sleep(0.2)
        during = list(steer)
        time.sleep(0.5)  # no more states: the state trigger sends nothing more
        after = len(steer) - len(during)
    finally:
        svc.request_stop()
        thread.join(5)
    assert not thread.is_alive()
    return during, after


def test_state_trigger_sends_one_command_per_state_sample(bus_pair):
    during, after = _run(bus_pair, "state")
    assert len(during) >= 27  # one per state, a few may race the subscription
    assert all(c.stiffness == 3.0 and c.damping == 0.1 for c in during)
    assert after == 0


def test_timer_trigger_ignores_the_state_rate(bus_pair):
    during, _ = _run(bus_pair, "timer")
    assert len(during) <= 2  # 1 Hz over ~0.5 s
