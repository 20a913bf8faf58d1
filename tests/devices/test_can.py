"""CAN wheel/pedal driver, back to back with the simulated ECU through the real DBC.

Runs on python-can's virtual bus (a unique channel per test). The same test class runs
on a real adapter when LBG_CAN_INTERFACE and LBG_CAN_CHANNEL name one (e.g. socketcan
vcan0, or two cabled adapters with LBG_CAN_ECU_CHANNEL naming the ECU side).
"""

from __future__ import annotations

import dataclasses
import itertools
import math
import os
import time
from pathlib import Path

import can
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from lbg_net.devices.wheel.can import (
    ECU_WORD_SHIFT,
    FAULT_BUS,
    FAULT_CLOSED,
    FAULT_ECU,
    FAULT_NO_STATE,
    FAULT_NO_STATUS,
    CanWheelPedal,
    CanWheelPedalParams,
    SimEcuWheelPedal,
    SimEcuWheelPedalParams,
    fault_word_names,
)
from lbg_net.devices.wheel.can_bus import CAN_ERR_BUSOFF, CAN_ERR_RESTARTED, CanBusConfig
from lbg_net.devices.wheel.can_codec import DbcCodec, FrameReject, default_dbc
from lbg_net.devices.wheel.can_ecu import ECU_READY, ECU_SAFE_STOP, SimEcu, SimEcuParams

from lbg_net.errors import ConfigError, DeviceError

_channels = itertools.count()


def wait_for(pred, timeout_s: float = 2.0) -> bool:
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        if pred():
            return True
        time.sleep(0.002)
    return pred()


def drive(dev, steer_nm: float, pedal_nm: float, seconds: float) -> tuple[float, float]:
    """Call write_torque at ~500 Hz like the service does; returns the last (sent) torques."""
    sent = (0.0, 0.0)
    end = time.monotonic() + seconds
    while time.monotonic() < end:
        sent = dev.write_torque(steer_nm, pedal_nm)
        time.sleep(0.002)
    return sent


# ----------------------------------------------------------------------------- DBC codec

HOST, ECU = DbcCodec(None, "HOST"), DbcCodec(None, "ECU")


