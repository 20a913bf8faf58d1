"""Multi-host teleop in network namespaces: operator station, compute host, robot
host and a router, joined by veth pairs to a bridge in the router's namespace, with
mutual TLS and the access-control policy. Cutting the operator's link stops the
robot within 0.5 s; restoring it resumes driving. Skipped where namespaces are
unavailable (not root, no ``ip netns``)."""

import json
import os
import shutil
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest
import yaml

from lbg_net.ops import netns
from lbg_net.security.certs import init_dev_pki

REPO = Path(__file__).resolve().parents[2]
CUT_DEADLINE_S = 0.5

ok, why = netns.available()
pytestmark = [pytest.mark.slow, pytest.mark.netns,
              pytest.mark.skipif(not ok, reason=f"network namespaces unavailable: {why}")]


class Lines:
    """Collects a child's stdout lines with arrival times."""

    def __init__(self, proc):
        self.proc = proc
        self.items: list[tuple[float, str]] = []
        threading.Thread(target=self._read, daemon=True).start()

    def _read(self):
        for line in self.proc.stdout:
            self.items.append((time.monotonic(), line.rstrip("\n")))

    def wait_for(self, pred, timeout_s):
        deadline = time.monotonic() + timeout_s
        seen = 0
        while time.monotonic() < deadline:
            items = self.items
            for t, line in items[seen:]:
                if pred(t, line):
                    return t, line
            seen = len(items)
            time.sleep(0.01)
        return None


def _state(line):
    """A robot state printed by the observer, or None for any other line."""
    if not line.startswith("{"):
        return None
    d = json.loads(line)
    return d if "stamp_s" in d else None


def _states(lines: Lines):
    for _, line in list(lines.items):
        d = _state(line)
        if d is not None:
            yield d


def _driving_after(lines, t0, timeout_s):
    def pred(t, line):
        d = _state(line)
        return d is not None and d["stamp_s"] >= t0 and not d["stop_reason"] and abs(d["linear_m_s"]) > 0.05
    return lines.wait_for(pred, timeout_s)


def _stopped_after(lines, t0, timeout_s):
    def pred(t, line):
        d = _state(line)
        return d is not None and d["stamp_s"] >= t0 and bool(d["stop_reason"])
    hit = lines.wait_for(pred, timeout_s)
    return None if hit is None else _state(hit[1])


@pytest.fixture
def tree(tmp_path):
    """configs/{multihost,security,worlds} copied, with a fresh PKI in security/pki."""
    for sub in ("multihost", "security", "worlds"):
        shutil.copytree(REPO / "configs" / sub, tmp_path / sub)
    init_dev_pki(tmp_path / "security" / "pki")
    # an observer on the robot host: the monitor identity (subscribe-only in the policy)
    robot = yaml.safe_load((tmp_path / "multihost" / "robot.yaml").read_text())
    robot["session"]["tls"]["cert"] = "../security/pki/monitor.crt"
    robot["session"]["tls"]["key"] = "../security/pki/monitor.key"
    (tmp_path / "multihost" / "monitor.yaml").write_text(yaml.safe_dump(robot))
    return tmp_path


def test_operator_link_cut_stops_robot_and_restore_resumes(tree):
    procs = []
    net = netns.Network(f"{os.getpid() % 10000}", ("operator", "compute", "robot"))
    env = dict(os.environ, PYTHONUNBUFFERED="1")

    def spawn(host, argv):
        p = subprocess.Popen(net.exec_argv(host, argv), stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
                             text=True, env=env)
        procs.append(p)
        return Lines(p)

    py = [sys.executable, "-m"]
    mh = tree / "multihost"
    with net:
        try:
            router = spawn("router", py + ["lbg_net.cli", "router", str(mh / "router.yaml")])
            assert router.wait_for(lambda t, l: "listening on" in l, 20), router.items
            robot = spawn("robot", py + ["lbg_net.cli", "launch", str(mh / "robot.yaml"), "--only", "robot"])
            spawn("compute", py + ["lbg_net.cli", "launch", str(mh / "compute.yaml"), "--only", "guidance"])
            operator = spawn("operator", py + ["lbg_net.cli", "launch", str(mh / "operator.yaml"),
                                               "--only", "wheel", "teleop"])
            observer = spawn("robot", py + ["lbg_net.ops.faults", "observe", str(mh / "monitor.yaml")])
            assert _driving_after(observer, 0.0, 60), (observer.items[-5:], operator.items[-20:])
            time.sleep(1.0)

            t_cut = time.monotonic()
            net.cut("operator")
            stopped = _stopped_after(observer, t_cut, 12)
            assert stopped is not None, (t_cut, observer.items[-3:], robot.items[-10:], router.items[-10:])
            stop_after, reason = stopped["stamp_s"] - t_cut, stopped["stop_reason"]
            print(f"\nmulti-host: robot stopped {stop_after * 1e3:.0f} ms after the cut ({reason})")
            assert stop_after <= CUT_DEADLINE_S
            time.sleep(1.0)
            assert all(s["stop_reason"] for s in _states(observer) if s["stamp_s"] > t_cut + CUT_DEADLINE_S)

            t_restore = time.monotonic()
            net.restore("operator")
            resumed = _driving_after(observer, t_restore, 30)
            assert resumed is not None, operator.items[-20:]
            print(f"multi-host: driving resumed {resumed[0] - t_restore:.2f} s after the link came back")
        finally:
            for p in reversed(procs):
                if p.poll() is None:
                    p.terminate()
            for p in procs:
                try:
                    p.wait(8)
                except subprocess.TimeoutExpired:
                    p.kill()
                    p.wait()
