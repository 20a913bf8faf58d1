"""E-stop on a launched simulated rig, every service its own process: wheel/pedal
(compiled servo, simulated expert driving), teleop, robot proxy (simulated robot),
stylus (compiled servo), guidance commands from this test so torque and force are
non-zero before the stop.

`lbg-net estop --hold` engages -> the robot's commanded speed, the wheel and pedal
torques and the stylus force are zero in the first messages after the engage's stamp
(latency measured stamp to stamp, printed); the holder killed with SIGKILL -> still
latched; 100 unauthorised releases -> still latched, refused and counted in every
output service's health; malformed e-stop bytes -> counted, no crash;
`lbg-net estop --release` -> outputs resume. Then a few engage/release cycles from
this process for the latency figures."""

from __future__ import annotations

import os
import signal
import statistics
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest
import yaml

from lbg_net.bus import messages as m
from lbg_net.bus.config import SessionConfig
from lbg_net.bus.estop_auth import make_release
from lbg_net.bus.estop import RELEASE_MAX_RATE_HZ
from lbg_net.bus.transport import Bus, open_session
from lbg_net.ops.launch import Launcher
from lbg_net.security.certs import init_dev_pki
from lbg_net.testing import wait_for
from tests.estop.test_latch import bad_releases

pytestmark = pytest.mark.slow
ROOT = Path(__file__).resolve().parents[2]
RIG = "rig1"
OUTPUTS = ("robot", "wheel", "phantom", "teleop")


def _setup(tmp_path: Path, ca: Path) -> Path:
    estop = {"ca": str(ca)}
    world = str(ROOT / "configs" / "worlds" / "slalom.yaml")
    cfg = {
        "rig": RIG,
        "session": {"mode": "client", "listen": [], "multicast": False},
        "services": {
            "wheel": {"kind": "wheel", "driver": "sim",
                      "params": {"rate_hz": 500, "operator": {"skill": "expert", "seed": 1, "world": world},
                                 "estop": estop}},
            "teleop": {"kind": "teleop", "params": {"estop": estop}},
            "robot": {"kind": "robot", "driver": "sim", "params": {"timeout_s": 0.25, "estop": estop},
                      "device": {"world": world}},
            "phantom": {"kind": "phantom", "driver": "sim", "params": {"rate_hz": 1000, "publish_every": 2,
                                                                        "estop": estop}},
        },
    }
    path = tmp_path / "estop_rig.yaml"
    path.write_text(yaml.safe_dump(cfg))
    return path


class Outputs:
    """Every output message with the local time it arrived, and the engages seen."""

    def __init__(self, bus: Bus):
        self.lock = threading.Lock()
        self.wheel: list[m.WheelPedalState] = []
        self.stylus: list[m.StylusState] = []
        self.robot: list[m.RobotState] = []
        self.engages: list[m.EstopEngage] = []
        self.health: dict[str, m.Health] = {}
        bus.subscriber(m.WHEEL_STATE, self._keep(self.wheel))
        bus.subscriber(m.STYLUS_STATE, self._keep(self.stylus))
        bus.subscriber(m.ROBOT_STATE, self._keep(self.robot))
        bus.subscriber(m.ESTOP_ENGAGE, self._keep(self.engages))
        for seg in OUTPUTS:
            bus.subscriber(m.health_topic(seg), self._on_health)

    def _keep(self, into: list):
        def on(msg) -> None:
            with self.lock:
                into.append(msg)
        return on

    def _on_health(self, h: m.Health) -> None:
        self.health[h.service] = h

    def after(self, stamp: float) -> dict[str, list]:
        with self.lock:
            return {"wheel": [s for s in self.wheel if s.stamp_s >= stamp],
                    "stylus": [s for s in self.stylus if s.stamp_s >= stamp],
                    "robot": [s for s in self.robot if s.stamp_s >= stamp]}


def wheel_zero(s: m.WheelPedalState) -> bool:
    return s.steer_torque_nm == 0.0 and s.pedal_torque_nm == 0.0


def stylus_zero(s: m.StylusState) -> bool:
    return not any(s.force_n)


def robot_zero(s: m.RobotState) -> bool:
    return s.stop_reason.startswith("e-stop")


ZERO = {"wheel": wheel_zero, "stylus": stylus_zero, "robot": robot_zero}


