"""The compiled servo thread's OS scheduling (ServoScheduling): the EEVDF slice, niceness,
CPU affinity and the spin before each deadline, read back from the kernel."""

from __future__ import annotations

import os
import threading
import time

import pytest

from lbg_net.bus.config import build
from lbg_net.bus.scheduling import fair_slice_ns, set_fair_slice
from lbg_net.control.servo.config import ServoConfig, ServoScheduling, service_servo_config
from lbg_net.control.servo.loop import T_CYCLES, ServoThread, empty_loop
from lbg_net.errors import ConfigError
from services.phantom import PhantomParams
from services.wheel import WheelPedalParams


def _custom_slices() -> bool:
    """Whether this kernel keeps a custom EEVDF slice (Linux >= 6.12)."""
    out = {}
    t = threading.Thread(target=lambda: out.update(ok=set_fair_slice(3e-4) and fair_slice_ns() == 300_000))
    t.start()
    t.join()
    return out.get("ok", False)


needs_slices = pytest.mark.skipif(not _custom_slices(), reason="kernel without EEVDF custom slices (< 6.12)")


@pytest.mark.parametrize("kwargs, word", [
    ({"slice_s": 5e-5}, "slice_s"), ({"slice_s": 0.5}, "slice_s"), ({"nice": 25}, "nice"),
    ({"cpus": (-1,)}, "cpus"), ({"spin_s": -1e-3}, "spin_s"),
])
def test_bad_scheduling_is_refused_naming_the_field(kwargs, word):
    with pytest.raises(ValueError, match=word):
        ServoScheduling(**kwargs)


def test_a_spin_of_a_whole_period_is_refused_for_the_loop_rate():
    ServoConfig(rate_hz=500.0, scheduling=ServoScheduling(spin_s=1.5e-3))   # below 2 ms: fine
    with pytest.raises(ValueError, match="spin_s must be below one period"):
        ServoConfig(rate_hz=1000.0, scheduling=ServoScheduling(spin_s=1.5e-3))


@needs_slices
def test_fair_slice_is_set_on_the_calling_thread_only():
    out = {}

    def body():
        out["set"] = set_fair_slice(2e-4, nice=3)
        out["slice"] = fair_slice_ns()
        out["nice"] = os.getpriority(os.PRIO_PROCESS, threading.get_native_id())

    t = threading.Thread(target=body)
    t.start()
    t.join()
    assert out == {"set": True, "slice": 200_000, "nice": 3}
    assert fair_slice_ns() != 200_000   # this thread keeps its own


def _run_loop(sched: ServoScheduling, seconds: float):
    """Run the empty loop at 1 kHz; return (thread id, its CPU set, niceness, slice, CPU s used, cycles)."""
    th = ServoThread("sched-test", ServoConfig(scheduling=sched))
    th.start(empty_loop)
    try:
        tid = th.native_id
        cpus, nice, slice_ns = os.sched_getaffinity(tid), os.getpriority(os.PRIO_PROCESS, tid), fair_slice_ns(tid)
        clock = time.pthread_getcpuclockid(th._thread.ident)
        c0 = time.clock_gettime(clock)
        time.sleep(seconds)
        used = time.clock_gettime(clock) - c0
    finally:
        th.stop()
    return tid, cpus, nice, slice_ns, used, int(th.timing[T_CYCLES])


@needs_slices
def test_servo_thread_takes_its_slice_niceness_and_cpu():
    tid, cpus, nice, slice_ns, _, cycles = _run_loop(ServoScheduling(slice_s=4e-4, nice=4, cpus=(0,)), 0.2)
    assert tid != threading.get_native_id()
    assert (cpus, nice, slice_ns) == ({0}, 4, 400_000)
    assert cycles > 50


def test_spin_busy_waits_the_last_part_of_each_period():
    """A loop that spins 0.6 ms of each 1 ms burns CPU; one that sleeps all the way hardly any."""
    *_, sleeping, slept_cycles = _run_loop(ServoScheduling(), 1.0)
    *_, spinning, cycles = _run_loop(ServoScheduling(spin_s=6e-4), 1.0)
    assert cycles > 500
    # per cycle: 0.6 ms of spin on an idle host; a busy host preempts the spinner part of
    # the time (CPU time only counts while it runs), never down to a sleeping loop's share
    per_spin, per_sleep = spinning / cycles, sleeping / max(slept_cycles, 1)
    assert per_spin > 5e-5 and per_spin > 4 * per_sleep, (per_spin, per_sleep)


def test_services_take_servo_scheduling_from_yaml_and_refuse_bad_values():
    p = build(PhantomParams, {"servo_scheduling": {"spin_s": 0.0008, "slice_s": 0.0001, "cpus": [1]},
                              "realtime_priority": 20})
    assert p.servo_scheduling == ServoScheduling(spin_s=0.0008, slice_s=0.0001, cpus=(1,))
    cfg = service_servo_config(p)   # what the service hands its driver's compiled loop
    assert (cfg.scheduling, cfg.realtime_priority, cfg.rate_hz) == (p.servo_scheduling, 21, p.rate_hz)
    with pytest.raises(ConfigError, match="servo_scheduling"):
        build(WheelPedalParams, {"servo_scheduling": {"slice_s": 1.0}}, key="services.wheel.params")
