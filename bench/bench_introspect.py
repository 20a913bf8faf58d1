"""CPU of `lbg-net echo` and `lbg-net hz` on the 1 kHz stylus topic, against an idle
subscriber in the same run.

A publisher process sends StylusState at 1 kHz on loopback (a peer listening, the
tools connecting as clients, as they join a launcher's hub). Each tool runs as its own
process for ``--duration`` seconds (echo's output to /dev/null); its CPU is utime+stime
from /proc/<pid>/stat per wall second, minus the same for a baseline process that only
opens a session and subscribes to the key with a FIFO it never drains fast (what being
on the bus costs). Also checks echo kept up: messages printed vs published.
Target: each tool adds < 5 % of a core.

    python bench/bench_introspect.py [--duration 10]
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import time
from pathlib import Path

CLK_TCK = os.sysconf("SC_CLK_TCK")

PUBLISHER = """
import sys, time
from lbg_net.bus import messages as m
from lbg_net.bus.config import SessionConfig
from lbg_net.bus.transport import Bus, open_session
bus = Bus(open_session(SessionConfig(mode="peer", listen=(sys.argv[1],))), "rig1")
bus.declare_alive("phantom")
pub = bus.publisher(m.STYLUS_STATE)
t0 = time.monotonic(); i = 0
while True:
    pub.put(m.StylusState(seq=i, stamp_s=time.monotonic(), position_m=(0.01, 0.02, 0.03 + 1e-6 * i),
                          velocity_m_s=(0.1, 0.0, 0.0), force_n=(0.5, 0.0, -0.2), buttons=0, fault=0))
    i += 1
    d = t0 + i / 1000 - time.monotonic()
    if d > 0:
        time.sleep(d)
"""

IDLE = """
import sys, time, zenoh
from lbg_net.commands.introspect import open_tool_session
s = open_tool_session((sys.argv[1],))
sub = s.declare_subscriber("lbg/rig1/phantom/state", zenoh.handlers.FifoChannel(100_000))
time.sleep(float(sys.argv[2]))
"""


def cpu_s(pid: int) -> float:
    fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / CLK_TCK


def measure(argv: list[str], duration: float, stdout=subprocess.DEVNULL) -> tuple[float, subprocess.Popen]:
    """CPU fraction of a core over the middle of the run (start-up excluded)."""
    p = subprocess.Popen(argv, stdout=stdout, stderr=subprocess.PIPE, text=True)
    time.sleep(2.0)  # imports and session start-up are not the steady state
    c0, t0 = cpu_s(p.pid), time.monotonic()
    time.sleep(duration)
    c1, t1 = cpu_s(p.pid), time.monotonic()
    return (c1 - c0) / (t1 - t0), p


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--duration", type=float, default=10.0)
    args = ap.parse_args()
    from lbg_net.ops.launch import free_port

    endpoint = f"tcp/127.0.0.1:{free_port()}"
    pub = subprocess.Popen([sys.executable, "-c", PUBLISHER, endpoint])
    time.sleep(2.0)
    life = args.duration + 4
    tool = [sys.executable, "-m", "lbg_net.cli"]
    rows = []
    try:
        for _ in range(2):  # alternate, twice: machine noise hits each alike
            base, p = measure([sys.executable, "-c", IDLE, endpoint, str(life)], args.duration)
            p.wait()
            rows.append(("subscribed, idle (baseline)", base, None))
            out = Path("/tmp/bench_introspect_echo.txt")
            with out.open("w") as f:
                echo, p = measure(tool + ["echo", "phantom/state", "--connect", endpoint, "--rig", "rig1",
                                          "--duration", str(life)], args.duration, stdout=f)
                p.wait()
            lines = sum(1 for _ in out.open())
            rows.append(("lbg-net echo phantom/state", echo, lines / life))
            hz, p = measure(tool + ["hz", "phantom/state", "--connect", endpoint, "--rig", "rig1",
                                    "--duration", str(life)], args.duration)
            p.wait()
            rows.append(("lbg-net hz phantom/state", hz, None))
    finally:
        pub.terminate()
        pub.wait()
    print(f"stylus state at 1 kHz, {args.duration:.0f} s steady state per run, 2 runs each")
    print(f"{'process':<32}{'CPU % of a core':>16}{'over baseline':>15}{'lines/s':>9}")
    bases = [c for name, c, _ in rows if "baseline" in name]
    base = sorted(bases)[len(bases) // 2]
    for name, c, rate in rows:
        extra = "" if "baseline" in name else f"{100 * (c - base):>+14.2f}%"
        print(f"{name:<32}{100 * c:>15.2f}%{extra:>15}{'' if rate is None else f'{rate:9.0f}'}")
    print("(lines/s averages over the tool's whole life, start-up included: ~1000 is keeping up)")


if __name__ == "__main__":
    main()