def latencies(out: Outputs, stamp: float) -> dict[str, float]:
    """Per output: stamp of its first zero message after ``stamp``, minus ``stamp`` (s)."""
    got = out.after(stamp)
    res = {}
    for name, msgs in got.items():
        first = next((s for s in msgs if ZERO[name](s)), None)
        res[name] = first.stamp_s - stamp if first is not None else float("inf")
    return res


def guidance(bus: Bus, stop: threading.Event) -> None:
    """Steer and stylus impedance commands at 50 Hz: non-zero torque and force."""
    steer, stylus = bus.publisher(m.IMPEDANCE_STEER), bus.publisher(m.IMPEDANCE_STYLUS)
    seq = 0
    while not stop.wait(0.02):
        now = time.monotonic()
        seq += 1
        steer.put(m.ImpedanceCommand(seq=seq, stamp_s=now, axis="steer", stiffness=20.0, damping=0.0,
                                     setpoint_rad=2.0, setpoint_rate_rad_s=0.0, force_limit=1.0,
                                     valid_until_s=now + 0.1))
        stylus.put(m.StylusImpedanceCommand(seq=seq, stamp_s=now, stiffness=100.0, damping=0.0, force_limit=2.0,
                                            valid_until_s=now + 0.1, path_m=(0.0, 0.05, 0.0, 0.05, 0.05, 0.0)))


def outputs_live(out: Outputs, since: float) -> bool:
    got = out.after(since)
    return (any(not wheel_zero(s) for s in got["wheel"]) and any(not stylus_zero(s) for s in got["stylus"])
            and any(s.stop_reason == "" for s in got["robot"]))   # the proxy passes drive commands on


def which_dead(out: Outputs, since: float) -> str:
    got = out.after(since)
    return (f"no live output since the release: wheel {sum(not wheel_zero(s) for s in got['wheel'])}/{len(got['wheel'])}, "
            f"stylus {sum(not stylus_zero(s) for s in got['stylus'])}/{len(got['stylus'])}, robot reasons "
            f"{sorted({s.stop_reason for s in got['robot']})}")


def cli(*args: str, endpoint: str, **kw):
    return [sys.executable, "-m", "lbg_net.cli", "estop", "--connect", endpoint, "--rig", RIG, *args]


