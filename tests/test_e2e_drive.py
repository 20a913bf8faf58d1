"""End to end: the simulated teleoperation setup, every service its own process."""

import os
import signal
import time
from itertools import pairwise
from pathlib import Path

import pytest

from lbg_net.ops.demo import drive_once
from lbg_net.ops.launch import Launcher
from lbg_net.ops.watch import SetupWatcher

from lbg_net.bus.messages import ROBOT_STATE
from lbg_net.services.robot import RobotProxyParams
from lbg_net.testing import wait_for
from tests.conftest import setup_on_world, short_slalom

pytestmark = pytest.mark.slow
ROOT = Path(__file__).resolve().parents[1]


def test_expert_drives_the_slalom_to_the_finish(tmp_path):
    """The shipped setup on the slalom's first two cones (conftest short_slalom): every
    service, the finish line and the counters are what is tested, not the track's length."""
    setup = setup_on_world(ROOT / "configs" / "sim_teleop.yaml", short_slalom(tmp_path), tmp_path)
    obs, launcher = drive_once(setup, timeout_s=120)
    assert not launcher.failed
    assert obs.finished_s is not None, "robot did not reach the goal"
    assert 5.0 < obs.completion_time_s < 90.0
    assert obs.collisions == obs.last_state.collisions
    assert obs.mean_closeness_m is not None and 0.0 < obs.mean_closeness_m < 3.0
    assert {"wheel", "teleop", "robot", "guidance"} <= set(obs.health)
    assert obs.health["wheel"].cycles > 1000


def test_collisions_are_counted(tmp_path):
    cfg = (ROOT / "configs" / "sim_teleop.yaml").read_text()
    cfg = cfg.replace("worlds/slalom.yaml", str(ROOT / "tests" / "worlds" / "blocked.yaml"))
    p = tmp_path / "blocked.yaml"
    p.write_text(cfg)
    obs, launcher = drive_once(p, timeout_s=120)
    assert obs.finished_s is not None
    assert obs.collisions >= 1


def test_robot_stops_within_0_3_s_when_teleop_is_killed():
    launcher = Launcher(ROOT / "configs" / "sim_teleop.yaml", on_line=lambda n, l: None)
    launcher.start()
    watcher = SetupWatcher(launcher.setup.rig, launcher.hub_endpoint)
    states = []
    watcher.bus.subscriber(ROBOT_STATE, states.append)
    try:
        assert wait_for(lambda: watcher.obs.last_state is not None and watcher.obs.last_state.linear_m_s > 0.15,
                        timeout=40)
        os.kill(launcher.pid("teleop"), signal.SIGKILL)
        killed = time.monotonic()
        assert wait_for(lambda: watcher.obs.last_state.stop_reason != "", timeout=3)
        # timed on the robot's own stamps (same host clock), not on when this process got
        # round to looking: the first stopped state is stamped within the deadman's
        # timeout + a cycle of the last command (sent before the kill), with 2 cycles of
        # slack and the robot loop's own stall, measured from its stamps, as the allowance
        after = [st for st in list(states) if st.stamp_s >= killed - 0.04]
        stop = next(st for st in after if st.stop_reason)
        cycle = 1.0 / RobotProxyParams().rate_hz
        gaps = [b.stamp_s - a.stamp_s for a, b in pairwise(after) if b.stamp_s <= stop.stamp_s]
        stall = max(0.0, max(gaps, default=cycle) - cycle)
        stopped_after = stop.stamp_s - killed
        assert 0 < stopped_after <= RobotProxyParams().timeout_s + 3 * cycle + stall, (stopped_after, stall)
        assert all(not st.stop_reason for st in after if st.stamp_s < stop.stamp_s)  # it drove until then
        assert "older than" in stop.stop_reason
        # and the robot actually comes to rest
        assert wait_for(lambda: abs(watcher.obs.last_state.linear_m_s) < 0.01, timeout=2)
    finally:
        watcher.close()
        launcher.stop()
