"""Fault injection on the running simulated teleop setup (multi-process, real Zenoh).

Small N here; bench/faults_inject.py runs N=100 of each kind for the pass figures."""

import signal
import time

import pytest

from lbg_net.ops.faults import FaultRig, RigOptions, RouterProcess
from lbg_net.ops.launch import free_port
from lbg_net.bus.messages import DRIVE, DriveCommand, Health, decode
from lbg_net.services.robot import RobotProxyParams
from lbg_net.testing import wait_for

pytestmark = pytest.mark.slow

N = 2
#: the router test's bound, timed on when the robot's log line reaches this process (no robot
#: state crosses a dead router, so no stall of its loop can be measured): not yet contract-derived
ROBOT_DEADLINE_S = 0.3


def _allowed(contract_s: float, cycle_s: float, longest_cycle_s: float | None) -> float:
    """What a deadline may take on a busy host: the contract, 3 cycles of the acting
    loop, and that loop's own stall (its longest cycle beyond one, from its stamps:
    Injection.robot_gap_s / servo_gap_s). The tight figures: bench/faults_inject.py."""
    stall = max(0.0, (cycle_s if longest_cycle_s is None else longest_cycle_s) - cycle_s)
    return contract_s + 3 * cycle_s + stall


def _robot_stop_allowed(rig, inj) -> float:
    """The deadman's timeout_s (a teleop fault; a wheel fault is noticed by its lease,
    which is shorter), on the proxy's 50 Hz loop."""
    contract = max(rig.opts.robot_timeout_s, rig.opts.lease_ms / 1e3)
    return _allowed(contract, 1.0 / RobotProxyParams().rate_hz, inj.robot_gap_s)


def _fade_allowed(rig, inj) -> float:
    """The wheel's fade_s after the last command's valid_until, on its 500 Hz servo loop."""
    return _allowed(rig.opts.fade_s, 1.0 / 500.0, inj.servo_gap_s)


@pytest.fixture(scope="module")
def rig(tmp_path_factory):
    with FaultRig(tmp_path_factory.mktemp("faults"), RigOptions(lease_ms=200)) as r:
        assert r.wait_ready(60) is not None, r.log_tail()
        yield r


@pytest.mark.parametrize("service", ["teleop", "wheel"])
@pytest.mark.parametrize("sig", [signal.SIGKILL, signal.SIGSTOP])
def test_operator_side_fault_stops_the_robot(rig, service, sig):
    """The first stopped robot state is stamped (the proxy's clock) after the fault and
    within _robot_stop_allowed. An injection is repeated (at most twice) only when the
    observer lost the states around the stop, so the moment lies in that gap
    (Injection.unresolved): a gap in what it saw, not a slow host; or when the setup was
    not driving at the injection (Injection.not_ready: no valid test of the stop then)."""
    for _ in range(N):
        for _attempt in range(3):
            assert rig.wait_ready(30) is not None, rig.log_tail()
            time.sleep(0.3)
            inj = rig.inject(service, sig)
            rig.measure_robot_stop(inj)
            rig.recover(inj)
            assert inj.robot_stop_s is not None, (inj.describe(), rig.log_tail())
            assert inj.recovered_s is not None, (inj.describe(), rig.log_tail())
            allowed = _robot_stop_allowed(rig, inj)
            if not inj.not_ready and not inj.unresolved(allowed):
                break
        assert not inj.not_ready, ("never ready at an injection", inj.describe(), rig.log_tail())
        assert 0 < inj.robot_stop_s <= allowed, (allowed, inj.describe(), rig.log_tail())


@pytest.mark.parametrize("sig", [signal.SIGKILL, signal.SIGSTOP])
def test_guidance_fault_fades_the_force(rig, sig):
    """The first zero-torque wheel state is stamped (the wheel's clock) within
    _fade_allowed of the last command's valid_until; repeated (at most twice) only
    when the observer lost the states around the zero (Injection.unresolved) or the
    setup was not rendering a fresh force at the injection (Injection.not_ready: a
    loaded host had already broken the route, so the fade was not what was tested).
    bench/faults_inject.py reports the raw figures against 20 ms."""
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
            allowed = _fade_allowed(rig, inj)
            if not inj.not_ready and not inj.unresolved(allowed):
                break
        assert not inj.not_ready, ("never ready at an injection", inj.describe(), rig.log_tail())
        assert inj.fade_s <= allowed, (allowed, inj.describe())


