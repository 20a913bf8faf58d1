"""DaNI over UDP: the protocol, the proxy-side link, the robot-side simulator, and the
robot proxy service over real Zenoh against the simulator running as a process."""

from __future__ import annotations

import math
import select
import signal
import socket
import struct
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest

from lbg_net.testing import DrivePublisher
from lbg_net.devices.robot import protocol as proto
from lbg_net.devices.robot.protocol import CommandFlag, Flag, ProtocolError
from lbg_net.devices.robot.robot_sim import RobotSimParams, RobotSimulator
from lbg_net.devices.robot.udp import UdpRobotLink, UdpRobotLinkParams

from lbg_net.bus.config import SessionConfig
from lbg_net.errors import DeviceError
from lbg_net.bus.messages import ROBOT_STATE, health_topic
from lbg_net.bus.transport import Bus, open_session

REPO = Path(__file__).resolve().parents[2]
WORLD = REPO / "configs" / "worlds" / "slalom.yaml"


# --------------------------------------------------------------------------- helpers


def free_port(kind: int = socket.SOCK_DGRAM) -> int:
    with socket.socket(socket.AF_INET, kind) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def recrc(frame: bytes) -> bytes:
    """Replace the trailer with the right CRC (to tamper with a field and keep the checksum valid)."""
    body = frame[:-4]
    return body + struct.pack(">I", proto.crc32(body))


def crc32_bitwise(data: bytes) -> int:
    """The reference algorithm of docs/dani_protocol.md, bit by bit."""
    crc = 0xFFFFFFFF
    for byte in data:
        crc ^= byte
        for _ in range(8):
            crc = (crc >> 1) ^ 0xEDB88320 if crc & 1 else crc >> 1
    return crc ^ 0xFFFFFFFF


def feedback(**kw) -> proto.Feedback:
    base = dict(ack_seq=0, wheel_left_rad_s=2.0, wheel_right_rad_s=2.0, x_m=1.0, y_m=-0.5, heading_rad=0.25,
                distance_m=1.5, servo_angle_rad=0.125, range_m=3.0, flags=Flag.POSE_VALID | Flag.ECHO_VALID)
    base.update(kw)
    return proto.Feedback(**base)


def good_command(seq: int, session: int = 7, left: float = 4.0, right: float = 4.0, flags: int = 0) -> bytes:
    return proto.pack(proto.Command(left, right, 250, flags), session=session, seq=seq)


def bad_datagrams(good: bytes) -> dict[str, bytes]:
    """One datagram per validation failure of :func:`proto.unpack`, derived from ``good``."""
    flip = bytearray(good)
    flip[22] ^= 0x01
    return {
        "short": good[:15],
        "magic": recrc(b"DANX" + good[4:]),
        "version": recrc(good[:4] + bytes([2]) + good[5:]),
        "length": good + b"\x00",
        "checksum": bytes(flip),
        "type": recrc(good[:5] + bytes([9]) + good[6:]),
        # offset 24: the right wheel of a command, the left encoder speed of a feedback
        "value": recrc(good[:24] + struct.pack(">f", math.nan) + good[28:]),
    }


class FakeRobot:
    """A bare UDP socket standing in for the robot, to send the link crafted datagrams."""

    def __init__(self):
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind(("127.0.0.1", 0))
        self.sock.settimeout(1.0)
        self.port = self.sock.getsockname()[1]
        self.peer = None
        self.session = 0x5EED
        self.seq = 0

    def learn_peer(self) -> proto.Datagram:
        data, self.peer = self.sock.recvfrom(1024)
        return proto.unpack(data)

    def send(self, body=None, *, seq: int | None = None, session: int | None = None, stamp_ms: int = 0) -> bytes:
        if seq is None:
            self.seq += 1
            seq = self.seq
        data = proto.pack(body or feedback(), session=self.session if session is None else session, seq=seq,
                          stamp_ms=stamp_ms)
        self.sock.sendto(data, self.peer)
        return data

    def send_raw(self, data: bytes) -> None:
        self.sock.sendto(data, self.peer)

    def close(self) -> None:
        self.sock.close()