class TestDbc:
    def test_every_signal_is_little_endian_and_ids_are_standard(self):
        codec = DbcCodec(None, "HOST")
        ids = {m.name: m.frame_id for m in codec.db.messages}
        assert ids == {"HOST_TorqueCmd": 0x100, "ECU_SteerState": 0x110, "ECU_PedalState": 0x111,
                       "ECU_Status": 0x180, "HOST_Heartbeat": 0x181, "ECU_Info": 0x190}
        for m in codec.db.messages:
            assert not m.is_extended_frame
            assert m.comment, f"{m.name} is not documented"
            for sig in m.signals:
                assert sig.byte_order == "little_endian", sig.name
        # the torque command outranks every state frame on the bus (lowest id)
        assert ids["HOST_TorqueCmd"] == min(ids.values())

    def test_round_trip_within_half_a_step(self):
        host, ecu = DbcCodec(None, "HOST"), DbcCodec(None, "ECU")
        cases = [("ECU_SteerState", {"SteerAngle": -1.2345, "SteerRate": 3.21}, ecu, host),
                 ("ECU_PedalState", {"PedalAngle": 0.2718, "PedalRate": -9.87}, ecu, host),
                 ("ECU_Status", {"EcuCounter": 200, "EcuState": 2, "FaultWord": 0x8001}, ecu, host),
                 ("HOST_TorqueCmd", {"SteerTorqueCmd": -2.5, "PedalTorqueCmd": 1.25}, host, ecu),
                 ("HOST_Heartbeat", {"HostCounter": 7, "HostState": 1}, host, ecu),
                 ("ECU_Info", {"InfoPage": 1, "SteerMotorTemp": 41.3, "PedalMotorTemp": -3.7}, ecu, host)]
        for name, values, sender, receiver in cases:
            msg, _ = sender.encode(name, values)
            d = receiver.decode(msg)
            assert d.name == name
            for k, v in values.items():
                sig = sender.message(name).get_signal_by_name(k)
                assert d.values[k] == pytest.approx(v, abs=sig.scale / 2 + 1e-12), (name, k)

    def test_byte_layout_is_little_endian_with_the_documented_scale(self):
        ecu = DbcCodec(None, "ECU")
        msg, _ = ecu.encode("ECU_SteerState", {"SteerAngle": 1.0, "SteerRate": -0.5})
        # 1.0 rad / 0.0005 = 2000, -0.5 rad/s / 0.005 = -100, both int16 LE
        assert bytes(msg.data) == (2000).to_bytes(2, "little", signed=True) + (-100).to_bytes(2, "little", signed=True)
        assert msg.arbitration_id == 0x110 and not msg.is_extended_id

    def test_encode_clamps_to_the_dbc_range_and_never_raises(self):
        host, ecu = DbcCodec(None, "HOST"), DbcCodec(None, "ECU")
        for steer, pedal, want in [(1e6, -1e6, (20.0, -20.0)), (math.inf, -math.inf, (20.0, -20.0)),
                                   (math.nan, 20.0004, (0.0, 20.0))]:
            msg, sent = host.encode("HOST_TorqueCmd", {"SteerTorqueCmd": steer, "PedalTorqueCmd": pedal})
            d = ecu.decode(msg)
            assert (sent["SteerTorqueCmd"], sent["PedalTorqueCmd"]) == want
            assert d.values["SteerTorqueCmd"] == pytest.approx(want[0])
            assert d.values["PedalTorqueCmd"] == pytest.approx(want[1])

    @given(steer=st.floats(allow_nan=True, allow_infinity=True), pedal=st.floats(allow_nan=True, allow_infinity=True))
    @settings(max_examples=300, deadline=None)
    def test_any_float_encodes_inside_the_range(self, steer, pedal):
        msg, _ = HOST.encode("HOST_TorqueCmd", {"SteerTorqueCmd": steer, "PedalTorqueCmd": pedal})
        d = ECU.decode(msg)  # would raise FrameReject("range") if encoding had wrapped
        for name, x in (("SteerTorqueCmd", steer), ("PedalTorqueCmd", pedal)):
            assert -20.0 <= d.values[name] <= 20.0
            if math.isfinite(x) and abs(x) <= 20.0:
                assert d.values[name] == pytest.approx(x, abs=0.0005 + 1e-12)
            elif not math.isnan(x):
                assert d.values[name] == math.copysign(20.0, x)  # saturates with the sign kept

    @pytest.mark.parametrize("frame, kind", [
        (can.Message(arbitration_id=0x7FF, data=b"\0\0\0\0", is_extended_id=False), "unknown_id"),
        (can.Message(arbitration_id=0x110, data=b"\0\0\0\0", is_extended_id=True), "unknown_id"),
        (can.Message(arbitration_id=0x100, data=b"\0\0\0\0", is_extended_id=False), "unexpected_id"),
        (can.Message(arbitration_id=0x110, data=b"\0\0", is_extended_id=False), "dlc"),
        (can.Message(arbitration_id=0x110, data=b"\0" * 8, is_extended_id=False), "dlc"),
        (can.Message(arbitration_id=0x190, data=bytes([7, 0, 0, 0, 0, 0, 0, 0]), is_extended_id=False), "decode"),
        # SteerAngle raw 0x7FFF = 16.38 rad > 16 rad
        (can.Message(arbitration_id=0x110, data=b"\xff\x7f\0\0", is_extended_id=False), "range"),
        (can.Message(arbitration_id=0x180, data=b"\x00\x09\x00\x00", is_extended_id=False), "range"),
        (can.Message(arbitration_id=0x110, is_remote_frame=True, dlc=4, is_extended_id=False), "remote"),
    ])
    def test_bad_frames_are_rejected_by_kind(self, frame, kind):
        with pytest.raises(FrameReject) as info:
            DbcCodec(None, "HOST").decode(frame)
        assert info.value.kind == kind

    def test_missing_or_broken_dbc_is_a_config_error(self, tmp_path):
        with pytest.raises(ConfigError, match="not found"):
            DbcCodec(tmp_path / "nope.dbc", "HOST")
        bad = tmp_path / "bad.dbc"
        bad.write_text("this is not a DBC\n")
        with pytest.raises(ConfigError, match="bad.dbc"):
            DbcCodec(bad, "HOST")
        assert default_dbc().is_file()


