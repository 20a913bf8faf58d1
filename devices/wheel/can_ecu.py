"""A simulated wheel/pedal ECU speaking the DBC on a python-can bus.

It runs :class:`~lbg_net.devices.wheel.sim.SimWheelPedal` physics at ``rate_hz``
in its own thread: each cycle it takes the newest torque command, applies it (zero when
no command came for ``host_timeout_s``, or while a fault is injected), integrates, and
sends ECU_SteerState + ECU_PedalState; ECU_Status every ``1/status_hz`` and one ECU_Info
page every ``1/info_hz``. Use it in-process (tests, ``driver: can_sim``) or against a
real adapter (``bus: {interface: socketcan, channel: vcan0}``).

Test hooks: :meth:`pause`/:meth:`resume` (stop/restart sending, physics keeps running),
:meth:`set_fault_word`, :meth:`apply_human`.
"""

from __future__ import annotations

import itertools
import sys
import threading
from dataclasses import dataclass
from pathlib import Path

import can
from lbg_net.devices.wheel.can_bus import CanBusConfig
from lbg_net.devices.wheel.can_codec import DbcCodec, FrameReject
from lbg_net.devices.wheel.sim import SimWheelPedal, SimWheelPedalParams

from lbg_net.bus.config import positive
from lbg_net.bus.runtime import RateLoop

ECU_INIT, ECU_READY, ECU_FAULT, ECU_SAFE_STOP = 0, 1, 2, 3


@dataclass(frozen=True)
class SimEcuParams:
    bus: CanBusConfig = CanBusConfig(interface="virtual", channel="lbg-sim-ecu", bitrate=None)
    dbc: Path | None = None
    rate_hz: float = 500.0
    status_hz: float = 100.0
    info_hz: float = 3.0
    host_timeout_s: float = 0.05
    sim: SimWheelPedalParams = SimWheelPedalParams()
    firmware: tuple[int, int] = (1, 0)

    def __post_init__(self) -> None:
        for name in ("rate_hz", "status_hz", "info_hz", "host_timeout_s"):
            positive(name, getattr(self, name))