@pytest.fixture
def link_and_robot():
    robot = FakeRobot()
    link = UdpRobotLink(UdpRobotLinkParams(host="127.0.0.1", port=robot.port, bind_host="127.0.0.1",
                                           link_timeout_s=0.25))
    link.open()
    hello = robot.learn_peer()
    assert hello.type is proto.MsgType.HEARTBEAT
    yield link, robot
    link.close()
    robot.close()


def settle() -> None:
    time.sleep(0.02)  # loopback delivery


# --------------------------------------------------------------------------- protocol


def test_round_trip_of_every_message_type():
    cmd = proto.Command(1.5, -2.25, 300, CommandFlag.RELEASE)
    fb = feedback(ack_seq=41, flags=Flag.POSE_VALID | Flag.SIM | Flag.FINISHED, collisions=3, rx_rejects=9)
    for body, size in ((cmd, 36), (fb, 68), (proto.Heartbeat(), 24)):
        data = proto.pack(body, session=0xDEADBEEF, seq=12345, stamp_ms=987654)
        assert len(data) == size
        dg = proto.unpack(data)
        assert (dg.session, dg.seq, dg.stamp_ms) == (0xDEADBEEF, 12345, 987654)
        assert dg.body == body


def test_header_layout_is_big_endian_with_documented_offsets():
    data = proto.pack(proto.Command(1.5, -0.5, 250), session=0x01020304, seq=0x0A0B0C0D, stamp_ms=0x11223344)
    assert data[0:4] == b"DANI"
    assert data[4] == 1 and data[5] == 1  # version, COMMAND
    assert data[6:8] == b"\x00\x0c"  # payload length 12
    assert data[8:12] == b"\x01\x02\x03\x04"
    assert data[12:16] == b"\x0a\x0b\x0c\x0d"
    assert data[16:20] == b"\x11\x22\x33\x44"
    assert data[20:24] == struct.pack(">f", 1.5) and data[24:28] == struct.pack(">f", -0.5)
    assert data[28:30] == (250).to_bytes(2, "big")
    fb = proto.pack(feedback(flags=Flag.DEADMAN, collisions=2), session=1, seq=1)
    assert fb[5] == 2 and fb[24:28] == struct.pack(">f", 2.0)
    assert fb[56:58] == Flag.DEADMAN.to_bytes(2, "big") and fb[58:60] == b"\x00\x02"


def test_checksum_is_crc32_iso_hdlc_over_everything_before_it():
    assert proto.crc32(b"123456789") == 0xCBF43926  # the catalogue check value
    data = proto.pack(feedback(), session=3, seq=4)
    assert int.from_bytes(data[-4:], "big") == crc32_bitwise(data[:-4])


@pytest.mark.parametrize("kind", ["short", "magic", "version", "length", "checksum", "type", "value"])
def test_each_malformed_datagram_raises_its_kind(kind):
    bad = bad_datagrams(good_command(1))[kind]
    with pytest.raises(ProtocolError) as err:
        proto.unpack(bad)
    assert err.value.kind == kind


def test_payload_length_must_match_the_type():
    heartbeat_with_payload = proto.HEADER.pack(b"DANI", 1, proto.MsgType.HEARTBEAT, 12, 1, 1, 0) + bytes(12)
    with pytest.raises(ProtocolError) as err:
        proto.unpack(heartbeat_with_payload + struct.pack(">I", proto.crc32(heartbeat_with_payload)))
    assert err.value.kind == "length"
    with pytest.raises(ProtocolError) as err:
        proto.unpack(bytes(600))
    assert err.value.kind == "length"


