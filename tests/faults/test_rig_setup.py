"""The fault setup measures what ships: its session and safety parameters follow
configs/sim_teleop.yaml unless a test overrides them (fast, no processes)."""

from pathlib import Path

import pytest
import yaml

from lbg_net.services import load_setup
from lbg_net.ops.faults import Injection, RigOptions, _loop_gaps, resolve_options, shipped_options, write_setup
from lbg_net.bus.messages import WheelPedalState
from lbg_net.services.robot import RobotProxyParams

SHIPPED = Path(__file__).resolve().parents[2] / "configs" / "sim_teleop.yaml"


def test_fault_setup_copies_the_shipped_session_and_safety_parameters(tmp_path):
    shipped = yaml.safe_load(SHIPPED.read_text())
    setup = load_setup(write_setup(tmp_path, RigOptions()))
    assert setup.session.mode == shipped["session"]["mode"]
    assert setup.hub == shipped.get("hub", True)
    wheel, robot = shipped["services"]["wheel"]["params"], shipped["services"]["robot"]["params"]
    written = yaml.safe_load((tmp_path / "faults_setup.yaml").read_text())["services"]
    assert written["wheel"]["params"]["realtime_priority"] == wheel.get("realtime_priority", 0)
    assert written["robot"]["params"]["timeout_s"] == robot["timeout_s"]
    assert "realtime_priority" not in written["robot"]["params"]  # the proxy's own default, as shipped


def test_overrides_win_over_the_shipped_values(tmp_path):
    opts = resolve_options(RigOptions(lease_ms=500, topology="client", fade_s=0.02, realtime_priority=0))
    assert (opts.lease_ms, opts.topology, opts.fade_s, opts.realtime_priority) == (500, "client", 0.02, 0)
    setup = load_setup(write_setup(tmp_path, opts))
    assert setup.session.mode == "client" and setup.session.listen == () and setup.hub
    assert setup.session.lease_ms == 500


def test_shipped_options_read_a_client_setup(tmp_path):
    path = tmp_path / "setup.yaml"
    path.write_text(yaml.safe_dump({"rig": "r", "session": {"mode": "client", "lease_ms": 150},
                                    "services": {"w": {"kind": "wheel", "params": {"fade_s": 0.005}}}}))
    got = shipped_options(path)
    assert got["topology"] == "client" and got["lease_ms"] == 150 and got["fade_s"] == 0.005
    assert got["robot_timeout_s"] == RobotProxyParams().timeout_s


def test_unknown_topology_and_router_without_endpoint_rejected():
    with pytest.raises(ValueError, match="topology"):
        resolve_options(RigOptions(topology="mesh"))
    with pytest.raises(ValueError, match="router_endpoint"):
        resolve_options(RigOptions(topology="router"))


def _state(seq, stamp):
    return WheelPedalState(seq=seq, stamp_s=stamp, steer_rad=0.0, steer_rate_rad_s=0.0, pedal_rad=0.0,
                           pedal_rate_rad_s=0.0, steer_torque_nm=0.0, pedal_torque_nm=0.0, fault=0)


def test_loop_gaps_tell_a_stalled_loop_from_lost_messages():
    # seq 1-2 2 ms apart, 2-3 a 30 ms stall, then 3 states lost (4, 5, 6)
    states = [_state(1, 0.000), _state(2, 0.002), _state(3, 0.032), _state(7, 0.040)]
    stall, lost = _loop_gaps(states)
    assert stall == pytest.approx(0.030) and lost == 3


def test_machine_stalled_reads_the_loop_figures():
    fine = Injection("guidance", "SIGKILL", 0.0, last_command_age_s=0.01, servo_gap_s=0.002)
    assert not fine.machine_stalled
    assert Injection("guidance", "SIGKILL", 0.0, last_command_age_s=0.01, servo_gap_s=0.04).machine_stalled
    assert Injection("wheel", "SIGSTOP", 0.0, robot_gap_s=0.1).machine_stalled
    assert not Injection("wheel", "SIGSTOP", 0.0, robot_gap_s=0.02).machine_stalled


def test_robot_proxy_realtime_priority_validated():
    assert RobotProxyParams().realtime_priority > 0  # the proxy owns the robot's safety: real-time by default
    with pytest.raises(ValueError, match="realtime_priority"):
        RobotProxyParams(realtime_priority=120)


def test_a_miss_inside_states_the_observer_lost_is_unresolved_not_timed():
    # the last driving state seen 0.1 s after the fault, then 40 states lost, first stop seen at 0.9 s
    lost = Injection("teleop", "SIGKILL", 0.0, robot_stop_s=0.9, stop_gap_lost=40, robot_last_driving_s=0.1)
    assert lost.unresolved(0.3)
    assert not Injection("teleop", "SIGKILL", 0.0, robot_stop_s=0.9, robot_last_driving_s=0.88).unresolved(0.3)
    fade = Injection("guidance", "SIGSTOP", 0.0, fade_s=0.03, fade_gap_lost=11, fade_last_force_s=0.008)
    assert fade.unresolved(0.02) and not fade.unresolved(0.05)