class SimEcu:
    def __init__(self, params: SimEcuParams = SimEcuParams()):
        self.params = params
        self.codec = DbcCodec(params.dbc, "ECU")
        self.sim = SimWheelPedal(params.sim)
        self.rejects: dict[str, int] = {}
        self.commanded = (0.0, 0.0)      # newest torque command received
        self.applied = (0.0, 0.0)        # what the motors got in the last cycle
        self.host_state = 0
        self.state = ECU_INIT
        self.fault_word = 0
        self.cycles = 0
        self._last_cmd_t = float("-inf")
        self._bus: can.BusABC | None = None
        self._stop = threading.Event()
        self._silent = threading.Event()
        self._thread: threading.Thread | None = None
        self._counter = itertools.count()
        self._info_page = itertools.cycle((0, 1, 2))
        self._next_status = self._next_info = 0.0

    # -- lifecycle ---------------------------------------------------------------
    def start(self) -> None:
        if self._thread is not None:
            return
        self._bus = self.params.bus.open()
        self._stop.clear()
        self._thread = threading.Thread(target=self._run, name=f"sim-ecu-{self.params.bus.channel}", daemon=True)
        self._thread.start()

    def stop(self) -> None:
        if self._thread is None:
            return
        self._stop.set()
        self._thread.join(timeout=1.0)
        self._thread = None
        self._drain(float("-inf"))  # frames already on the wire count as received (commanded)
        self._bus.shutdown()
        self._bus = None

    def _run(self) -> None:
        RateLoop(self.params.rate_hz).run(self._cycle, self._stop)

    # -- test hooks ----------------------------------------------------------------
    def pause(self) -> None:
        """Stop sending (as if the ECU hung or the cable came off); physics runs on."""
        self._silent.set()

    def resume(self) -> None:
        self._silent.clear()

    def set_fault_word(self, word: int) -> None:
        """Report ``word`` in ECU_Status (0 clears); the motors are off while it is set."""
        self.fault_word = word & 0xFFFF

    def apply_human(self, steer_torque_nm: float, pedal_force_n: float) -> None:
        self.sim.apply_human(steer_torque_nm, pedal_force_n)

    # -- one servo cycle ---------------------------------------------------------------
    def _cycle(self, now: float) -> None:
        self._drain(now)
        host_alive = now - self._last_cmd_t <= self.params.host_timeout_s
        if self.fault_word:
            self.state = ECU_FAULT
        else:
            self.state = ECU_READY if host_alive else ECU_SAFE_STOP
        torque = self.commanded if self.state == ECU_READY else (0.0, 0.0)
        self.applied = self.sim.write_torque(*torque)
        self.sim.step(1.0 / self.params.rate_hz)
        self.cycles += 1
        if not self._silent.is_set():
            self._send_state(now)

    def _drain(self, now: float) -> None:
        while True:
            try:
                msg = self._bus.recv(timeout=0.0)
            except can.CanError:
                self.rejects["recv"] = self.rejects.get("recv", 0) + 1
                return
            if msg is None:
                return
            if msg.is_error_frame:
                continue
            try:
                d = self.codec.decode(msg)
            except FrameReject as exc:
                self.rejects[exc.kind] = self.rejects.get(exc.kind, 0) + 1
                continue
            if d.name == "HOST_TorqueCmd":
                self.commanded = (d.values["SteerTorqueCmd"], d.values["PedalTorqueCmd"])
                self._last_cmd_t = now
            elif d.name == "HOST_Heartbeat":
                self.host_state = int(d.values["HostState"])

    def _send_state(self, now: float) -> None:
        s = self.sim.read()
        frames = [
            ("ECU_SteerState", {"SteerAngle": s.steer_rad, "SteerRate": s.steer_rate_rad_s}),
            ("ECU_PedalState", {"PedalAngle": s.pedal_rad, "PedalRate": s.pedal_rate_rad_s}),
        ]
        if now >= self._next_status:
            self._next_status = now + 1.0 / self.params.status_hz
            frames.append(("ECU_Status", {"EcuCounter": next(self._counter) % 256, "EcuState": self.state,
                                          "FaultWord": self.fault_word}))
        if now >= self._next_info:
            self._next_info = now + 1.0 / self.params.info_hz
            frames.append(("ECU_Info", self._info(next(self._info_page))))
        for name, values in frames:
            msg, _ = self.codec.encode(name, values)
            try:
                self._bus.send(msg, timeout=0.005)
            except can.CanError:
                self.rejects["send"] = self.rejects.get("send", 0) + 1

    def _info(self, page: int) -> dict[str, float]:
        if page == 0:
            return {"InfoPage": 0, "FirmwareMajor": self.params.firmware[0], "FirmwareMinor": self.params.firmware[1]}
        if page == 1:
            # a motor warms with the torque it renders (a toy model, enough for diagnostics)
            return {"InfoPage": 1, "SteerMotorTemp": 30.0 + 5.0 * abs(self.applied[0]),
                    "PedalMotorTemp": 30.0 + 5.0 * abs(self.applied[1])}
        return {"InfoPage": 2, "SupplyVoltage": 24.0}


def main(argv: list[str] | None = None) -> int:
    """``python -m lbg_net.devices.wheel.can_ecu --interface socketcan --channel vcan0``:
    a stand-in ECU on a real (or vcan) interface, to test the host side without hardware."""
    import argparse

    ap = argparse.ArgumentParser(prog="python -m lbg_net.devices.wheel.can_ecu", description=main.__doc__)
    ap.add_argument("--interface", default="socketcan")
    ap.add_argument("--channel", default="vcan0")
    ap.add_argument("--bitrate", type=int, default=None)
    ap.add_argument("--duration", type=float, default=None, help="stop after S seconds (default: Ctrl-C)")
    args = ap.parse_args(argv)
    from lbg_net.errors import LbgError

    try:
        ecu = SimEcu(SimEcuParams(bus=CanBusConfig(args.interface, args.channel, args.bitrate)))
        ecu.start()
    except (LbgError, ValueError) as exc:
        print(f"sim ECU: {exc}", file=sys.stderr)
        return 1
    print(f"simulated wheel/pedal ECU on {ecu.params.bus.describe()} (Ctrl-C stops)", flush=True)
    stop = threading.Event()
    try:
        stop.wait(args.duration)
    except KeyboardInterrupt:
        pass
    finally:
        ecu.stop()
    print(f"{ecu.cycles} cycles, rejected {ecu.rejects or 'nothing'}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