def test_sequence_guard_replay_stale_session_and_takeover():
    g = proto.SequenceGuard(takeover_s=0.25)
    dg = lambda session, seq: proto.unpack(proto.pack(proto.Heartbeat(), session=session, seq=seq))
    assert g.check(dg(1, 10), 0.0) is True
    assert g.check(dg(1, 11), 0.01) is False
    for (session, seq), kind in (((1, 11), "replay"), ((1, 5), "stale"), ((2, 100), "session")):
        with pytest.raises(ProtocolError) as err:
            g.check(dg(session, seq), 0.1)
        assert err.value.kind == kind
    assert g.check(dg(2, 1), 0.4) is True  # the old session was silent > 0.25 s: a restart
    g.release()
    assert g.check(dg(3, 1), 0.41) is True


# --------------------------------------------------------------------------- proxy-side link (in process)


def test_link_sends_clamped_commands_and_returns_feedback(link_and_robot):
    link, robot = link_and_robot
    link.send_wheel_speeds(100.0, float("nan"))
    dg = proto.unpack(robot.sock.recvfrom(1024)[0])
    assert dg.type is proto.MsgType.COMMAND and dg.session == link.session
    assert dg.body.left_rad_s == pytest.approx(link.kinematics.max_wheel_rad_s)
    assert dg.body.right_rad_s == 0.0 and dg.body.deadman_ms == 250
    robot.send(feedback(flags=Flag.POSE_VALID | Flag.ECHO_VALID | Flag.SIM | Flag.COLLISION, collisions=2))
    settle()
    fb = link.poll(time.monotonic())
    assert (fb.x_m, fb.y_m, fb.heading_rad) == (1.0, -0.5, 0.25)
    assert (fb.wheel_left_rad_s, fb.distance_m, fb.angle_rad, fb.echo_valid) == (2.0, 1.5, 0.125, True)
    assert fb.collision and fb.collisions == 2 and not fb.finished


def test_link_counts_every_bad_datagram_and_keeps_the_last_good_feedback(link_and_robot):
    link, robot = link_and_robot
    good = robot.send(feedback(wheel_left_rad_s=1.0))
    settle()
    before = link.poll(time.monotonic())
    tampered = bad_datagrams(proto.pack(feedback(wheel_left_rad_s=9.0), session=robot.session, seq=50))
    for data in tampered.values():
        robot.send_raw(data)
    robot.send_raw(good)                                              # replayed
    robot.send(feedback(wheel_left_rad_s=9.0), seq=0)                 # stale
    robot.send(feedback(wheel_left_rad_s=9.0), session=0xBAD, seq=99)  # another session while live
    robot.send(proto.Command(9.0, 9.0), seq=60)                       # wrong direction
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as stranger:  # wrong source
        stranger.sendto(proto.pack(feedback(wheel_left_rad_s=9.0), session=robot.session, seq=70), robot.peer)
    settle()
    after = link.poll(time.monotonic())
    assert after == before and after.wheel_left_rad_s == 1.0
    assert link.rejects == {**{k: 1 for k in tampered}, "replay": 1, "stale": 1, "session": 1, "type": 2,
                            "source": 1}
    robot.send(feedback(wheel_left_rad_s=3.0))  # the link still works
    settle()
    assert link.poll(time.monotonic()).wheel_left_rad_s == 3.0


def test_link_is_silent_after_link_timeout_and_recovers_on_a_new_robot_session(link_and_robot):
    link, robot = link_and_robot
    robot.send()
    settle()
    t = time.monotonic()
    assert link.poll(t) is not None
    assert link.poll(t + 0.2) is not None
    assert link.poll(t + 0.3) is None
    robot.session, robot.seq = 0xAB, 0  # the robot restarted: new session, numbers from 1
    robot.send(feedback(wheel_left_rad_s=5.0))
    settle()
    fb = link.poll(t + 0.31)
    assert fb is not None and fb.wheel_left_rad_s == 5.0 and "session" not in link.rejects


