"""Wheel/pedal over CAN: python-can for the bus, the DBC (``configs/can/lbg_wheel_pedal.dbc``)
through cantools for the frames.

A reception thread keeps the latest decoded angle/rate/status values; :meth:`read`
returns them with a fault bit field, and while any fault is set the torque sent is
zero. Faults clear by themselves when what caused them goes away (frames return, the
ECU's fault word clears, no more bus errors for ``bus_error_hold_s``).

``sample.fault`` bits (low 16) and the ECU's own fault word (high 16, see the DBC):

====================  =====================================================================
``FAULT_NO_STATE``    no steer or pedal state frame for ``state_timeout_s``
``FAULT_NO_STATUS``   no ECU heartbeat (ECU_Status) for ``heartbeat_timeout_s``
``FAULT_BUS``         error frame, bus-off/error state, or a send/receive failure, in the
                      last ``bus_error_hold_s``
``FAULT_ECU``         the ECU reports EcuState FAULT or a non-zero FaultWord
``FAULT_CLOSED``      the device is not open
====================  =====================================================================

Frames that are not usable (unknown id, wrong DLC, decode error, out-of-range signal,
remote frame) are dropped and counted in ``rejects``; bus-level problems are counted in
``bus_errors``. Neither ever raises into the reception thread or commands a motor.

``driver: can_sim`` (:class:`SimEcuWheelPedal`) is the same driver talking to a
simulated ECU (:mod:`.can_ecu`) on a python-can virtual channel in this process.
"""

from __future__ import annotations

import itertools
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path

import can
from lbg_net.devices.wheel.base import WheelPedalDevice, WheelPedalSample
from lbg_net.devices.wheel.can_bus import CanBusConfig, error_classes, is_restart_only
from lbg_net.devices.wheel.can_codec import DbcCodec, FrameReject
from lbg_net.devices.wheel.sim import SimWheelPedalParams

from lbg_net.bus.config import positive
from lbg_net.control.limits import AxisLimits
from lbg_net.errors import DeviceError

FAULT_NO_STATE = 1 << 0
FAULT_NO_STATUS = 1 << 1
FAULT_BUS = 1 << 2
FAULT_ECU = 1 << 3
FAULT_CLOSED = 1 << 4
ECU_WORD_SHIFT = 16

#: FaultWord bit names, bit 0 first (see the DBC's comment on ECU_Status.FaultWord)
FAULT_WORD_BITS = ("steer_overcurrent", "pedal_overcurrent", "overtemperature", "encoder",
                   "undervoltage", "emergency_stop", "watchdog")

ECU_STATE_FAULT = 2
HOST_IDLE, HOST_ACTIVE = 0, 1

#: how often the reception thread asks adapters that know it (pcan, kvaser...) for the bus state
STATE_POLL_S = 0.1


def fault_word_names(word: int) -> list[str]:
    """The set bits of an ECU FaultWord, by name (``bit<n>`` for reserved ones)."""
    return [FAULT_WORD_BITS[i] if i < len(FAULT_WORD_BITS) else f"bit{i}" for i in range(16) if word >> i & 1]


@dataclass(frozen=True)
class CanWheelPedalParams:
    bus: CanBusConfig = CanBusConfig()
    dbc: Path | None = None                 # default: the shipped lbg_wheel_pedal.dbc
    state_timeout_s: float = 0.05           # 25 missed 2 ms state frames
    heartbeat_timeout_s: float = 0.1        # 10 missed 10 ms ECU heartbeats
    bus_error_hold_s: float = 0.2
    host_heartbeat_hz: float = 50.0
    open_wait_s: float = 0.5                # open() waits this long for the first frames
    steer_torque_max_nm: float = 3.0
    pedal_torque_max_nm: float = 2.0
    stiffness_max: float = 30.0
    damping_max: float = 3.0

    def __post_init__(self) -> None:
        for name in ("state_timeout_s", "heartbeat_timeout_s", "bus_error_hold_s", "host_heartbeat_hz"):
            positive(name, getattr(self, name))


