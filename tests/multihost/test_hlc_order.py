"""Cross-host time: two hosts in network namespaces play ping-pong through a router
(alpha publishes a[i] after it hears b[i-1], bravo publishes b[i] when it hears a[i]),
a recorder on a third host records both. The causal order a0 b0 a1 b1 ... is what the
recording's publish times (each sample's HLC timestamp) give back, while file order is
arrival order: the recorder's two subscriptions are drained one after the other every
50 ms, so a poll's messages are grouped by host. Skipped where ip netns is unavailable."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import textwrap

import pytest

from lbg_net.ops import netns
from lbg_net.record.reader import RecordingReader

ok, why = netns.available()
pytestmark = [pytest.mark.slow, pytest.mark.netns,
              pytest.mark.skipif(not ok, reason=f"network namespaces unavailable: {why}")]

ROUNDS = 200
PRELUDE = """
import sys, time, signal
from lbg_net.bus.config import SessionConfig
from lbg_net.bus.messages import DriveCommand, encode, decode
from lbg_net.bus.transport import open_session, zenoh_config
import zenoh
signal.pthread_sigmask(signal.SIG_BLOCK, {signal.SIGTERM})  # taken by sigwait below
ROUTER = "tcp/10.77.0.1:7447"
def client():
    return open_session(SessionConfig(mode="client", listen=(), connect=(ROUTER,)))
def drive(seq):
    return encode(DriveCommand(seq=seq, stamp_s=time.monotonic(), linear_m_s=0.0, angular_rad_s=0.0))
"""

ROUTER = PRELUDE + """
hub = zenoh.open(zenoh_config(SessionConfig(mode="router", listen=(ROUTER,), connect=())))
print("router up", flush=True)
signal.sigwait({signal.SIGTERM})
"""

RECORDER = PRELUDE + """
from lbg_net.record.recorder import Recorder
s = client()
rec = Recorder(sys.argv[1], {}, poll_period_s=0.05)
rec.subscribe(s, ["lbg/rig1/bravo/**", "lbg/rig1/alpha/**"])
print("recording", flush=True)
signal.sigwait({signal.SIGTERM})
rec.stop()
print("written", rec.stats().written, flush=True)
"""

BRAVO = PRELUDE + """
s = client()
pub = s.declare_publisher("lbg/rig1/bravo/drive")
warm = s.declare_publisher("lbg/rig1/bravo/warm")
s.declare_subscriber("lbg/rig1/alpha/drive", lambda x: pub.put(drive(decode(x.payload.to_bytes()).seq)))
s.declare_subscriber("lbg/rig1/alpha/warm", lambda x: warm.put(drive(0)))
print("bravo up", flush=True)
signal.sigwait({signal.SIGTERM})
"""

ALPHA = PRELUDE + """
s = client()
pub = s.declare_publisher("lbg/rig1/alpha/drive")
warm = s.declare_publisher("lbg/rig1/alpha/warm")
pong = s.declare_subscriber("lbg/rig1/bravo/drive", zenoh.handlers.FifoChannel(1000))
warmed = s.declare_subscriber("lbg/rig1/bravo/warm", zenoh.handlers.FifoChannel(1000))
deadline = time.monotonic() + 30
while warmed.try_recv() is None:  # until bravo (and so the router) answers
    assert time.monotonic() < deadline, "bravo never answered"
    warm.put(drive(0))
    time.sleep(0.2)
time.sleep(1.0)  # the recorder's subscriptions are declared by now too
for i in range(int(sys.argv[1])):
    pub.put(drive(i))
    t = time.monotonic()
    while (x := pong.try_recv()) is None:
        assert time.monotonic() - t < 30, f"no pong for {i}"
        time.sleep(0.0002)
    assert decode(x.payload.to_bytes()).seq == i
print("done", flush=True)
"""


def test_publish_times_order_two_hosts_causally(tmp_path):
    net = netns.Network(f"{os.getpid() % 10000}", ("alpha", "bravo", "rec"))
    env = dict(os.environ, PYTHONUNBUFFERED="1")
    procs = []

    def spawn(host, script, *argv, wait_for=None):
        p = subprocess.Popen(net.exec_argv(host, [sys.executable, "-c", textwrap.dedent(script), *argv]),
                             stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, env=env)
        procs.append(p)
        if wait_for:
            line = p.stdout.readline()
            assert wait_for in line, line + p.stdout.read() if p.poll() is not None else line
        return p

    path = tmp_path / "two_hosts.mcap"
    with net:
        try:
            router = spawn("router", ROUTER, wait_for="router up")
            recorder = spawn("rec", RECORDER, str(path), wait_for="recording")
            spawn("bravo", BRAVO, wait_for="bravo up")
            alpha = spawn("alpha", ALPHA, str(ROUNDS))
            out, _ = alpha.communicate(timeout=120)
            assert alpha.returncode == 0 and "done" in out, out
            recorder.send_signal(signal.SIGTERM)
            rec_out, _ = recorder.communicate(timeout=30)
            assert "written" in rec_out, rec_out
        finally:
            for p in procs:
                if p.poll() is None:
                    p.send_signal(signal.SIGTERM)
            for p in procs:
                try:
                    p.wait(10)
                except subprocess.TimeoutExpired:
                    p.kill()
                    p.wait()
            _ = router

    def host_seq(rec):
        from lbg_net.bus.messages import decode

        return rec.channel.topic.split("/")[2], decode(rec.data).seq

    drives = [r for r in RecordingReader(path).messages() if r.channel.topic.endswith("/drive")]
    causal = [(host, i) for i in range(ROUNDS) for host in ("alpha", "bravo")]
    assert sorted(map(host_seq, drives)) == sorted(causal)  # every message recorded once
    file_order = [host_seq(r) for r in drives]
    assert file_order != causal  # arrival order groups each poll's messages by subscription
    by_hlc = [host_seq(r) for r in RecordingReader(path).messages_by_publish_time() if r.channel.topic.endswith(
        "/drive")]
    assert by_hlc == causal
    pubs = [r.publish_time_ns for r in drives]
    assert len(set(pubs)) == len(pubs)  # HLC timestamps are unique
    # and the export orders the same way
    from lbg_net.record.export import export

    export(path, tmp_path / "two.json.mcap", "json", order="publish")
    import json

    from mcap.reader import make_reader

    with (tmp_path / "two.json.mcap").open("rb") as f:
        exported = [(ch.topic.split("/")[2], json.loads(msg.data)["seq"])
                    for _, ch, msg in make_reader(f).iter_messages(log_time_order=False) if ch.topic.endswith("/drive")]
    assert exported == causal