def test_link_unwraps_heading_and_dead_reckons_without_pose(link_and_robot):
    link, robot = link_and_robot
    t = time.monotonic()
    for i, h in enumerate((3.0, -3.0, -2.0)):  # crossing ±π
        robot.send(feedback(heading_rad=h))
        settle()
        heading = link.poll(t + 0.01 * i).heading_rad
    assert heading == pytest.approx(3.0 + (2 * math.pi - 6.0) + 1.0, abs=1e-5)
    # without POSE_VALID the pose integrates eq. 32-34 over the robot's stamps
    link2 = UdpRobotLink(UdpRobotLinkParams(host="127.0.0.1", port=robot.port, bind_host="127.0.0.1"))
    link2.open()
    robot.learn_peer()
    robot.session, robot.seq = 0xCD, 0
    for i in range(11):  # 1 s of 10 rad/s on both wheels, every 100 ms
        robot.send(feedback(wheel_left_rad_s=10.0, wheel_right_rad_s=10.0, flags=0), stamp_ms=1000 + 100 * i)
        settle()
        fb = link2.poll(time.monotonic())
    link2.close()
    assert fb.x_m == pytest.approx(0.05 * 10.0 * 1.0, rel=1e-3)  # v = r(ωl + ωr)/2
    assert fb.y_m == pytest.approx(0.0, abs=1e-9) and fb.heading_rad == pytest.approx(0.0, abs=1e-9)


def test_probe_reports_a_robot_or_raises_device_error():
    sim = RobotSimulator(RobotSimParams(world=WORLD, port=0))
    sim.open()
    stop = threading.Event()
    thread = threading.Thread(target=sim.run, args=(stop,))
    thread.start()
    try:
        text = UdpRobotLink.probe(UdpRobotLinkParams(host="127.0.0.1", port=sim.address[1], bind_host="127.0.0.1"))
        assert "protocol v1" in text and "feedback after" in text
        assert wait_for(lambda: sim.deadman and sim.guard.session is None, 1.0)  # the probe said goodbye
        assert sim.body.cmd_left == 0.0
    finally:
        stop.set()
        thread.join()
        sim.close()
    with pytest.raises(DeviceError, match="no valid feedback"):
        UdpRobotLink.probe(UdpRobotLinkParams(host="127.0.0.1", port=free_port(), bind_host="127.0.0.1",
                                              probe_timeout_s=0.2))


# --------------------------------------------------------------------------- robot side (in process)


def test_robot_side_rejects_never_reach_the_motors():
    sim = RobotSimulator(RobotSimParams(world=WORLD, port=0))
    addr = ("127.0.0.1", 40000)
    sim.handle(good_command(10, left=2.0, right=2.0), addr, 0.0)
    assert sim.body.cmd_left == 2.0
    bad = bad_datagrams(good_command(20, left=14.0, right=-14.0))
    for data in bad.values():
        sim.handle(data, addr, 0.01)
    sim.handle(good_command(10, left=14.0), addr, 0.02)               # replayed
    sim.handle(good_command(9, left=14.0), addr, 0.02)                # stale
    sim.handle(good_command(1, session=8, left=14.0), addr, 0.03)     # a second controller
    sim.handle(proto.pack(feedback(), session=7, seq=30), addr, 0.03)  # wrong direction
    assert (sim.body.cmd_left, sim.body.cmd_right, sim.ack_seq) == (2.0, 2.0, 10)
    assert sim.rejects == {**{k: 1 for k in bad}, "replay": 1, "stale": 1, "session": 1, "type": 2}
    assert sim.feedback().rx_rejects == sum(sim.rejects.values())


def test_robot_side_deadman_stops_the_motors_by_itself():
    sim = RobotSimulator(RobotSimParams(world=WORLD, port=0))
    sim.tick(0.0)
    assert sim.feedback().has(Flag.DEADMAN)  # no command yet
    sim.handle(good_command(1, left=6.0, right=6.0), ("127.0.0.1", 1), 0.0)
    sim.tick(0.2)
    assert sim.body.cmd_left == 6.0 and not sim.feedback().has(Flag.DEADMAN)
    sim.tick(0.26)  # 250 ms after the last command
    assert sim.body.cmd_left == 0.0 and sim.feedback().has(Flag.DEADMAN)
    for i in range(40):
        sim.tick(0.26 + 0.01 * (i + 1))
    assert abs(sim.body.left) < 0.01  # the wheels spun down
    sim.handle(good_command(2, left=3.0, right=3.0, flags=CommandFlag.RELEASE), ("127.0.0.1", 1), 1.0)
    assert sim.body.cmd_left == 0.0 and sim.deadman  # goodbye stops at once...
    sim.handle(good_command(1, session=99, left=1.0, right=1.0), ("127.0.0.1", 2), 1.01)
    assert sim.body.cmd_left == 1.0  # ...and the next controller is accepted without waiting