@dataclass
class _Latest:
    """What the reception thread last decoded (monotonic receive times; -inf = never)."""

    steer: float = 0.0
    steer_rate: float = 0.0
    pedal: float = 0.0
    pedal_rate: float = 0.0
    steer_t: float = float("-inf")
    pedal_t: float = float("-inf")
    status_t: float = float("-inf")
    ecu_state: int = 0
    ecu_counter: int = 0
    fault_word: int = 0
    bus_fault_until: float = float("-inf")
    info: dict[str, float] = field(default_factory=dict)


class CanWheelPedal(WheelPedalDevice):
    Params = CanWheelPedalParams

    @classmethod
    def torque_maxima(cls, params: CanWheelPedalParams) -> tuple[float, float]:
        return params.steer_torque_max_nm, params.pedal_torque_max_nm

    def __init__(self, params: CanWheelPedalParams = CanWheelPedalParams()):
        self.params = p = params
        self.steer_limits = AxisLimits(k_max=p.stiffness_max, b_max=p.damping_max, force_max=p.steer_torque_max_nm)
        self.pedal_limits = AxisLimits(k_max=p.stiffness_max, b_max=p.damping_max, force_max=p.pedal_torque_max_nm)
        self.codec = DbcCodec(p.dbc, "HOST")
        self.rejects: dict[str, int] = {}
        self.bus_errors: dict[str, int] = {}
        self.frames: dict[str, int] = {}
        self.last_reject = ""
        self._lock = threading.Lock()
        self._latest = _Latest()
        self._bus: can.BusABC | None = None
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self._last_sent = (0.0, 0.0)
        self._hb_counter = itertools.count()
        self._next_hb = 0.0

    # -- lifecycle -------------------------------------------------------------
    def open(self) -> None:
        if self._bus is not None:
            return
        self._bus = self.params.bus.open()
        self._stop.clear()
        self._thread = threading.Thread(target=self._rx_loop, name=f"can-rx-{self.params.bus.channel}", daemon=True)
        self._thread.start()
        self.wait_ready(self.params.open_wait_s)

    def close(self) -> None:
        if self._bus is None:
            return
        try:
            self.write_torque(0.0, 0.0)
            self._send_heartbeat(HOST_IDLE)
        finally:
            self._stop.set()
            if self._thread is not None:
                self._thread.join(timeout=1.0)
            self._bus.shutdown()
            self._bus = None

    def wait_ready(self, timeout_s: float) -> bool:
        """Wait until state frames and the ECU heartbeat are fresh; True if they are."""
        deadline = time.monotonic() + timeout_s
        while True:
            if not self.fault_bits() & (FAULT_NO_STATE | FAULT_NO_STATUS | FAULT_CLOSED):
                return True
            if time.monotonic() >= deadline:
                return False
            time.sleep(0.005)

    # -- reading ----------------------------------------------------------------
    def read(self) -> WheelPedalSample:
        with self._lock:
            s = self._latest
            sample = (s.steer, s.steer_rate, s.pedal, s.pedal_rate)
        return WheelPedalSample(*sample, fault=self.fault_bits())

    def fault_bits(self, now: float | None = None) -> int:
        now = time.monotonic() if now is None else now
        if self._bus is None:
            return FAULT_CLOSED
        p = self.params
        with self._lock:
            s = self._latest
            bits = 0
            if now - s.steer_t > p.state_timeout_s or now - s.pedal_t > p.state_timeout_s:
                bits |= FAULT_NO_STATE
            if now - s.status_t > p.heartbeat_timeout_s:
                bits |= FAULT_NO_STATUS
            if now < s.bus_fault_until:
                bits |= FAULT_BUS
            if s.ecu_state == ECU_STATE_FAULT or s.fault_word:
                bits |= FAULT_ECU | (s.fault_word << ECU_WORD_SHIFT)
        return bits

    def status(self) -> dict[str, object]:
        """ECU heartbeat and diagnostics as last received (for probes and logs)."""
        names = self.codec.message("ECU_Status").get_signal_by_name("EcuState").choices or {}
        with self._lock:
            s = self._latest
            return {"ecu_state": str(names.get(s.ecu_state, s.ecu_state)), "ecu_counter": s.ecu_counter,
                    "fault_word": s.fault_word, **s.info}

    # -- writing ----------------------------------------------------------------
    def write_torque(self, steer_nm: float, pedal_nm: float) -> tuple[float, float]:
        """Clamp (device limits, then DBC range), zero while faulted, send; returns what was sent."""
        super().write_torque(steer_nm, pedal_nm)
        return self._last_sent

    def _write_torque(self, steer_nm: float, pedal_nm: float) -> None:
        if self._bus is None:
            self._last_sent = (0.0, 0.0)
            return
        now = time.monotonic()
        if self.fault_bits(now):
            steer_nm = pedal_nm = 0.0
        msg, sent = self.codec.encode("HOST_TorqueCmd", {"SteerTorqueCmd": steer_nm, "PedalTorqueCmd": pedal_nm})
        self._last_sent = (sent["SteerTorqueCmd"], sent["PedalTorqueCmd"]) if self._send(msg) else (0.0, 0.0)
        if now >= self._next_hb:
            self._next_hb = now + 1.0 / self.params.host_heartbeat_hz
            self._send_heartbeat(HOST_ACTIVE)

    def _send_heartbeat(self, state: int) -> None:
        msg, _ = self.codec.encode("HOST_Heartbeat", {"HostCounter": next(self._hb_counter) % 256, "HostState": state})
        self._send(msg)

    def _send(self, msg: can.Message) -> bool:
        try:
            self._bus.send(msg, timeout=0.005)
            return True
        except can.CanError as exc:
            self._bus_problem("send", repr(exc))
            return False

    # -- reception thread ---------------------------------------------------------
    def _rx_loop(self) -> None:
        bus = self._bus
        next_state_poll = 0.0
        while not self._stop.is_set():
            try:
                msg = bus.recv(timeout=0.02)
            except (can.CanError, OSError, ValueError) as exc:
                self._bus_problem("recv", repr(exc))
                self._stop.wait(0.01)
                continue
            now = time.monotonic()
            if msg is not None:
                self.on_frame(msg, now)
            if now >= next_state_poll:
                next_state_poll = now + STATE_POLL_S
                self._poll_bus_state(bus)

    def _poll_bus_state(self, bus: can.BusABC) -> None:
        try:
            state = bus.state
        except (NotImplementedError, can.CanError, OSError):
            return
        if state == can.BusState.ERROR:
            self._bus_problem("bus_state_error", "adapter reports bus-off/error state")

    def _bus_problem(self, kind: str, detail: str) -> None:
        # called from the servo thread (send) and the reception thread: count under the lock
        with self._lock:
            self.bus_errors[kind] = self.bus_errors.get(kind, 0) + 1
            self.last_reject = f"{kind}: {detail}"
            self._latest.bus_fault_until = time.monotonic() + self.params.bus_error_hold_s

    def _reject(self, kind: str, detail: str) -> None:
        self.rejects[kind] = self.rejects.get(kind, 0) + 1
        self.last_reject = f"{kind}: {detail}"

    def on_frame(self, msg: can.Message, now: float) -> None:
        """Handle one received frame (called by the reception thread)."""
        if msg.is_error_frame:
            if is_restart_only(msg):
                self.bus_errors["restarted"] = self.bus_errors.get("restarted", 0) + 1
            else:
                self._bus_problem("error_frame:" + "+".join(error_classes(msg)), f"id 0x{msg.arbitration_id:x}")
            return
        try:
            d = self.codec.decode(msg)
        except FrameReject as exc:
            self._reject(exc.kind, exc.detail)
            return
        v = d.values
        self.frames[d.name] = self.frames.get(d.name, 0) + 1
        with self._lock:
            s = self._latest
            if d.name == "ECU_SteerState":
                s.steer, s.steer_rate, s.steer_t = v["SteerAngle"], v["SteerRate"], now
            elif d.name == "ECU_PedalState":
                s.pedal, s.pedal_rate, s.pedal_t = v["PedalAngle"], v["PedalRate"], now
            elif d.name == "ECU_Status":
                s.ecu_counter, s.ecu_state = int(v["EcuCounter"]), int(v["EcuState"])
                s.fault_word, s.status_t = int(v["FaultWord"]), now
            elif d.name == "ECU_Info":
                s.info.update({k: val for k, val in v.items() if k != "InfoPage"})

    # -- probe (the base class's probe() opens, samples, calls describe()) -------------
    def describe(self) -> list[str]:
        """Probe details: bus, frames seen, ECU status, counters."""
        if not self.wait_ready(0.0) and not any(self.frames.values()):
            raise DeviceError(f"CAN {self.params.bus.describe()}: no frames from the ECU within "
                              f"{self.params.open_wait_s} s (ECU powered? bitrate right? termination fitted? "
                              f"same DBC? {self._reject_summary()})")
        st = self.status()
        lines = [f"bus {self.params.bus.describe()}, DBC {self.codec.path.name}",
                 "frames " + ", ".join(f"{k} {n}" for k, n in sorted(self.frames.items())),
                 "ECU " + ", ".join(f"{k}={v:g}" if isinstance(v, float) else f"{k}={v}" for k, v in st.items())]
        if st["fault_word"]:
            lines.append(f"ECU FAULT 0x{st['fault_word']:04x}: {', '.join(fault_word_names(st['fault_word']))}")
        if self.rejects or self.bus_errors:
            lines.append(self._reject_summary())
        return lines

    def _reject_summary(self) -> str:
        parts = [f"{k} {n}" for k, n in {**self.rejects, **self.bus_errors}.items()]
        return ("rejected: " + ", ".join(parts) + f" (last: {self.last_reject})") if parts else "nothing rejected"


