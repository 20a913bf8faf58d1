"""Real Zenoh sessions on loopback for the recording tests (fixtures only)."""

from __future__ import annotations

import threading

import pytest

from lbg_net.testing import LoopbackHub, wait_for
from lbg_net.bus.transport import Bus


@pytest.fixture
def loopback():
    lb = LoopbackHub()
    yield lb
    lb.close()


class ServiceThread:
    """Runs a Service in a thread; ``stop()`` asks it to stop and waits."""

    def __init__(self, service):
        self.service = service
        self.thread = threading.Thread(target=service.run, daemon=True)
        self.thread.start()

    def stop(self, timeout: float = 10.0) -> None:
        self.service.request_stop()
        self.thread.join(timeout)
        assert not self.thread.is_alive(), f"{self.service.name} did not stop"


@pytest.fixture
def run_service():
    threads: list[ServiceThread] = []

    def start(service) -> ServiceThread:
        t = ServiceThread(service)
        threads.append(t)
        return t

    yield start
    for t in threads:
        if t.thread.is_alive():
            t.stop()


@pytest.fixture
def wait():
    return wait_for


def wheel_state(seq: int, t: float):
    from lbg_net.bus.messages import WheelPedalState

    return WheelPedalState(
        seq=seq,
        stamp_s=t,
        steer_rad=0.001 * seq,
        steer_rate_rad_s=0.5,
        pedal_rad=0.2,
        pedal_rate_rad_s=-0.1,
        steer_torque_nm=0.01 * (seq % 7),
        pedal_torque_nm=0.0,
        fault=0,
    )


def drive(seq: int, t: float):
    from lbg_net.bus.messages import DriveCommand

    return DriveCommand(seq=seq, stamp_s=t, linear_m_s=0.3, angular_rad_s=0.01 * seq)


@pytest.fixture
def messages():
    """Factories ``wheel_state(seq, t)`` and ``drive(seq, t)`` with seq-dependent values."""
    return {"wheel_state": wheel_state, "drive": drive}


class ReliablePublisher:
    """Publishes a topic's messages with congestion control BLOCK: control topics
    normally DROP under load, which would make exact-count assertions depend on
    the machine's load rather than on the code under test."""

    def __init__(self, bus: Bus, topic):
        import zenoh

        self.key = topic.key(bus.rig)
        self._pub = bus.session.declare_publisher(
            self.key, congestion_control=zenoh.CongestionControl.BLOCK
        )

    def put(self, msg) -> None:
        from lbg_net.bus.messages import encode

        self._pub.put(encode(msg))

    def wait_matched(self, timeout: float = 10.0) -> bool:
        """Wait until some subscriber matches this key (a put before that reaches no one)."""
        return wait_for(lambda: self._pub.matching_status.matching, timeout)


@pytest.fixture
def reliable():
    return ReliablePublisher