# --------------------------------------------------------------------------- proxy service over Zenoh (in process)


class EchoRobot(threading.Thread):
    """A fake robot that records every command and answers with feedback while ``answer`` is set."""

    def __init__(self):
        super().__init__(daemon=True)
        self.robot = FakeRobot()
        self.robot.sock.settimeout(0.05)
        self.answer = threading.Event()
        self.answer.set()
        self.stop = threading.Event()
        self.commands: list[tuple[float, float]] = []  # (receive time, left rad/s)

    def run(self) -> None:
        while not self.stop.is_set():
            try:
                data, self.robot.peer = self.robot.sock.recvfrom(1024)
            except TimeoutError:
                continue
            except OSError:  # closed under us at the end of a test
                return
            dg = proto.unpack(data)
            if isinstance(dg.body, proto.Command):
                self.commands.append((time.monotonic(), dg.body.left_rad_s))
            if self.answer.is_set():
                self.robot.send(feedback())

    def commands_between(self, t0: float, t1: float) -> list[float]:
        return [left for t, left in self.commands if t0 <= t <= t1]


def wait_for(predicate, timeout: float, step: float = 0.02) -> bool:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if predicate():
            return True
        time.sleep(step)
    return predicate()


def open_test_bus(listen: str | None = None, connect: str | None = None) -> Bus:
    cfg = SessionConfig(listen=(listen or "tcp/127.0.0.1:0",), connect=(connect,) if connect else (),
                        multicast=False)
    return Bus(open_session(cfg), "t")


def test_proxy_service_over_zenoh_faults_with_zero_output_and_recovers():
    from lbg_net.services.robot import RobotProxyParams, RobotProxyService

    endpoint = f"tcp/127.0.0.1:{free_port(socket.SOCK_STREAM)}"
    test_bus = open_test_bus(listen=endpoint)
    robot = EchoRobot()
    robot.start()
    link = UdpRobotLink(UdpRobotLinkParams(host="127.0.0.1", port=robot.robot.port, bind_host="127.0.0.1"))
    service = RobotProxyService("robot", "t", RobotProxyParams(timeout_s=0.25), open_test_bus(connect=endpoint), link)
    health = test_bus.subscriber(health_topic("robot"))
    driver = DrivePublisher(test_bus, 0.3)
    thread = threading.Thread(target=service.run)
    thread.start()
    driver.start()
    wheel = 0.3 / link.kinematics.wheel_radius_m  # both wheels for 0.3 m/s straight
    try:
        assert wait_for(lambda: robot.commands and robot.commands[-1][1] == pytest.approx(wheel), 10.0)
        robot.robot.send_raw(b"DANI garbage")  # counted in the proxy's health
        assert wait_for(lambda: (h := health.latest()) is not None and h.msg.state == "running"
                        and h.msg.rejected.get("robot_link:short") == 1, 3.0)
        robot.answer.clear()  # the robot goes silent
        t_off = time.monotonic()
        assert wait_for(lambda: health.latest().msg.state == "fault", 2.0)
        assert health.latest().msg.detail == "robot link silent"
        time.sleep(0.3)
        during = robot.commands_between(t_off + 0.3, time.monotonic())  # link_timeout 0.25 s + a cycle
        assert during and all(left == 0.0 for left in during)  # zero output while the link is lost
        robot.answer.set()  # the robot is back
        t_back = time.monotonic()
        assert wait_for(lambda: robot.commands[-1][1] == pytest.approx(wheel), 2.0)
        assert robot.commands[-1][0] - t_back < 1.0
        assert wait_for(lambda: health.latest().msg.state == "running", 2.0)
    finally:
        driver.stop.set()
        driver.join(2)
        service.request_stop()
        thread.join(5)
        robot.stop.set()
        robot.join(2)
        robot.robot.close()
        test_bus.close()
    assert not thread.is_alive()


