"""`lbg-net list | echo | hz | status` against a live rig on loopback zenoh (a listener
standing in for the launcher's hub, announced through the runtime file as the launcher
does), their errors when nothing runs or a key is unknown, and (slow) against a setup
launched as processes, found with no options."""

from __future__ import annotations

import json
import threading
import time

import pytest

from lbg_net.bus import messages as m
from lbg_net.bus.discovery import RUNTIME_ENV, remove_hub, write_hub
from lbg_net.bus.transport import Bus, open_session
from lbg_net.cli import main
from lbg_net.testing import connector_config, listener_config

RATE_HZ = 500.0


class LiveRig:
    """A 'wheel' service: liveliness token, wheel state at 500 Hz, health at 2 Hz."""

    def __init__(self):
        cfg, self.endpoint = listener_config()
        self.hub = open_session(cfg)
        self.bus = Bus(open_session(connector_config(self.endpoint)), "rig1")
        self.bus.declare_alive("wheel")
        self.stop = threading.Event()
        self.thread = threading.Thread(target=self._run, daemon=True)
        self.thread.start()

    def _run(self):
        state, health = self.bus.publisher(m.WHEEL_STATE), self.bus.publisher(m.health_topic("wheel"))
        t0 = time.monotonic()
        i = 0
        while not self.stop.is_set():
            now = time.monotonic()
            state.put(m.WheelPedalState(seq=i, stamp_s=now, steer_rad=0.001 * (i % 1000), steer_rate_rad_s=0.0,
                                        pedal_rad=0.1, pedal_rate_rad_s=0.0, steer_torque_nm=0.0,
                                        pedal_torque_nm=0.0, fault=0))
            if i % 250 == 0:
                health.put(m.Health(seq=i // 250, stamp_s=now, service="wheel", state="running", rate_hz=RATE_HZ,
                                    cycles=i, late_cycles=0, max_late_s=1e-4, p99_late_s=5e-5, rejected={},
                                    detail="sim driver"))
            i += 1
            time.sleep(max(0.0, t0 + i / RATE_HZ - time.monotonic()))

    def close(self):
        self.stop.set()
        self.thread.join(5)
        self.bus.close()
        self.hub.close()


@pytest.fixture
def runtime(tmp_path, monkeypatch):
    monkeypatch.setenv(RUNTIME_ENV, str(tmp_path / "run"))
    monkeypatch.delenv("LBG_ZENOH_HUB", raising=False)
    return tmp_path / "run"


@pytest.fixture
def live(runtime):
    rig = LiveRig()
    path = write_hub("rig1", rig.endpoint, "test-setup.yaml")  # what the launcher writes
    time.sleep(0.5)
    yield rig
    remove_hub(path)
    rig.close()


def test_list_finds_the_running_setup_by_itself(live, capsys):
    sent = []
    live.bus.subscriber(m.WHEEL_STATE, lambda s: sent.append(s.stamp_s))
    assert main(["list", "--window", "1.5"]) == 0
    out = capsys.readouterr().out
    assert f"rig rig1 (hub {live.endpoint} of launcher pid" in out and "1 services alive" in out
    row = next(line for line in out.splitlines() if line.startswith("wheel "))
    assert "running" in row and " 500 " in row and "sim driver" in row
    topic = next(line for line in out.splitlines() if line.startswith("lbg/rig1/wheel/state"))
    hz = float(topic.split()[1])
    # list counts arrivals over its own window: against what the publisher achieved meanwhile
    # (its own stamps), not 500 Hz, with the publisher's ceiling above
    achieved = _put_rate(list(sent))
    assert 0.7 * achieved < hz < 1.2 * RATE_HZ, (hz, achieved)
    assert "application/msgpack;lbg.WheelPedalState" in topic


def test_echo_prints_decoded_messages(live, capsys):
    assert main(["echo", "wheel/state", "--count", "20", "--json"]) == 0
    lines = [json.loads(line) for line in capsys.readouterr().out.splitlines()]
    assert len(lines) == 20 and {d["key"] for d in lines} == {"lbg/rig1/wheel/state"}
    seqs = [d["seq"] for d in lines]
    assert seqs == sorted(seqs) and len(set(seqs)) == 20
    assert all(d["pedal_rad"] == 0.1 and d["steer_rad"] == 0.001 * (d["seq"] % 1000) for d in lines)
    assert main(["echo", "wheel/state", "--count", "3", "--fields", "seq", "pedal_rad"]) == 0
    plain = capsys.readouterr().out.splitlines()
    assert len(plain) == 3 and all(line.split()[1:] == [line.split()[1], "pedal_rad=0.1"] for line in plain)
    assert all(line.split()[1].startswith("seq=") for line in plain)


def _put_rate(stamps: list[float]) -> float:
    """The rate the publisher achieved, from its own stamps (a busy host's rate, not RATE_HZ)."""
    return (len(stamps) - 1) / (stamps[-1] - stamps[0])


