"""Fault injection on the running simulated teleop setup (multi-process, real Zenoh).

Small N here; bench/faults_inject.py runs N=100 of each kind for the pass figures."""

import signal
import time

import pytest

from lbg_net.ops.faults import FaultRig, RigOptions, RouterProcess
from lbg_net.ops.launch import free_port
from lbg_net.bus.messages import DRIVE, DriveCommand

pytestmark = pytest.mark.slow

ROBOT_DEADLINE_S = 0.3
FADE_DEADLINE_S = 0.020
N = 2


@pytest.fixture(scope="module")
def rig(tmp_path_factory):
    with FaultRig(tmp_path_factory.mktemp("faults"), RigOptions(lease_ms=200)) as r:
        assert r.wait_ready(60) is not None, r.log_tail()
        yield r


@pytest.mark.parametrize("service", ["teleop", "wheel"])
@pytest.mark.parametrize("sig", [signal.SIGKILL, signal.SIGSTOP])
def test_operator_side_fault_stops_the_robot(rig, service, sig):
    """As for the fade below, an injection during which the host starved the robot's
    loop (Injection.machine_stalled) is repeated, at most twice."""
    for _ in range(N):
        for _attempt in range(3):
            assert rig.wait_ready(30) is not None, rig.log_tail()
            time.sleep(0.3)
            inj = rig.inject(service, sig)
            rig.measure_robot_stop(inj)
            rig.recover(inj)
            assert inj.robot_stop_s is not None, (inj.describe(), rig.log_tail())
            assert inj.recovered_s is not None, (inj.describe(), rig.log_tail())
            if inj.robot_stop_s <= ROBOT_DEADLINE_S or not inj.machine_stalled:
                break
        assert inj.robot_stop_s <= ROBOT_DEADLINE_S, (inj.describe(), rig.log_tail())


@pytest.mark.parametrize("sig", [signal.SIGKILL, signal.SIGSTOP])
def test_guidance_fault_fades_the_force(rig, sig):
    """A 20 ms deadline on a loaded 2-core CI machine: an injection during which the
    host starved the processes (Injection.machine_stalled) is repeated, at most twice;
    bench/faults_inject.py reports raw counts."""
    for _ in range(N):
        for _attempt in range(3):
            assert rig.wait_ready(30, force=True) is not None, rig.log_tail()
            time.sleep(0.3)
            inj = rig.inject("guidance", sig)
            rig.measure_fade(inj)
            rig.recover(inj, force=True)
            assert inj.fade_s is not None, (inj.describe(), rig.log_tail())
            assert not inj.notes, inj.describe()
            assert inj.recovered_s is not None, (inj.describe(), rig.log_tail())
            if inj.fade_s <= FADE_DEADLINE_S or not (inj.machine_stalled or inj.unresolved(FADE_DEADLINE_S)):
                break
        assert inj.fade_s <= FADE_DEADLINE_S, inj.describe()


def test_robot_proxy_restart_starts_stopped_then_drives(rig):
    assert rig.wait_ready(30) is not None
    inj = rig.inject("robot", signal.SIGKILL)
    rig.recover(inj)
    assert inj.recovered_s is not None, rig.log_tail()
    fresh = [s for s in rig.observer.robot if s.stamp_s > inj.t_inject]
    assert fresh[0].stop_reason  # a new proxy never moves before it has a fresh command


def test_drive_flood_is_rate_limited_and_harmless(rig):
    """A client floods the drive key at 10x teleop's rate: the excess is dropped and
    counted, the robot's loop keeps time, driving continues."""
    assert rig.wait_ready(30) is not None
    key = DRIVE.key(rig.opts.rig)
    pub = rig.observer.bus.publisher(DRIVE)
    health0 = _robot_health(rig)
    t_end = time.monotonic() + 2.0
    sent, period, nxt = 0, 1.0 / 500.0, time.monotonic()
    while time.monotonic() < t_end:
        pub.put(DriveCommand(seq=sent, stamp_s=time.monotonic(), linear_m_s=0.2, angular_rad_s=0.0))
        sent += 1
        nxt += period
        time.sleep(max(0.0, nxt - time.monotonic()))
    time.sleep(1.2)
    health1 = _robot_health(rig)
    dropped = health1.rejected.get(f"{key}:rate", 0) - health0.rejected.get(f"{key}:rate", 0)
    # 500 + 50 Hz offered, 200 Hz allowed: about 700 of the ~1100 extra must be dropped
    assert 0.4 * sent < dropped < sent, (sent, dropped)
    # the robot's 50 Hz loop kept running through the flood (cycle count, not the 1 ms
    # lateness threshold, which a loaded CI host misses without any flood)
    cycles = health1.cycles - health0.cycles
    elapsed = health1.stamp_s - health0.stamp_s
    assert cycles >= 0.8 * 50.0 * elapsed, (cycles, elapsed)
    assert rig.wait_ready(10) is not None


def _robot_health(rig):
    from lbg_net.ops.fuzz import BusFuzzer

    fz = BusFuzzer(rig.observer.bus.session, rig.opts.rig)
    try:
        h = fz.wait_health("robot", 5.0)
        fz.health.clear()
        return fz.wait_health("robot", 5.0) or h
    finally:
        fz.close()


def test_router_restart_mid_run(tmp_path):
    """Services are clients of a router process; killing the router stops the robot at
    once (no router connection), restarting it resumes driving."""
    ep = f"tcp/127.0.0.1:{free_port()}"
    router = RouterProcess.plain(tmp_path / "router", ep, lease_ms=200)
    router.start()
    try:
        opts = RigOptions(rig="rr", lease_ms=200, topology="router", router_endpoint=ep)
        with FaultRig(tmp_path / "rig", opts) as rig:
            assert rig.wait_ready(60) is not None, rig.log_tail()
            for _ in range(2):
                t_kill = time.monotonic()
                router.kill()
                time.sleep(1.0)
                t_stop = rig.first_line_after(t_kill, "stopping robot")
                assert t_stop is not None and t_stop - t_kill <= ROBOT_DEADLINE_S, rig.log_tail()
                router.start()
                assert rig.wait_ready(30) is not None, rig.log_tail()
    finally:
        router.stop()


def test_peers_stop_and_resume_after_sigstop(tmp_path):
    """The peer layout (``mode: peer``, still supported; the shipped setups are clients
    of the hub, which the other tests here use): a hung wheel or teleop stops the robot
    within the deadline, and after SIGCONT the mesh re-forms and driving resumes."""
    with FaultRig(tmp_path, RigOptions(rig="peers", topology="peer")) as rig:
        assert rig.wait_ready(60) is not None, rig.log_tail()
        for service in ("wheel", "teleop"):
            for _attempt in range(3):
                assert rig.wait_ready(30) is not None, rig.log_tail()
                time.sleep(0.3)
                inj = rig.inject(service, signal.SIGSTOP)
                rig.measure_robot_stop(inj)
                rig.recover(inj)
                assert inj.robot_stop_s is not None and inj.recovered_s is not None, inj.describe()
                if inj.robot_stop_s <= ROBOT_DEADLINE_S or not inj.machine_stalled:
                    break
            assert inj.robot_stop_s <= ROBOT_DEADLINE_S, inj.describe()
            assert inj.stop_reason.startswith("operator station not alive"), inj.describe()