# --------------------------------------------------------------------------- against the simulator process


class SimRobotProcess:
    """``python -m lbg_net.cli sim-robot`` on a UDP port (0: any free one, read back from its output)."""

    def __init__(self, port: int = 0, *extra: str):
        self.proc = subprocess.Popen(
            [sys.executable, "-m", "lbg_net.cli", "sim-robot", "--world", str(WORLD), "--port", str(port), *extra],
            stdout=subprocess.PIPE, stderr=subprocess.DEVNULL, text=True,
        )
        ready, _, _ = select.select([self.proc.stdout], [], [], 15.0)
        line = self.proc.stdout.readline() if ready else ""
        if "listening on udp" not in line:
            self.proc.kill()
            raise RuntimeError(f"sim-robot did not start: {line!r}")
        self.port = int(line.split()[4].rsplit(":", 1)[1])

    def stop(self) -> int:
        if self.proc.poll() is None:
            self.proc.send_signal(signal.SIGTERM)
        return self.proc.wait(5)


def drive(link: UdpRobotLink, left: float, right: float, seconds: float) -> list:
    """Send commands and poll at 50 Hz for ``seconds``; returns (t, feedback) pairs."""
    out = []
    end = time.monotonic() + seconds
    while time.monotonic() < end:
        if left is not None:
            link.send_wheel_speeds(left, right)
        time.sleep(0.02)
        now = time.monotonic()
        out.append((now, link.poll(now)))
    return out


@pytest.mark.slow
def test_link_drives_the_sim_robot_process_and_its_deadman_stops_it():
    sim = SimRobotProcess()
    link = UdpRobotLink(UdpRobotLinkParams(host="127.0.0.1", port=sim.port, bind_host="127.0.0.1"))
    link.open()
    try:
        # 1 s of commands drives it ~0.3 m; a loaded host may start the simulator's clock
        # late, so keep commanding (up to 5 s) until it has gone 0.2 m
        for _ in range(5):
            trace = drive(link, 8.0, 8.0, 1.0)
            fb = trace[-1][1]
            if fb is not None and fb.x_m > 0.2:
                break
        assert fb is not None and fb.x_m > 0.2 and abs(fb.y_m) < 0.05  # forward along x
        assert fb.wheel_left_rad_s == pytest.approx(8.0, abs=0.1)
        t_stop = time.monotonic()
        trace = drive(link, None, None, 0.8)  # the proxy goes quiet (paused) but keeps listening
        stopped = [t - t_stop for t, f in trace if f is not None and abs(f.wheel_left_rad_s) < 0.05]
        assert stopped, "the robot never stopped its motors on its own"
        # 0.25 s deadman + the motors' spin-down from 8 rad/s (τ = 0.05 s) + loopback slack
        assert stopped[0] < 0.25 + 0.35
        assert stopped[0] > 0.2  # and it did not stop before the deadman was due
        assert all(f.wheel_left_rad_s < 8.5 for _, f in trace if f is not None)
        assert link.poll(time.monotonic()) is not None  # the robot keeps reporting to us
        x_parked = link.poll(time.monotonic()).x_m
        trace = drive(link, 8.0, 8.0, 0.5)  # commands resume: it drives again
        assert trace[-1][1].x_m > x_parked + 0.05
        assert link.rejects == {}
    finally:
        link.close()
        assert sim.stop() == 0


