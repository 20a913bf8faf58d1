"""Opening a python-can bus from typed config, and what a CAN error frame means.

Shared by the host driver (:mod:`.can`) and the simulated ECU (:mod:`.can_ecu`).
"""

from __future__ import annotations

import errno
from dataclasses import dataclass

import can

from lbg_net.errors import DeviceError

# Error classes carried in an error frame's id (linux/can/error.h; python-can keeps
# socketcan's layout, and the virtual bus passes whatever a test sends).
CAN_ERR_TX_TIMEOUT = 0x001
CAN_ERR_LOSTARB = 0x002
CAN_ERR_CRTL = 0x004
CAN_ERR_PROT = 0x008
CAN_ERR_TRX = 0x010
CAN_ERR_ACK = 0x020
CAN_ERR_BUSOFF = 0x040
CAN_ERR_BUSERROR = 0x080
CAN_ERR_RESTARTED = 0x100

ERROR_CLASS_NAMES = {
    CAN_ERR_TX_TIMEOUT: "tx_timeout",
    CAN_ERR_LOSTARB: "lost_arbitration",
    CAN_ERR_CRTL: "controller",
    CAN_ERR_PROT: "protocol",
    CAN_ERR_TRX: "transceiver",
    CAN_ERR_ACK: "no_ack",
    CAN_ERR_BUSOFF: "bus_off",
    CAN_ERR_BUSERROR: "bus_error",
    CAN_ERR_RESTARTED: "restarted",
}


def error_classes(msg: can.Message) -> list[str]:
    """Names of the error classes set in an error frame (``["unknown"]`` if none)."""
    names = [name for bit, name in ERROR_CLASS_NAMES.items() if msg.arbitration_id & bit]
    return names or ["unknown"]


def is_restart_only(msg: can.Message) -> bool:
    """The controller left bus-off (informational, not a new error)."""
    return msg.arbitration_id & 0x1FF == CAN_ERR_RESTARTED


@dataclass(frozen=True)
class CanBusConfig:
    """Which CAN adapter to open. ``interface`` is a python-can interface name
    (socketcan, pcan, kvaser, slcan, virtual, ...); ``channel`` its channel (``can0``,
    ``PCAN_USBBUS1``, ``0``, ``/dev/ttyACM0``, any name for virtual). ``bitrate`` is
    passed to adapters that set it themselves; socketcan takes it from ``ip link``
    and the virtual bus has none (leave it null)."""

    interface: str = "socketcan"
    channel: str = "can0"
    bitrate: int | None = 500_000

    def __post_init__(self) -> None:
        if self.interface not in can.VALID_INTERFACES:
            raise ValueError(f"interface {self.interface!r} is not a python-can interface "
                             f"(known: {', '.join(sorted(can.VALID_INTERFACES))})")
        if self.bitrate is not None and not 10_000 <= self.bitrate <= 1_000_000:
            raise ValueError(f"bitrate must be 10000..1000000 bit/s (got {self.bitrate})")

    def describe(self) -> str:
        return f"{self.interface}:{self.channel}"

    def open(self) -> can.BusABC:
        """Open the bus; a :class:`DeviceError` says what is wrong and what to try."""
        kwargs: dict[str, object] = {"interface": self.interface, "channel": self.channel}
        if self.bitrate is not None and self.interface not in ("socketcan", "virtual"):
            kwargs["bitrate"] = self.bitrate
        try:
            return can.Bus(**kwargs)
        except can.CanInterfaceNotImplementedError as exc:
            raise DeviceError(f"CAN {self.describe()}: interface not available here ({exc}); "
                              "install the adapter's driver/library") from None
        except (can.CanError, OSError, ValueError) as exc:
            raise DeviceError(f"CAN {self.describe()}: cannot open: {exc}{open_hint(self, exc)}") from None


def open_hint(cfg: CanBusConfig, exc: BaseException) -> str:
    """A short 'what to try' for the usual reasons an adapter does not open."""
    code = getattr(exc, "errno", None) or getattr(exc, "error_code", None)
    text = str(exc).lower()
    if cfg.interface == "socketcan":
        if code == errno.ENODEV or "no such device" in text:
            return (f" (no network interface {cfg.channel!r}: adapter unplugged or driver not loaded; "
                    "`ip -details link show type can` lists CAN interfaces)")
        if code == errno.ENETDOWN or "network is down" in text:
            return f" (interface down: `sudo ip link set {cfg.channel} type can bitrate {cfg.bitrate or 500000} up`)"
        if code == errno.EAFNOSUPPORT or "address family" in text:
            return " (the kernel has no SocketCAN: `sudo modprobe can_raw`)"
    if code in (errno.EACCES, errno.EPERM) or "permission" in text:
        return " (permission denied: see docs/hardware.md, udev rules and groups)"
    return ""