def test_estop_latches_every_output_and_only_a_signed_release_lifts_it(tmp_path):
    pki = init_dev_pki(tmp_path / "pki", leaves={"experimenter": "experimenter.rig1", "operator": "operator.rig1"})
    rogue = init_dev_pki(tmp_path / "rogue", leaves={"experimenter": "experimenter.rig1"})
    launcher = Launcher(_setup(tmp_path, tmp_path / "pki" / "ca.crt"), on_line=lambda n, l: None)
    launcher.start()
    stop = threading.Event()
    bus = None
    holder = None
    guide = None
    try:
        bus = Bus(open_session(SessionConfig(mode="client", listen=(), connect=(launcher.hub_endpoint,))), RIG)
        out = Outputs(bus)
        guide = threading.Thread(target=guidance, args=(bus, stop), daemon=True)
        guide.start()
        t0 = time.monotonic()
        assert wait_for(lambda: outputs_live(out, t0), timeout=60), "the rig never produced output"

        # -- engage, held by a CLI process ------------------------------------------------
        holder = subprocess.Popen(cli("--hold", endpoint=launcher.hub_endpoint), stdout=subprocess.PIPE,
                                  stderr=subprocess.STDOUT, text=True)
        assert wait_for(lambda: out.engages, timeout=15), "no engage seen"
        stamp = out.engages[0].stamp_s
        assert wait_for(lambda: all(v < 1.0 for v in latencies(out, stamp).values()), timeout=3)
        first = latencies(out, stamp)
        time.sleep(0.3)
        # from the first zero message on, every output message is zero
        for name, msgs in out.after(stamp).items():
            zero_from = next(i for i, s in enumerate(msgs) if ZERO[name](s))
            assert all(ZERO[name](s) for s in msgs[zero_from:]), name

        os.kill(holder.pid, signal.SIGKILL)
        holder.wait(5)
        killed = time.monotonic()
        time.sleep(1.0)
        assert all(ZERO[name](s) for name, msgs in out.after(killed).items() for s in msgs)
        assert out.after(killed)["wheel"], "the wheel went silent"

        # -- 100 unauthorised releases, malformed bytes -----------------------------------
        # an old release (10 min ago) stands for a recorded one replayed
        used = make_release(RIG, pki["experimenter"].cert, pki["experimenter"].key, wall_time_s=time.time() - 600)
        rel = bus.publisher(m.ESTOP_RELEASE)
        attempts = bad_releases({"experimenter": pki["experimenter"], "operator": pki["operator"],
                                 "rogue": rogue["experimenter"]}, used, 100)
        for _, msg in attempts:
            rel.put(msg)
            time.sleep(1.5 / RELEASE_MAX_RATE_HZ)
        raw = bus.session.declare_publisher(m.ESTOP_RELEASE.key(RIG))
        for payload in (b"\xc1", b"\x93\xa3abc\x01\x02"):
            raw.put(payload)
            time.sleep(0.05)   # under the release key's rate limit, so both are decoded (and refused)
        bus.session.declare_publisher(m.ESTOP_ENGAGE.key(RIG)).put(b"\xff\x00")
        attacked = time.monotonic()

        def bad_bytes(h: m.Health) -> tuple[int, int]:
            """(release, engage) payloads dropped as undecodable (malformed, schema)."""
            return tuple(sum(n for k, n in h.rejected.items() if k.startswith(f"lbg/{RIG}/estop/{t}:")
                             and k.rsplit(":", 1)[1] in ("malformed", "schema")) for t in ("release", "engage"))

        def refused_everywhere() -> bool:
            hs = [out.health.get(s) for s in OUTPUTS]
            return all(h is not None and h.stamp_s > attacked and h.state == "estop"
                       and sum(n for k, n in h.rejected.items() if k.startswith("estop/release:")) == 100
                       and bad_bytes(h) == (2, 1) for h in hs)

        assert wait_for(refused_everywhere, timeout=5), {s: (h.state, {k: n for k, n in h.rejected.items() if "estop/release:" not in k or "lbg/" in k}) for s, h in out.health.items()}
        for s in OUTPUTS:
            h = out.health[s]
            assert "100 releases refused" in h.detail
        assert all(ZERO[name](s) for name, msgs in out.after(killed).items() for s in msgs)
        assert launcher.poll() and not launcher.failed

        # -- the signed release -------------------------------------------------------------
        released = time.monotonic()
        done = subprocess.run(cli("--release", "--pki", str(tmp_path / "pki"), "--identity", "experimenter",
                                  endpoint=launcher.hub_endpoint), capture_output=True, text=True, timeout=30)
        assert done.returncode == 0, done.stdout + done.stderr
        assert wait_for(lambda: outputs_live(out, released), timeout=20), which_dead(out, released)

        # -- latency: a few more engage/release cycles from here ------------------------------
        eng = bus.publisher(m.ESTOP_ENGAGE)
        figures = {k: [v] for k, v in first.items()}
        for i in range(5):
            t = time.monotonic()
            eng.put(m.EstopEngage(seq=100 + i, stamp_s=t, issuer="test"))
            assert wait_for(lambda: all(v < 1.0 for v in latencies(out, t).values()), timeout=3)
            for k, v in latencies(out, t).items():
                figures[k].append(v)
            rel.put(make_release(RIG, pki["experimenter"].cert, pki["experimenter"].key))
            back = time.monotonic()
            assert wait_for(lambda: outputs_live(out, back), timeout=20), (which_dead(out, back), {
                k: h.detail for k, h in out.health.items()})
        report = {k: (statistics.median(v) * 1e3, max(v) * 1e3) for k, v in figures.items()}
        print("e-stop latency stamp->first zero output, ms (median, max over %d): %s"
              % (len(figures["wheel"]), {k: f"{a:.1f}, {b:.1f}" for k, (a, b) in report.items()}))
        # the target is 50 ms; a loaded CI host gets a generous bound (figures: docs/hardware.md)
        assert all(b < 250.0 for _, b in report.values()), report
    finally:
        stop.set()
        try:
            if holder is not None and holder.poll() is None:
                holder.kill()
            if guide is not None:
                guide.join(5)  # its puts done before the close
            if bus is not None:
                bus.close()
        finally:
            launcher.stop()