@pytest.mark.slow
def test_sim_robot_process_rejects_replayed_and_stale_commands():
    sim = SimRobotProcess()
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    sock.bind(("127.0.0.1", 0))
    sock.settimeout(0.5)
    target = ("127.0.0.1", sim.port)

    def exchange(data: bytes, done, timeout: float = 3.0) -> list[proto.Feedback]:
        """Send ``data`` then collect feedback until ``done(feedback)`` (the machine may be slow)."""
        sock.sendto(data, target)
        seen: list[proto.Feedback] = []
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline and not (seen and done(seen[-1])):
            try:
                seen.append(proto.unpack(sock.recv(1024)).body)
            except TimeoutError:
                pass
        return seen

    try:
        seq = 100
        fb = None
        for _ in range(100):  # drive at 3 rad/s until the wheels are there
            seq += 1
            fb = exchange(good_command(seq, session=42, left=3.0, right=3.0), lambda f, seq=seq: f.ack_seq == seq)[-1]
            if abs(fb.wheel_left_rad_s - 3.0) < 0.05:
                break
        assert fb.ack_seq == seq and fb.wheel_left_rad_s == pytest.approx(3.0, abs=0.05)
        replay = good_command(seq, session=42, left=14.0, right=14.0)  # same number, other content
        stale = good_command(seq - 5, session=42, left=-14.0, right=-14.0)
        seen = exchange(replay, lambda f: f.rx_rejects >= 1)
        seen += exchange(stale, lambda f: f.rx_rejects >= 2)
        seen += exchange(b"", lambda f: False, timeout=0.1)  # (an empty datagram: one more reject)
        assert seen[-1].rx_rejects == 3 and all(f.ack_seq == seq for f in seen)
        # neither reached the motors: no spin-up towards +14, no reversal towards -14
        # (the wheels may only coast down when the deadman fires on a slow machine)
        assert max(f.wheel_left_rad_s for f in seen) < 3.05
        assert min(f.wheel_left_rad_s for f in seen) > -0.01
    finally:
        sock.close()
        assert sim.stop() == 0


