"""robot/truth: a simulated robot publishes its true body beside robot/state, which carries
the robot's dead-reckoned odometry; a real robot publishes none; no guidance, model or
teleop service subscribes it (only the wheel's simulated operator, a person's eyes); a
recorded trial is measured on it where the recording has it. Over real Zenoh on loopback."""

from __future__ import annotations

import dataclasses
import time
from pathlib import Path

import numpy as np

from lbg_net.bus import messages as m
from lbg_net.bus.catalog import SPECS
from lbg_net.bus.transport import Bus
from lbg_net.devices.robot.sim import SimRobotLink, SimRobotLinkParams
from lbg_net.services.robot import RobotProxyParams, RobotProxyService
from lbg_net.sim.world.obstacles import World
from lbg_net.sim.world.robot import OdometryParams
from lbg_net.study.protocol.recorded import TrialCut, drive_metrics
from lbg_net.testing import ServiceThread, connector_config, standing_robot, wait_for

RIG = "test"
WORLD = Path(__file__).resolve().parents[1] / "configs" / "worlds" / "slalom.yaml"


def serve(bus_pair, link) -> ServiceThread:
    observer, _, endpoint = bus_pair
    return ServiceThread(RobotProxyService("robot", RIG, RobotProxyParams(realtime_priority=0),
                                           Bus.open(connector_config(endpoint), RIG), link), observer)


def drive_and_collect(bus_pair, link, until_x_m: float = 1.5):
    """(states, truths) by seq while the robot drives forward, turning, to x = until_x_m."""
    observer = bus_pair[0]
    states, truths = {}, {}
    observer.subscriber(m.ROBOT_STATE, lambda s: states.__setitem__(s.seq, s))
    observer.subscriber(m.ROBOT_TRUTH, lambda s: truths.__setitem__(s.seq, s))
    drive = observer.publisher(m.DRIVE)
    served = serve(bus_pair, link)
    try:
        def far() -> bool:
            drive.put(m.DriveCommand(seq=1, stamp_s=time.monotonic(), linear_m_s=0.5, angular_rad_s=0.1))
            last = max(states.values(), key=lambda s: s.seq, default=None)
            return last is not None and last.x_m > until_x_m
        assert wait_for(far, timeout=30, period=0.02)
    finally:
        served.stop()
    return states, truths


def test_a_simulated_robot_publishes_its_true_body_beside_its_odometry(bus_pair):
    states, truths = drive_and_collect(bus_pair, SimRobotLink(SimRobotLinkParams(world=WORLD)))
    both = sorted(set(states) & set(truths))
    assert len(both) > 20 and len(both) >= 0.9 * len(truths)   # the same cycles, the same seq
    drift = [np.hypot(states[k].x_m - truths[k].x_m, states[k].y_m - truths[k].y_m) for k in both]
    assert drift[0] < 1e-9 and max(drift) > 1e-4   # both start at the start; the odometry drifts
    # the truth's velocity is the body's; the state's is what the encoders say
    assert any(abs(states[k].linear_m_s - truths[k].linear_m_s) > 1e-6 for k in both)


def test_with_oracle_odometry_the_state_is_the_truth(bus_pair):
    link = SimRobotLink(SimRobotLinkParams(world=WORLD, odometry=OdometryParams(model="oracle")))
    states, truths = drive_and_collect(bus_pair, link)
    both = sorted(set(states) & set(truths))
    assert len(both) > 20
    for k in both:
        assert (states[k].x_m, states[k].y_m, states[k].heading_rad) == (truths[k].x_m, truths[k].y_m,
                                                                         truths[k].heading_rad)


def test_a_real_robot_publishes_no_truth(bus_pair):
    observer = bus_pair[0]
    truths = []
    observer.subscriber(m.ROBOT_TRUTH, truths.append)
    states = observer.subscriber(m.ROBOT_STATE)
    served = serve(bus_pair, standing_robot())
    try:
        assert wait_for(lambda: (s := states.latest()) is not None and s.msg.seq > 50, timeout=30)
        # a marker on the truth key, sent after 50 states, arrives: the subscription was live
        marker = m.RobotState(seq=10**9, stamp_s=0.0, x_m=0.0, y_m=0.0, heading_rad=0.0, linear_m_s=0.0,
                              angular_rad_s=0.0, wheel_left_rad_s=0.0, wheel_right_rad_s=0.0, collision=False,
                              collisions=0, finished=False, stop_reason="marker")
        other = bus_pair[1].publisher(m.ROBOT_TRUTH)
        assert wait_for(lambda: other.put(marker) or any(t.seq == 10**9 for t in truths), timeout=10, period=0.1)
    finally:
        served.stop()
    assert {t.seq for t in truths} == {10**9}


def test_only_the_simulated_operator_subscribes_the_truth():
    readers = {s.kind for s in SPECS if m.ROBOT_TRUTH in s.subscribes}
    writers = {s.kind for s in SPECS if m.ROBOT_TRUTH in s.publishes}
    assert readers == {"wheel"} and writers == {"robot"}
    assert m.ROBOT_TRUTH in m.TOPICS and m.ROBOT_TRUTH.message is m.RobotState


def test_a_recorded_trial_is_measured_on_the_truth_where_it_has_one():
    world = World.load(WORLD)
    cx, cy = world.spec.circles[0][:2]

    def state(seq, x, y):
        return m.RobotState(seq=seq, stamp_s=0.02 * seq, x_m=x, y_m=y, heading_rad=0.0, linear_m_s=0.5,
                            angular_rad_s=0.0, wheel_left_rad_s=0.0, wheel_right_rad_s=0.0, collision=False,
                            collisions=0, finished=False, stop_reason="")
    through = [state(k, cx - 0.5 + 0.05 * k, cy) for k in range(21)]        # right through the first cone
    beside = [dataclasses.replace(s, y_m=cy + 1.0) for s in through]        # a metre beside it
    spec = dataclasses.asdict(world.spec)
    hit = TrialCut(0, 1, "goal_line", {"robot/state": beside, "robot/truth": through,
                                       "robot/ultrasonic": [], "wheel/state": []}, world=spec)
    assert drive_metrics(hit)["obstacles_hit_pct"] > 0          # the truth went through a cone
    reported_only = TrialCut(0, 1, "goal_line", {"robot/state": beside, "robot/ultrasonic": [],
                                                 "wheel/state": []}, world=spec)
    assert drive_metrics(reported_only)["obstacles_hit_pct"] == 0   # a real robot: its report only