# ------------------------------------------------------------------------- simulated ECU

_sim_channels = itertools.count()


@dataclass(frozen=True)
class SimEcuWheelPedalParams:
    """``driver: can_sim``: the CAN driver plus a simulated ECU on a virtual channel in
    this process. ``channel`` "" picks a channel name unique to this device."""

    channel: str = ""
    sim: SimWheelPedalParams = SimWheelPedalParams()
    rate_hz: float = 500.0
    host_timeout_s: float = 0.05
    state_timeout_s: float = 0.05
    heartbeat_timeout_s: float = 0.1
    dbc: Path | None = None

    def __post_init__(self) -> None:
        positive("rate_hz", self.rate_hz)


class SimEcuWheelPedal(CanWheelPedal):
    """The full CAN path (DBC encode -> virtual bus -> ECU -> virtual bus -> decode)
    around :class:`~lbg_net.devices.wheel.sim.SimWheelPedal` physics."""

    Params = SimEcuWheelPedalParams

    @classmethod
    def torque_maxima(cls, params: SimEcuWheelPedalParams) -> tuple[float, float]:
        return params.sim.steer_torque_max_nm, params.sim.pedal_torque_max_nm

    def __init__(self, params: SimEcuWheelPedalParams = SimEcuWheelPedalParams()):
        from lbg_net.devices.wheel.can_ecu import SimEcu, SimEcuParams

        channel = params.channel or f"lbg-can-sim-{id(self):x}-{next(_sim_channels)}"
        bus = CanBusConfig(interface="virtual", channel=channel, bitrate=None)
        self.sim_params = params
        self.ecu = SimEcu(SimEcuParams(bus=bus, dbc=params.dbc, rate_hz=params.rate_hz,
                                       host_timeout_s=params.host_timeout_s, sim=params.sim))
        super().__init__(CanWheelPedalParams(
            bus=bus, dbc=params.dbc, state_timeout_s=params.state_timeout_s,
            heartbeat_timeout_s=params.heartbeat_timeout_s,
            steer_torque_max_nm=params.sim.steer_torque_max_nm, pedal_torque_max_nm=params.sim.pedal_torque_max_nm,
            stiffness_max=params.sim.stiffness_max, damping_max=params.sim.damping_max,
        ))

    def open(self) -> None:
        self.ecu.start()
        try:
            super().open()
        except Exception:
            self.ecu.stop()
            raise

    def close(self) -> None:
        try:
            super().close()
        finally:
            self.ecu.stop()

    def apply_human(self, steer_torque_nm: float, pedal_force_n: float) -> None:
        """The simulated operator pushes on the ECU's simulated wheel and pedal."""
        self.ecu.apply_human(steer_torque_nm, pedal_force_n)