@pytest.mark.slow
def test_proxy_service_process_drives_sim_robot_and_both_deadmen_work(tmp_path):
    """RobotProxyService (``lbg-net run``) over Zenoh -> UDP -> sim-robot process: drive, robot
    lost (fault) and back (recovery), then the proxy killed: the robot stops by itself."""
    sim = SimRobotProcess()
    endpoint = f"tcp/127.0.0.1:{free_port(socket.SOCK_STREAM)}"
    config = tmp_path / "robot.yaml"
    config.write_text(
        "rig: t\nhub: false\n"
        f"session: {{mode: peer, listen: [{endpoint}], multicast: false}}\n"
        "services:\n  robot:\n    kind: robot\n    driver: udp\n    params: {timeout_s: 0.25}\n"
        f"    device: {{host: 127.0.0.1, port: {sim.port}, bind_host: 127.0.0.1}}\n"
    )
    proxy = subprocess.Popen([sys.executable, "-m", "lbg_net.cli", "run", str(config), "robot"],
                             stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    bus = open_test_bus(connect=endpoint)
    states = bus.subscriber(ROBOT_STATE)
    health = bus.subscriber(health_topic("robot"))
    driver = DrivePublisher(bus, 0.3)
    driver.start()
    monitor = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    monitor.bind(("127.0.0.1", 0))
    monitor.setblocking(False)
    try:
        # 1. a drive session end to end: the robot moves forward
        assert wait_for(lambda: (s := states.latest()) is not None and s.msg.x_m > 0.3, 20.0)
        assert states.latest().msg.linear_m_s == pytest.approx(0.3, abs=0.05)
        # 2. the robot goes away: the proxy reports a fault...
        assert sim.stop() == 0
        assert wait_for(lambda: health.latest() is not None and health.latest().msg.state == "fault", 3.0)
        assert health.latest().msg.detail == "robot link silent"
        # ...and recovers when it is back (a new robot session, the pose starts over)
        sim = SimRobotProcess(sim.port)
        t_back = time.monotonic()
        assert wait_for(lambda: health.latest().msg.state == "running", 5.0)
        assert wait_for(lambda: states.latest().received_s > t_back and 0.1 < states.latest().msg.x_m < 2.0, 5.0)
        # 3. the proxy dies without a word: the robot stops its own motors
        proxy.send_signal(signal.SIGKILL)
        proxy.wait(5)
        t_kill = time.monotonic()
        seen = []  # (t since kill, wheel speed, deadman flag) as reported to a heartbeat-only monitor
        seq = 0
        while time.monotonic() - t_kill < 1.5:
            seq += 1
            monitor.sendto(proto.pack(proto.Heartbeat(), session=77, seq=seq), ("127.0.0.1", sim.port))
            time.sleep(0.02)
            try:
                while True:
                    fb = proto.unpack(monitor.recv(1024)).body
                    seen.append((time.monotonic() - t_kill, fb.wheel_left_rad_s, fb.has(Flag.DEADMAN)))
            except BlockingIOError:
                pass
        assert seen, "the robot never reported to the monitor"
        assert all(deadman for _, _, deadman in seen)  # it took over only once the deadman had fired
        stopped = [t for t, w, _ in seen if abs(w) < 0.05]
        assert stopped and stopped[0] < 0.25 + 0.35 + 0.2  # deadman + spin-down (τ 0.05 s) + slack
    finally:
        driver.stop.set()
        driver.join(2)
        monitor.close()
        if proxy.poll() is None:
            proxy.kill()
            proxy.wait()
        bus.close()
        assert sim.stop() == 0


@pytest.mark.slow
def test_sim_teleop_udp_setup_launches_and_the_robot_drives(tmp_path):
    """The shipped setup: launcher, the sim_robot service and the proxy over UDP (on a
    free port instead of 9750, so parallel runs do not collide)."""
    from lbg_net.ops.launch import Launcher
    from lbg_net.ops.watch import SetupWatcher

    shipped = (REPO / "configs" / "sim_teleop_udp.yaml").read_text()
    assert shipped.count("port: 9750") == 2  # the proxy and the simulated robot agree
    config = tmp_path / "sim_teleop_udp.yaml"
    config.write_text(shipped.replace("port: 9750", f"port: {free_port()}")
                      .replace("worlds/slalom.yaml", str(WORLD)))
    lines: list[str] = []
    launcher = Launcher(config, on_line=lambda n, l: lines.append(f"[{n}] {l}"))
    launcher.start()
    watcher = SetupWatcher(launcher.setup.rig, launcher.hub_endpoint)
    try:
        def moving_and_healthy() -> bool:
            h = watcher.obs.health
            s = watcher.obs.last_state
            return (s is not None and s.x_m > 0.3 and h.get("robot") is not None and h["robot"].state == "running"
                    and h.get("robot_sim") is not None and h["robot_sim"].state == "running")

        assert wait_for(moving_and_healthy, 30.0), "\n".join(lines[-30:])
        assert not launcher.failed
    finally:
        watcher.close()
        launcher.stop()


def test_the_documented_example_datagrams_check_and_decode_as_described():
    text = (REPO / "docs" / "dani_protocol.md").read_text()
    blocks = [bytes.fromhex(b.strip()) for b in text.split("```\n")[1::2] if b.startswith("44 41 4E 49")]
    assert [len(b) for b in blocks] == [36, 68, 24]
    for data in blocks:  # an independent CRC implementation agrees with each trailer
        assert int.from_bytes(data[-4:], "big") == crc32_bitwise(data[:-4])
    cmd, fb, hb = (proto.unpack(b) for b in blocks)
    assert (cmd.session, cmd.seq, cmd.stamp_ms) == (0x12345678, 1, 1000)
    assert cmd.body == proto.Command(1.5, -1.5, 250, 0)
    assert (fb.session, fb.seq, fb.body.ack_seq) == (0x0A0B0C0D, 7, 1)
    assert (fb.body.x_m, fb.body.y_m, fb.body.heading_rad, fb.body.distance_m) == (0.5, 0.25, 0.125, 1.25)
    assert fb.body.flags == Flag.POSE_VALID | Flag.ECHO_VALID
    assert hb.type is proto.MsgType.HEARTBEAT and hb.seq == 2