def test_hz_measures_the_publisher_rate(live, capsys):
    sent = []  # the publisher's own stamps of what it put while hz ran
    live.bus.subscriber(m.WHEEL_STATE, lambda s: sent.append(s.stamp_s))
    assert main(["hz", "wheel/state", "--duration", "2.6", "--window", "2"]) == 0
    lines = [line for line in capsys.readouterr().out.splitlines() if "Hz" in line]
    assert len(lines) >= 2
    rate = float(lines[-1].split(": ")[1].split()[0])
    mean_ms = float(lines[-1].split("mean ")[1].split()[0])
    # hz times the puts (HLC stamps), so it reports what the publisher achieved, whatever the
    # host let it do; the publisher keeps its 500 Hz ceiling (how close a loaded host keeps
    # it to 500 Hz, no bench measures: bench/bench_introspect.py measures the tools' CPU)
    achieved = _put_rate(list(sent))
    assert 0.9 * achieved < rate < 1.1 * achieved and rate < 1.2 * RATE_HZ, (rate, achieved)
    assert mean_ms == pytest.approx(1e3 / rate, rel=0.01)


def test_status_prints_the_health_table(live, capsys):
    assert main(["status", "--once"]) == 0
    out = capsys.readouterr().out
    row = next(line for line in out.splitlines() if line.startswith("wheel "))
    assert row.split()[1:4] == ["yes", "running", "500"]


def test_nothing_running_is_a_clear_error(runtime, capsys):
    assert main(["list"]) == 2
    err = capsys.readouterr().err
    assert "lbg-net list: nothing is running" in err and "lbg-net launch" in err and "Traceback" not in err


def test_a_dead_launchers_file_is_ignored(runtime, capsys):
    import os
    import subprocess
    import sys

    path = write_hub("rig1", "tcp/127.0.0.1:9", "x.yaml")
    dead = subprocess.run([sys.executable, "-c", "import os; print(os.getpid())"], capture_output=True, text=True)
    data = json.loads(path.read_text())
    data["pid"] = int(dead.stdout)
    path.write_text(json.dumps(data))
    assert main(["status", "--once"]) == 2
    assert "nothing is running" in capsys.readouterr().err and not path.exists()
    assert os.getpid() != data["pid"]


def test_unknown_key_and_field_are_clear_errors(live, capsys):
    assert main(["echo", "wheel/stat"]) == 2
    err = capsys.readouterr().err
    assert "unknown key 'lbg/rig1/wheel/stat'" in err
    assert main(["hz", "nothing/here/*"]) == 2
    assert "matches no known key" in capsys.readouterr().err
    assert main(["echo", "wheel/state", "--fields", "speed"]) == 2
    assert "lbg.WheelPedalState has no field 'speed'" in capsys.readouterr().err


def test_an_unreachable_endpoint_is_a_clear_error(runtime, capsys):
    from lbg_net.ops.launch import free_port

    assert main(["list", "--connect", f"tcp/127.0.0.1:{free_port()}"]) == 2
    assert "cannot reach" in capsys.readouterr().err


@pytest.mark.slow
def test_tools_find_a_launched_setup(runtime, tmp_path):
    """sim_teleop launched as processes; `lbg-net list` and `echo` given no endpoint."""
    import subprocess
    import sys

    from lbg_net.ops.demo import shipped_config
    from lbg_net.ops.launch import Launcher

    launcher = Launcher(shipped_config("sim_teleop.yaml"), on_line=lambda n, l: None)
    launcher.start()
    try:
        assert len(list(runtime.glob(f"hub-{__import__('os').getpid()}-*.json"))) == 1
        def listed():
            out = subprocess.run([sys.executable, "-m", "lbg_net.cli", "list"], capture_output=True, text=True,
                                 timeout=60)
            assert out.returncode == 0, out.stderr
            rows = out.stdout.splitlines()
            return all(any(r.startswith(n + " ") and "running" in r for r in rows)
                       for n in ("wheel", "teleop", "robot", "guidance"))

        deadline = time.monotonic() + 90  # the services start (slowly on a loaded machine)
        while not listed():
            assert time.monotonic() < deadline, "not every service listed as running"
        echo = subprocess.run([sys.executable, "-m", "lbg_net.cli", "echo", "robot/state", "--count", "3"],
                              capture_output=True, text=True, timeout=60)
        assert echo.returncode == 0 and len(echo.stdout.splitlines()) == 3
    finally:
        launcher.stop()
    assert not list(runtime.glob("hub-*.json"))  # removed at stop


def test_launchers_of_one_process_each_announce_their_own_hub(runtime):
    """A study or a test runs several launchers in one process at once: their hub files
    must not share a name (one launcher's stop would remove the other's) or a temp file
    (two writers racing on one rename: a CI run saw FileNotFoundError)."""
    import threading

    from lbg_net.bus.discovery import running_hubs

    paths, errors = [], []

    def announce(i):
        try:
            paths.append(write_hub(f"rig{i}", f"tcp/127.0.0.1:{7000 + i}", "x.yaml"))
        except Exception as exc:  # noqa: BLE001
            errors.append(exc)

    threads = [threading.Thread(target=announce, args=(i,)) for i in range(16)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    assert not errors and len(set(paths)) == 16
    assert sorted(h.rig for h in running_hubs()) == sorted(f"rig{i}" for i in range(16))
    assert not list(runtime.glob("*.tmp"))
    remove_hub(paths[0])
    assert len(running_hubs()) == 15