def test_unknown_interface_is_a_config_error_naming_the_interface():
    from lbg_net.bus.config import build

    with pytest.raises(ConfigError, match="socketkan"):
        build(CanWheelPedalParams, {"bus": {"interface": "socketkan"}}, file="x.yaml", key="services.wheel.device")


def test_absent_socketcan_interface_is_a_device_error_with_a_hint():
    dev = CanWheelPedal(CanWheelPedalParams(bus=CanBusConfig("socketcan", "lbgnone0", 500_000)))
    with pytest.raises(DeviceError, match="lbgnone0") as info:
        dev.open()
    # says what to do: `ip link ...` where SocketCAN exists, `modprobe can_raw` where it does not
    assert "ip -details link" in str(info.value) or "modprobe can_raw" in str(info.value)


# ----------------------------------------------------------------------------- back to back

class TestBackToBack:
    """The driver against the simulated ECU on one bus."""

    interface = "virtual"

    @pytest.fixture
    def channels(self):
        name = f"lbg-test-{os.getpid()}-{next(_channels)}"
        return name, name

    @pytest.fixture
    def ecu(self, channels):
        bitrate = None if self.interface == "virtual" else 500_000
        ecu = SimEcu(SimEcuParams(bus=CanBusConfig(self.interface, channels[1], bitrate), host_timeout_s=0.05))
        ecu.start()
        yield ecu
        ecu.stop()

    @pytest.fixture
    def dev(self, channels, ecu):
        bitrate = None if self.interface == "virtual" else 500_000
        dev = CanWheelPedal(CanWheelPedalParams(
            bus=CanBusConfig(self.interface, channels[0], bitrate),
            state_timeout_s=0.05, heartbeat_timeout_s=0.1, bus_error_hold_s=0.1))
        dev.open()
        yield dev
        dev.close()

    @pytest.fixture
    def raw(self, channels):
        """A third node on the device's bus, for frames the ECU would never send."""
        bitrate = None if self.interface == "virtual" else 500_000
        bus = CanBusConfig(self.interface, channels[0], bitrate).open()
        yield bus
        bus.shutdown()

    def test_healthy_after_open_and_torque_moves_the_wheel(self, dev, ecu):
        assert dev.read().fault == 0
        sent = drive(dev, 0.8, 0.6, 0.3)
        assert sent == pytest.approx((0.8, 0.6), abs=0.0006)
        assert ecu.state == ECU_READY
        assert ecu.applied == pytest.approx((0.8, 0.6), abs=0.0006)
        s = dev.read()
        assert s.steer_rad > 0.1 and s.steer_rate_rad_s > 0.0  # + torque turns left (+)
        assert s.pedal_rad > 0.05  # pushed down towards its end stop
        # the reading is the ECU's physics, quantised by the DBC scale
        assert wait_for(lambda: abs(dev.read().steer_rad - ecu.sim.read().steer_rad) < 0.05)

    def test_torque_is_clamped_to_the_device_limits(self, dev, ecu):
        sent = drive(dev, 100.0, -100.0, 0.1)
        lim = (dev.steer_limits.force_max, -dev.pedal_limits.force_max)
        assert sent == pytest.approx(lim, abs=1e-3)
        assert ecu.commanded == pytest.approx(lim, abs=1e-3)
        assert drive(dev, math.nan, math.nan, 0.05) == (0.0, 0.0)
        assert ecu.commanded == (0.0, 0.0)

    def test_ecu_zeroes_the_motors_when_the_host_goes_quiet(self, dev, ecu):
        drive(dev, 1.0, 0.0, 0.1)
        assert ecu.applied[0] == pytest.approx(1.0, abs=1e-3)
        assert wait_for(lambda: ecu.state == ECU_SAFE_STOP and ecu.applied == (0.0, 0.0), 1.0)
        assert wait_for(lambda: dev.status()["ecu_state"] == "SAFE_STOP", 1.0)  # and says so on the bus

    def test_bad_frames_are_counted_and_change_nothing(self, dev, ecu, raw):
        ecu.pause()
        assert wait_for(lambda: dev.read().fault & FAULT_NO_STATE)
        time.sleep(0.02)  # in-flight frames land
        before = dev.read()
        frames = [
            can.Message(arbitration_id=0x7FF, data=b"\1\2\3\4", is_extended_id=False),         # unknown id
            can.Message(arbitration_id=0x110, data=b"\1\2", is_extended_id=False),             # short
            can.Message(arbitration_id=0x190, data=bytes([9] + [0] * 7), is_extended_id=False),  # bad page
            can.Message(arbitration_id=0x110, data=b"\x00\x80\0\0", is_extended_id=False),      # -16.38 rad
            can.Message(arbitration_id=0x111, data=b"\x00\x80\0\0", is_extended_id=False),      # pedal -3.3 rad
        ]
        for f in frames:
            raw.send(f)
        want = {"unknown_id": 1, "dlc": 1, "decode": 1, "range": 2}
        assert wait_for(lambda: all(dev.rejects.get(k, 0) >= n for k, n in want.items()))
        assert {k: dev.rejects[k] for k in want} == want
        after = dev.read()
        assert (after.steer_rad, after.pedal_rad) == (before.steer_rad, before.pedal_rad)
        assert after.fault & FAULT_NO_STATE  # a rejected frame is not a sign of life
        assert dev.write_torque(1.0, 1.0) == (0.0, 0.0)
        ecu.resume()
        assert wait_for(lambda: dev.read().fault == 0)

    def test_timeout_faults_zeroes_torque_and_recovers(self, dev, ecu):
        assert drive(dev, 0.5, 0.0, 0.05)[0] == pytest.approx(0.5, abs=1e-3)
        ecu.pause()
        assert wait_for(lambda: dev.read().fault & FAULT_NO_STATE, 1.0)
        assert wait_for(lambda: dev.read().fault & FAULT_NO_STATUS, 1.0)
        assert drive(dev, 0.5, 0.5, 0.05) == (0.0, 0.0)
        assert ecu.commanded == (0.0, 0.0)  # what went on the wire was zero too
        ecu.resume()
        assert wait_for(lambda: dev.read().fault == 0, 1.0)
        assert drive(dev, 0.5, 0.0, 0.05)[0] == pytest.approx(0.5, abs=1e-3)

    def test_ecu_fault_word_faults_and_recovers(self, dev, ecu):
        ecu.set_fault_word(0x0005)  # steer overcurrent + overtemperature
        assert wait_for(lambda: dev.read().fault & FAULT_ECU, 1.0)
        assert dev.read().fault >> ECU_WORD_SHIFT == 0x0005
        assert fault_word_names(dev.read().fault >> ECU_WORD_SHIFT) == ["steer_overcurrent", "overtemperature"]
        assert drive(dev, 1.0, 1.0, 0.05) == (0.0, 0.0)
        assert ecu.applied == (0.0, 0.0)
        ecu.set_fault_word(0)
        assert wait_for(lambda: dev.read().fault == 0, 1.0)
        assert drive(dev, 0.3, 0.0, 0.05)[0] == pytest.approx(0.3, abs=1e-3)

    def test_ecu_restart_recovers(self, dev, ecu, channels):
        ecu.stop()  # power cycle: the ECU goes away entirely
        assert wait_for(lambda: dev.read().fault & FAULT_NO_STATE, 1.0)
        ecu.start()
        assert wait_for(lambda: dev.read().fault == 0, 2.0)

    def test_bus_off_error_frame_faults_then_recovers(self, dev, ecu, raw):
        if self.interface != "virtual":
            pytest.skip("error frames cannot be injected on a real bus")
        raw.send(can.Message(arbitration_id=CAN_ERR_BUSOFF, is_error_frame=True, dlc=8, data=bytes(8)))
        assert wait_for(lambda: dev.read().fault & FAULT_BUS, 1.0)
        assert dev.bus_errors.get("error_frame:bus_off") == 1
        assert drive(dev, 1.0, 0.0, 0.02) == (0.0, 0.0)
        raw.send(can.Message(arbitration_id=CAN_ERR_RESTARTED, is_error_frame=True, dlc=8, data=bytes(8)))
        assert wait_for(lambda: dev.read().fault == 0, 1.0)  # hold time over, frames flowing
        assert dev.bus_errors.get("restarted") == 1
        assert drive(dev, 1.0, 0.0, 0.02)[0] == pytest.approx(1.0, abs=1e-3)

    def test_close_zeroes_and_is_idempotent(self, dev, ecu):
        drive(dev, 1.0, 0.0, 0.05)
        dev.close()
        assert wait_for(lambda: ecu.commanded == (0.0, 0.0), 0.5)
        assert ecu.host_state == 0  # HOST_Heartbeat IDLE was the last word
        dev.close()
        assert dev.read().fault == FAULT_CLOSED
        assert dev.write_torque(1.0, 1.0) == (0.0, 0.0)


