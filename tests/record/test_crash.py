"""The recorder as its own process: SIGTERM finalises the file; after SIGKILL at
most the last second is lost and ``lbg-net recover`` gets the rest back."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time

import pytest

from lbg_net.bus.messages import WHEEL_STATE, decode, health_topic
from lbg_net.record.reader import RecordingReader
from lbg_net.record.recover import recover

pytestmark = pytest.mark.slow


def _record_process(endpoint, path):
    return subprocess.Popen(
        [
            sys.executable,
            "-m",
            "lbg_net.cli",
            "record",
            "--connect",
            endpoint,
            "--rig",
            "rig1",
            "-o",
            str(path),
        ],
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
        env=dict(os.environ, LBG_LOG="WARNING"),
    )


def _publish_then_signal(loopback, wait, messages, path, sig, reliable):
    proc = _record_process(loopback.endpoint, path)
    try:
        bus = loopback.bus()
        healths = []
        bus.subscriber(health_topic("recorder"), healths.append)
        assert wait(lambda: any(h.state == "running" for h in healths), timeout=30)
        time.sleep(0.3)
        pub = reliable(bus, WHEEL_STATE)
        t0 = time.monotonic()
        i = 0
        while time.monotonic() < t0 + 3.0:
            pub.put(messages["wheel_state"](i, time.monotonic()))
            i += 1
            time.sleep(max(0.0, t0 + i / 500 - time.monotonic()))
        t_signal = time.monotonic()
        proc.send_signal(sig)
        proc.wait(10)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    return i, t_signal


def _wheel(path):
    reader = RecordingReader(path)
    return [
        decode(m.data) for m in reader.messages() if m.channel.topic == "lbg/rig1/wheel/state"
    ], reader


def test_sigterm_finalises(tmp_path, loopback, wait, messages, reliable):
    path = tmp_path / "term.mcap"
    sent, t_signal = _publish_then_signal(loopback, wait, messages, path, signal.SIGTERM, reliable)
    got, reader = _wheel(path)
    assert reader.finalised and reader.damage is None
    assert reader.session_end["reason"] == "stopped"
    assert [m.seq for m in got] == list(range(sent))
    assert int(reader.session_end["dropped"]) == 0
    # every message sent before the signal is in the file (the seq check above): the last
    # recorded is the last sent, stamped before the signal, however long the host took
    assert got[-1].seq == sent - 1 and got[-1].stamp_s < t_signal


def test_sigkill_loses_at_most_the_last_second(tmp_path, loopback, wait, messages, reliable):
    path = tmp_path / "kill.mcap"
    _, t_kill = _publish_then_signal(loopback, wait, messages, path, signal.SIGKILL, reliable)
    _, damaged = _wheel(path)
    assert not damaged.finalised
    report = recover(path)
    got, fixed = _wheel(report.output)
    assert fixed.finalised and fixed.damage is None
    assert got, "chunks flushed before the kill are readable"
    seqs = [m.seq for m in got]
    assert seqs == list(range(len(seqs))), "a prefix of what was sent, nothing missing inside it"
    lost_s = t_kill - got[-1].stamp_s
    assert lost_s <= 1.0, f"lost the last {lost_s:.3f} s"
    assert fixed.session["rig"] == "rig1"