def test_robot_proxy_restart_starts_stopped_then_drives(rig):
    assert rig.wait_ready(30) is not None
    inj = rig.inject("robot", signal.SIGKILL)
    rig.recover(inj)
    assert inj.recovered_s is not None, rig.log_tail()
    # the new proxy's states, by identity: it numbers its states afresh, so they are the run
    # after the last fall of seq among the states stamped since the kill (the polled halt
    # time may come after the new proxy's first states on a loaded host); copied under the
    # observer's lock (its bus thread appends meanwhile)
    since = [s for _, s in rig.observer.robot_since(inj.t_inject)]
    falls = [i for i in range(1, len(since)) if since[i].seq < since[i - 1].seq]
    fresh = since[falls[-1]:] if falls else since
    assert fresh, "no state of the new proxy"
    assert fresh[0].stop_reason, fresh[0]  # a new proxy never moves before it has a fresh command


def test_drive_flood_is_rate_limited_and_harmless(rig):
    """A client floods the drive key at 10x teleop's rate: the excess is dropped and
    counted, the robot's loop keeps running and driving, driving continues after it.

    Counted between two robot healths: h0 arrived before the flood began; h1 counts a
    malformed marker put after the flood on the same publisher (one publisher's samples
    arrive in order), so every flood sample reached the robot before h1's snapshot. The
    robot's token bucket admits at most rate x span + burst of what arrived in between."""
    assert rig.wait_ready(30) is not None
    key = DRIVE.key(rig.opts.rig)
    rate, malformed = f"{key}:rate", f"{key}:malformed"
    healths: list[tuple[float, Health]] = []  # (arrival here, health)
    hsub = rig.observer.bus.session.declare_subscriber(
        f"lbg/{rig.opts.rig}/robot/health",
        lambda sample: healths.append((time.monotonic(), decode(sample.payload.to_bytes(), Health))))
    try:
        assert wait_for(lambda: healths, timeout=30)
        h0 = healths[-1][1]
        pub = rig.observer.bus.publisher(DRIVE)
        t_start = time.monotonic()
        t_end = t_start + 2.0
        sent, period, nxt = 0, 1.0 / 500.0, time.monotonic()
        while time.monotonic() < t_end:
            pub.put(DriveCommand(seq=sent, stamp_s=time.monotonic(), linear_m_s=0.2, angular_rad_s=0.0))
            sent += 1
            nxt += period
            time.sleep(max(0.0, nxt - time.monotonic()))
        markers = 0

        def marked():
            nonlocal markers
            got = [(rx, h) for rx, h in list(healths) if h.rejected.get(malformed, 0) > h0.rejected.get(malformed, 0)]
            if got:
                return got[0]
            pub.put_bytes(b"\xc1")  # never valid msgpack: counted as malformed, or as rate if over the limit
            markers += 1
            return None

        assert wait_for(marked, timeout=30, period=0.05), (markers, healths[-1])
        rx1, h1 = marked()
    finally:
        hsub.undeclare()
    span = rx1 - h0.stamp_s  # h1's snapshot is taken before it arrives here
    params = RobotProxyParams(drive_max_rate_hz=rig.opts.drive_max_rate_hz)
    burst = max(2.0, 0.1 * params.drive_max_rate_hz)  # lbg_net.bus.ratelimit.RateLimiter's default
    admitted_max = params.drive_max_rate_hz * span + burst
    arrived_min = sent + h1.rejected.get(malformed, 0) - h0.rejected.get(malformed, 0)
    teleop_max = params.rate_hz * span + 1  # teleop's 50 Hz loop never runs faster
    dropped = h1.rejected.get(rate, 0) - h0.rejected.get(rate, 0)
    assert arrived_min - admitted_max <= dropped <= sent + markers + teleop_max, (sent, markers, dropped, span)
    # the robot's loop kept running and driving through the flood (its stamped states;
    # how close to 50 Hz a loaded host keeps it is the bench's to measure)
    during = [st for _, st in rig.observer.robot_since(t_start) if st.stamp_s <= t_end]
    assert during and not any(st.stop_reason for st in during), during[-1:]
    cycles = h1.cycles - h0.cycles
    assert 0 < cycles <= params.rate_hz * (h1.stamp_s - h0.stamp_s) + 1, (cycles, h1.stamp_s - h0.stamp_s)
    assert rig.wait_ready(30) is not None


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
                assert wait_for(lambda: rig.first_line_after(t_kill, "stopping robot") is not None, timeout=30)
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
                allowed = _robot_stop_allowed(rig, inj)
                if not inj.unresolved(allowed):
                    break
            assert 0 < inj.robot_stop_s <= allowed, (allowed, inj.describe())
            assert inj.stop_reason.startswith("operator station not alive"), inj.describe()