HW_INTERFACE = os.environ.get("LBG_CAN_INTERFACE")
HW_CHANNEL = os.environ.get("LBG_CAN_CHANNEL")


@pytest.mark.skipif(not (HW_INTERFACE and HW_CHANNEL), reason="set LBG_CAN_INTERFACE and LBG_CAN_CHANNEL")
class TestBackToBackHardware(TestBackToBack):
    """The same tests on a real adapter (socketcan vcan0, or two cabled adapters)."""

    interface = HW_INTERFACE or "socketcan"

    @pytest.fixture
    def channels(self):
        return HW_CHANNEL, os.environ.get("LBG_CAN_ECU_CHANNEL", HW_CHANNEL)


# ----------------------------------------------------------------------------- can_sim driver

def test_can_sim_driver_runs_the_physics_and_forwards_the_operator():
    dev = SimEcuWheelPedal(SimEcuWheelPedalParams())
    dev.open()
    try:
        assert dev.read().fault == 0
        # the operator turns right until the wheel is past -0.1 rad (0.3 s on an idle host;
        # however long the ECU thread takes on a busy one)
        def turned() -> bool:
            dev.write_torque(0.0, 0.0)
            dev.apply_human(-0.8, 0.0)
            return dev.read().steer_rad < -0.1
        assert wait_for(turned, timeout_s=30.0), dev.read()
    finally:
        dev.close()
    assert dev.ecu.cycles > 0  # the turn came from the ECU's physics steps (none: no motion)


