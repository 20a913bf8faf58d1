"""The launcher with real processes on loopback."""

import os
import signal
import threading
import time

import pytest

from lbg_net.ops.launch import Launcher

from lbg_net.testing import wait_for

pytestmark = pytest.mark.slow


def two_services(tmp_path, restart="never"):
    p = tmp_path / "two.yaml"
    p.write_text(
        "rig: t\nservices:\n"
        f"  teleop: {{kind: teleop, restart: {restart}, max_restarts: 1, restart_delay_s: 0.1}}\n"
        "  guidance: {kind: wheel_guidance}\n"
    )
    return p


def test_reports_sigkilled_required_service_and_exits_nonzero(tmp_path):
    lines = []
    launcher = Launcher(two_services(tmp_path), on_line=lambda n, l: lines.append((n, l)))
    result = {}
    t = threading.Thread(target=lambda: result.setdefault("rc", launcher.run()))
    t.start()
    # both running (their SIGTERM handlers installed) before the fault is injected
    assert wait_for(lambda: all(any(f"running ({k})" in l for _, l in lines) for k in ("teleop", "wheel_guidance")),
                    timeout=30)
    os.kill(launcher.pid("teleop"), signal.SIGKILL)
    t.join(20)
    assert not t.is_alive()
    assert result["rc"] == 1
    assert "service teleop killed by SIGKILL" in launcher.events
    assert launcher.failed == ["teleop"]
    # the other service was stopped cleanly by the launcher (SIGTERM -> exit 0)
    guidance = next(c for c in launcher.children if c.name == "guidance")
    assert guidance.exit_codes == [0]
    assert any(n == "guidance" for n, _ in lines)  # logs forwarded with the service name


def test_restart_policy_restarts_then_gives_up(tmp_path):
    lines = []
    launcher = Launcher(two_services(tmp_path, restart="on-failure"), on_line=lambda n, l: lines.append(l))
    launcher.start()
    try:
        assert wait_for(lambda: launcher.poll() and sum("running (teleop)" in l for l in lines) == 1, timeout=20)
        first = launcher.pid("teleop")
        os.kill(first, signal.SIGKILL)
        assert wait_for(lambda: launcher.poll() and sum("running (teleop)" in l for l in lines) == 2, timeout=20)
        assert launcher.pid("teleop") != first
        assert "restarting teleop (1/1)" in launcher.events
        os.kill(launcher.pid("teleop"), signal.SIGKILL)
        assert wait_for(lambda: not launcher.poll() or launcher.failed, timeout=20)
        assert launcher.failed == ["teleop"]
    finally:
        launcher.stop()


def test_duration_stops_everything_cleanly(tmp_path):
    launcher = Launcher(two_services(tmp_path), duration_s=1.5, on_line=lambda n, l: None)
    t0 = time.monotonic()
    assert launcher.run() == 0
    assert time.monotonic() - t0 < 15
    assert all(c.exit_codes == [0] for c in launcher.children)


def test_services_stop_when_the_launcher_is_sigkilled(tmp_path):
    """A SIGKILLed launcher cannot stop its children: they notice they are orphaned."""
    import subprocess
    import sys
    from pathlib import Path

    code = ("import sys; from lbg_net.ops.launch import Launcher; "
            "sys.exit(Launcher(sys.argv[1], on_line=lambda n, l: print(n, l, flush=True)).run())")
    proc = subprocess.Popen([sys.executable, "-c", code, str(two_services(tmp_path))], stdout=subprocess.PIPE,
                            text=True)
    children: list[int] = []
    try:
        seen = []
        for line in proc.stdout:
            seen.append(line)
            if sum("running (" in s for s in seen) == 2:
                break
        tasks = Path(f"/proc/{proc.pid}/task")
        children = [int(c) for t in tasks.iterdir() for c in (t / "children").read_text().split()]
        assert len(children) == 2
        proc.kill()
        proc.wait(5)
        assert wait_for(lambda: not any(Path(f"/proc/{c}").exists() and
                                        "zombie" not in Path(f"/proc/{c}/status").read_text()
                                        for c in children), timeout=10)
    finally:
        for c in children:
            try:
                os.kill(c, signal.SIGKILL)
            except ProcessLookupError:
                pass
        if proc.poll() is None:
            proc.kill()


def test_client_setup_routes_through_the_hub_at_realtime_priority(tmp_path):
    """Clients cannot reach each other but through the hub: health from both services
    arriving at a third client proves the routing; the hub's threads run at the
    setup's SCHED_FIFO priority while it runs and at normal scheduling after."""
    from lbg_net.bus.config import SessionConfig
    from lbg_net.bus.transport import open_session

    p = tmp_path / "clients.yaml"
    p.write_text(
        "rig: t\nsession: {mode: client, listen: [], multicast: false}\nhub_realtime_priority: 12\n"
        "services:\n  teleop: {kind: teleop}\n  guidance: {kind: wheel_guidance}\n"
    )
    launcher = Launcher(p, on_line=lambda n, l: None)
    launcher.start()
    seen = set()
    session = None
    try:
        assert any(e.startswith("hub (Zenoh router) at tcp/127.0.0.1:") for e in launcher.events)
        session = open_session(SessionConfig(mode="client", listen=(), connect=(launcher.hub_endpoint,)))
        session.declare_subscriber("lbg/t/*/health", lambda s: seen.add(str(s.key_expr).split("/")[2]))
        assert wait_for(lambda: launcher.poll() and seen >= {"teleop", "guidance"}, timeout=20), seen
        boost = launcher.hub_boost
        if boost._refused:
            pytest.skip("SCHED_FIFO not permitted here")
        raised = set(boost.raised)
        assert raised, "no Zenoh thread raised"
        alive = 0
        for tid in raised:
            policy = _policy(tid)
            if policy is None:
                continue  # zenoh ended that worker since it was raised
            alive += 1
            assert policy == (os.SCHED_FIFO, 12)
        assert alive, "every raised thread is gone"
    finally:
        if session is not None:
            session.close()
        launcher.stop()
    assert all(_policy(tid) in (None, (os.SCHED_OTHER, 0)) for tid in raised)


def _policy(tid: int) -> tuple[int, int] | None:
    """(scheduling policy, priority) of a thread of this process, None once it has exited."""
    try:
        return os.sched_getscheduler(tid), os.sched_getparam(tid).sched_priority
    except ProcessLookupError:
        return None
