"""OS scheduling of one thread (Linux): SCHED_FIFO, niceness, the EEVDF time slice and
CPU affinity. Each call warns and returns False where the kernel or the user's rights
refuse it, so a setup that asks for more than the host grants still runs.

The EEVDF slice (Linux >= 6.12, ``sched_setattr`` with ``sched_runtime`` on a
SCHED_OTHER thread) is the non-real-time tool for a short periodic thread: a thread
asking for a short slice gets an early virtual deadline, so on wake-up it preempts a
thread that has been running longer (a spinning interpreter) instead of waiting for
that thread's slice to end. The kernel clamps it to [0.1, 100] ms.
"""

from __future__ import annotations

import ctypes
import logging
import os
import platform

log = logging.getLogger("lbg_net.bus.scheduling")

#: the kernel's clamp of a custom EEVDF slice (ns)
MIN_SLICE_NS, MAX_SLICE_NS = 100_000, 100_000_000
_SCHED_SETATTR = {"x86_64": 314, "aarch64": 274}
_SCHED_GETATTR = {"x86_64": 315, "aarch64": 275}


class SchedAttr(ctypes.Structure):
    """``struct sched_attr`` (include/uapi/linux/sched/types.h, SCHED_ATTR_SIZE_VER1)."""

    _fields_ = [("size", ctypes.c_uint32), ("sched_policy", ctypes.c_uint32),
                ("sched_flags", ctypes.c_uint64), ("sched_nice", ctypes.c_int32),
                ("sched_priority", ctypes.c_uint32), ("sched_runtime", ctypes.c_uint64),
                ("sched_deadline", ctypes.c_uint64), ("sched_period", ctypes.c_uint64),
                ("sched_util_min", ctypes.c_uint32), ("sched_util_max", ctypes.c_uint32)]


def set_realtime(priority: int, logger: logging.Logger = log, tid: int = 0) -> bool:
    """Make thread ``tid`` (0: the calling one) SCHED_FIFO at ``priority``; warns and
    returns False if not allowed."""
    try:
        os.sched_setscheduler(tid, os.SCHED_FIFO, os.sched_param(priority))
    except (AttributeError, OSError) as exc:
        logger.warning("staying at normal scheduling: SCHED_FIFO priority %d refused (%s)", priority, exc)
        return False
    return True


def set_nice(nice: int, logger: logging.Logger = log, tid: int = 0) -> bool:
    """Niceness of thread ``tid`` (0: the calling one; < 0 needs CAP_SYS_NICE)."""
    try:
        os.setpriority(os.PRIO_PROCESS, tid, nice)
    except OSError as exc:
        logger.warning("thread stays at its niceness: nice %d refused (%s)", nice, exc)
        return False
    return True


def _syscall(table: dict[str, int]):
    nr = table.get(platform.machine())
    if nr is None:
        return None
    try:
        return nr, ctypes.CDLL(None, use_errno=True).syscall
    except OSError:
        return None


def set_fair_slice(slice_s: float, nice: int = 0, logger: logging.Logger = log, tid: int = 0) -> bool:
    """Thread ``tid`` (0: the calling one) to SCHED_OTHER at ``nice`` with an EEVDF slice
    of ``slice_s`` (clamped by the kernel to [0.1, 100] ms). False (and a warning) on a
    kernel without ``sched_setattr`` or custom slices, or without the rights."""
    call = _syscall(_SCHED_SETATTR)
    if call is None:
        logger.warning("no sched_setattr on %s: the thread keeps the default slice", platform.machine())
        return False
    nr, syscall = call
    ns = min(max(int(round(slice_s * 1e9)), MIN_SLICE_NS), MAX_SLICE_NS)
    attr = SchedAttr(size=ctypes.sizeof(SchedAttr), sched_policy=os.SCHED_OTHER, sched_nice=nice, sched_runtime=ns)
    if syscall(nr, tid, ctypes.byref(attr), 0) != 0:
        err = ctypes.get_errno()
        logger.warning("the thread keeps the default slice: sched_setattr(slice %d us, nice %d) refused (%s)",
                       ns // 1000, nice, os.strerror(err))
        return False
    got = fair_slice_ns(tid)
    if got != ns:   # a kernel before custom slices takes the call and ignores sched_runtime
        logger.warning("the kernel ignored the %d us slice (it reports %s): EEVDF custom slices need Linux >= 6.12",
                       ns // 1000, got)
        return False
    return True


def set_fair(slice_s: float, nice: int, logger: logging.Logger = log) -> None:
    """The calling thread's normal (SCHED_OTHER) scheduling: the EEVDF slice with the
    niceness when ``slice_s`` is set, else the niceness alone (0, 0: left as it is)."""
    if slice_s:
        set_fair_slice(slice_s, nice, logger)
    elif nice:
        set_nice(nice, logger)


def fair_slice_ns(tid: int = 0) -> int | None:
    """Thread ``tid``'s SCHED_OTHER slice as ``sched_getattr`` reports it (ns), None where unknown."""
    call = _syscall(_SCHED_GETATTR)
    if call is None:
        return None
    nr, syscall = call
    attr = SchedAttr()
    if syscall(nr, tid, ctypes.byref(attr), ctypes.sizeof(attr), 0) != 0:
        return None
    return int(attr.sched_runtime)


def pin_thread(cpus: set[int], logger: logging.Logger = log, tid: int = 0) -> bool:
    """Restrict thread ``tid`` (0: the calling one) to ``cpus``."""
    try:
        os.sched_setaffinity(tid, cpus)
    except (AttributeError, OSError, ValueError) as exc:
        logger.warning("thread keeps its CPUs: affinity %s refused (%s)", sorted(cpus), exc)
        return False
    return True