# ----------------------------------------------------------------------------- service over Zenoh

def test_wheel_pedal_service_with_can_sim_over_zenoh(monkeypatch):
    """WheelPedalService + driver can_sim on a real loopback Zenoh session: an impedance
    command pulls the wheel to its setpoint, and the published state shows it."""
    import threading

    from lbg_net.services.wheel import WheelPedalParams, WheelPedalService

    from lbg_net.bus.config import SessionConfig
    from lbg_net.ops.launch import free_port
    from lbg_net.bus.messages import IMPEDANCE_STEER, WHEEL_STATE, ImpedanceCommand
    from lbg_net.bus.transport import HUB_ENV, Bus

    monkeypatch.delenv(HUB_ENV, raising=False)
    endpoint = f"tcp/127.0.0.1:{free_port()}"
    service_bus = Bus.open(SessionConfig(listen=(endpoint,)), "rigcan")
    svc = WheelPedalService("wheel", "rigcan", WheelPedalParams(), service_bus, SimEcuWheelPedal())
    runner = threading.Thread(target=svc.run, daemon=True)
    runner.start()
    client = Bus.open(SessionConfig(listen=(f"tcp/127.0.0.1:{free_port()}",), connect=(endpoint,)), "rigcan")
    states = []
    client.subscriber(WHEEL_STATE, states.append)
    pub = client.publisher(IMPEDANCE_STEER)
    try:
        assert wait_for(lambda: len(states) > 50, 5.0), "no WheelPedalState from the service"
        assert abs(states[-1].steer_rad) < 0.01 and states[-1].fault == 0
        seq = itertools.count(1)
        end = time.monotonic() + 1.0
        while time.monotonic() < end:
            now = time.monotonic()
            pub.put(ImpedanceCommand(seq=next(seq), stamp_s=now, axis="steer", stiffness=6.0, damping=0.6,
                                     setpoint_rad=0.5, setpoint_rate_rad_s=0.0, force_limit=3.0,
                                     valid_until_s=now + 0.2))
            time.sleep(0.02)
        last = states[-1]
        # equilibrium of K=6 against the 0.3 N·m/rad autocentre spring: 6·0.5/6.3 = 0.476 rad
        assert 0.3 < last.steer_rad < 0.55
        assert max(s.steer_torque_nm for s in states) > 1.0  # the guidance torque was rendered and sent
        assert all(s.fault == 0 for s in states[-100:])
    finally:
        svc.request_stop()
        runner.join(timeout=5.0)
        client.close()
    assert not runner.is_alive()
    assert svc.device.ecu.commanded == (0.0, 0.0)  # safe_stop's last word to the ECU was zero torque


# ----------------------------------------------------------------------------- shipped setups

CONFIGS = Path(__file__).resolve().parents[2] / "configs"


def test_shipped_can_setups_validate():
    from lbg_net.services import load_setup

    station = load_setup(CONFIGS / "operator_station_can.yaml")  # resolves driver + device params
    wheel = station.services["wheel"]
    assert (wheel.driver, wheel.device["bus"]["interface"], wheel.device["bus"]["channel"]) == ("can", "socketcan", "can0")
    sim = load_setup(CONFIGS / "sim_teleop.yaml")
    can_sim = load_setup(CONFIGS / "sim_teleop_can.yaml")
    assert can_sim.services["wheel"].driver == "can_sim"
    # the same setup but for the wheel's driver
    assert {n: dataclasses.replace(e, driver="x") if n == "wheel" else e for n, e in can_sim.services.items()} == \
        {n: dataclasses.replace(e, driver="x") if n == "wheel" else e for n, e in sim.services.items()}
    assert (can_sim.rig, can_sim.session) == (sim.rig, sim.session)


@pytest.mark.slow
def test_demo_with_can_sim_finishes_the_track(tmp_path):
    """The shipped CAN setup on the slalom's first two cones (conftest short_slalom): the
    CAN wheel's loop to the finish line is tested, not the track's length."""
    from lbg_net.ops.demo import drive_once
    from tests.conftest import setup_on_world, short_slalom

    setup = setup_on_world(CONFIGS / "sim_teleop_can.yaml", short_slalom(tmp_path), tmp_path)
    obs, launcher = drive_once(setup, timeout_s=90.0)
    assert not launcher.failed
    assert obs.finished_s is not None, "the robot did not reach the finish line"
    assert obs.health["wheel"].rate_hz == pytest.approx(500.0)
