"""Benchmark: can the Python interpreter stall the haptic servo loop?

    python bench/bench_servo_isolation.py [--duration 60] [--loads spin,gc,setup]
                                          [--rt-priority 30] [--models models/ch2]
                                          [--tuned spin_s=0.0008,slice_s=0.0001,nice=-20 ...]

Two 1 kHz simulated-Phantom servo loops run side by side in this process, in the
same run, under the same load, each rendering the same path-guidance command stream
(50 Hz, K = 118 N/m, like the guidance service) and stepping its plant:

* compiled: :class:`~lbg_net.devices.phantom.sim.SimStylus` with its compiled servo
  (numba ``nogil`` render + plant step on its own thread; sleeps to each deadline with
  ``clock_nanosleep(TIMER_ABSTIME)``; timer slack 1 ns);
* python: today's loop, :class:`~lbg_net.bus.runtime.RateLoop` calling
  ``SimStylus.servo`` (the Python renderer) and ``step``, on its own thread.

Loads, one after the other, each for ``--duration`` s:

* none: only the two loops and the command stream (what the host alone does to them);
* spin: a thread spinning a pure-Python loop (holds the GIL but for the 5 ms
  switch interval);
* gc: a thread forcing ``gc.collect()`` every 100 ms (after the previous one ended)
  over a heap of ``--gc-objects`` containers (default 1 M; the pause is printed);
* setup: the whole simulated guided-stylus setup (``lbg-net launch
  configs/sim_phantom_guided.yaml``: phantom, inference, guidance as processes;
  needs the ch2 models, ``lbg-net demonstrate ch2 --out models/ch2``) as a
  subprocess, killed by pid at the end.

Each load is started once, and under it the schedulings take turns in ``--slice-s``
slices (default 5 s) until each has run ``--duration`` s, so a burst of host noise
falls on all of them alike: both loop threads at normal scheduling; then each
``--tuned`` scheduling (repeatable; the compiled loop with that
:class:`~lbg_net.control.servo.config.ServoScheduling`, the Python loop with the same
slice and niceness: still no real-time policy); then SCHED_FIFO: the Python loop at
``--rt-priority`` (default 30, above the launched setup's own servo threads at 20/21; 0
skips those rows), the compiled one a step above it, as the services run them
(``realtime_priority`` + 1).

The baseline in every case is the host itself: a third compiled loop with no body
(:func:`~lbg_net.control.servo.loop.empty_loop`, what cyclictest measures) runs beside
the two at SCHED_FIFO 99 — the best this host gives any 1 kHz thread at that moment —
and the vCPU steal time of the case is read from /proc/stat (the hypervisor running
other guests). Prints per loop the % of cycles starting more than 0.5 ms late (skipped
cycles count as late), p50/p99/max lateness. Targets (compiled): < 0.05 % late without
SCHED_FIFO, < 0.01 % with; a target below the floor's own % cannot be met on that host.
"""

from __future__ import annotations

import argparse
import gc
import os
import signal
import subprocess
import sys
import tempfile
import threading
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from lbg_net.bus.messages import StylusImpedanceCommand
from lbg_net.bus.runtime import LoopStats, RateLoop
from lbg_net.bus.scheduling import set_fair, set_realtime
from lbg_net.control.servo.config import ServoConfig, ServoScheduling
from lbg_net.control.servo.loop import T_CYCLES, T_SKIPPED, ServoThread, empty_loop
from lbg_net.devices.phantom.sim import SimStylus
from lbg_net.sim.operators.stylus import square_task

REPO = Path(__file__).resolve().parents[1]
RATE_HZ = 1000.0
LATE_S = 0.5e-3
TARGETS = {False: 0.05, True: 0.01}   # % late, compiled loop, without / with SCHED_FIFO


# -- loads ---------------------------------------------------------------------------
def spin_load(stop: threading.Event) -> None:
    x = 0
    while not stop.is_set():
        for _ in range(10_000):
            x += 1


def gc_load(stop: threading.Event, out: dict, n_objects: int) -> None:
    heap = [[i, (i,), {"k": i}] for i in range(n_objects // 3)]   # tracked containers for gc to walk
    pauses = []
    while not stop.wait(0.1):
        t0 = time.perf_counter()
        gc.collect()
        pauses.append(time.perf_counter() - t0)
    out["gc_pause_s"] = np.array(pauses)
    del heap


def start_setup(models: Path, tmp: Path) -> subprocess.Popen:
    spec = models / "inference_hmm.yaml"
    if not spec.is_file():
        sys.exit(f"load 'setup' needs {spec}: run `lbg-net demonstrate ch2 --out {models}` first "
                 "(or pass --models, or leave 'setup' out of --loads)")
    cfg = (REPO / "configs" / "sim_phantom_guided.yaml").read_text()
    path = tmp / "sim_phantom_guided.yaml"
    path.write_text(cfg.replace("../models/ch2/", f"{models.resolve()}/"))
    return subprocess.Popen([sys.executable, "-m", "lbg_net.cli", "launch", str(path)],
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)


def stop_setup(proc: subprocess.Popen) -> None:
    os.kill(proc.pid, signal.SIGINT)
    try:
        proc.wait(15)
    except subprocess.TimeoutExpired:
        os.kill(proc.pid, signal.SIGKILL)
        proc.wait(5)


# -- the two loops -------------------------------------------------------------------
def command_stream(devices: list, stop: threading.Event) -> None:
    """Path guidance for the square task at 50 Hz into every device in ``devices`` (as
    guidance does; the list is swapped slice by slice)."""
    path = square_task().polyline
    seq = 0
    while not stop.wait(0.02):
        for dev in list(devices):
            now = time.monotonic()
            x = dev.read().position_m
            piece = path.local_piece(x if np.all(np.isfinite(x)) else path.points[0], 1, 3)
            seq += 1
            dev.set_command(StylusImpedanceCommand(seq=seq, stamp_s=now, stiffness=118.0, damping=0.5,
                                                   force_limit=3.3, valid_until_s=now + 0.1,
                                                   path_m=tuple(piece.reshape(-1).tolist())), now)


def python_loop(dev: SimStylus, duration_s: float, rt_priority: int, sched: ServoScheduling, out: dict) -> None:
    set_fair(sched.slice_s, sched.nice)
    if rt_priority:
        set_realtime(rt_priority)
    loop = RateLoop(RATE_HZ, LATE_S)
    loop.stats = LoopStats(LATE_S, window=int(duration_s * RATE_HZ * 1.2) + 1000)
    dt = 1.0 / RATE_HZ

    def body(now: float) -> None:
        dev.servo(now)
        dev.step(dt)

    loop.run(body, threading.Event(), until=time.monotonic() + duration_s)
    s = loop.stats
    out["python"] = (s._recent[:min(s.cycles, s._recent.size)].copy(), s.skipped_cycles)


def steal_ticks() -> int:
    """Time the hypervisor ran others while this guest's vCPUs wanted to run (USER_HZ ticks, all CPUs)."""
    try:
        with open("/proc/stat") as f:
            fields = f.readline().split()
        return int(fields[8])
    except (OSError, IndexError, ValueError):
        return 0


@dataclass(frozen=True)
class Mode:
    name: str
    rt_priority: int               # SCHED_FIFO of the Python loop (the compiled one a step above); 0: none
    sched: ServoScheduling


def run_slice(mode: Mode, devices: list, seconds: float, out: dict) -> None:
    """Both loops and the floor for ``seconds`` under ``mode``; appends to ``out[mode.name]``."""
    window = int(seconds * RATE_HZ * 1.5) + 1000
    prio = mode.rt_priority
    compiled = SimStylus()
    compiled.reset(square_task().points[0])
    compiled.use_compiled_servo(ServoConfig(rate_hz=RATE_HZ, late_threshold_s=LATE_S,
                                            realtime_priority=prio + 1 if prio else 0,
                                            scheduling=mode.sched, window=window))
    floor = ServoThread("floor", ServoConfig(rate_hz=RATE_HZ, late_threshold_s=LATE_S, realtime_priority=99,
                                              window=window))
    python = SimStylus()
    python.reset(square_task().points[0])
    got = {}
    compiled.open()
    floor.start(empty_loop)
    devices[:] = [compiled, python]
    try:
        time.sleep(0.2)
        loops = {"compiled": compiled.servo_loop.thread, "floor": floor}
        marks0 = {k: (int(v.timing[T_CYCLES]), int(v.timing[T_SKIPPED])) for k, v in loops.items()}
        steal0, t0 = steal_ticks(), time.monotonic()
        py = threading.Thread(target=python_loop, args=(python, seconds, prio, mode.sched, got))
        py.start()
        py.join()
        marks1 = {k: (int(v.timing[T_CYCLES]), int(v.timing[T_SKIPPED])) for k, v in loops.items()}
        steal1, t1 = steal_ticks(), time.monotonic()
    finally:
        devices[:] = []
        compiled.close()
        floor.stop()
    # each window holds every cycle since its start: the slice is the python loop's span
    for k, v in loops.items():
        (c0, s0), (c1, s1) = marks0[k], marks1[k]
        got[k] = (v.lateness_s[c0:c1].copy(), s1 - s0)
    acc = out.setdefault(mode.name, {"steal_ticks": 0, "seconds": 0.0})
    for k in ("compiled", "python", "floor"):
        late, skipped = got[k]
        prev = acc.get(k, (np.zeros(0), 0))
        acc[k] = (np.concatenate([prev[0], late]), prev[1] + skipped)
    acc["steal_ticks"] += steal1 - steal0
    acc["seconds"] += t1 - t0


def run_load(load: str, modes: list[Mode], args, tmp: Path) -> dict:
    """One load, started once; the modes take turns in ``--slice-s`` slices until each
    has run ``--duration`` s, so a burst of host noise falls on all of them alike."""
    stop, out, extra, devices = threading.Event(), {}, {}, []
    helpers = [threading.Thread(target=command_stream, args=(devices, stop), daemon=True)]
    if load == "spin":
        helpers.append(threading.Thread(target=spin_load, args=(stop,), daemon=True))
    elif load == "gc":
        helpers.append(threading.Thread(target=gc_load, args=(stop, extra, args.gc_objects), daemon=True))
    setup = start_setup(Path(args.models), tmp) if load == "setup" else None
    try:
        if setup is not None:
            time.sleep(args.settle)   # let the setup start and settle into guiding
            if setup.poll() is not None:
                sys.exit(f"the 'setup' load exited with code {setup.returncode} before the run")
        for h in helpers:
            h.start()
        n_slices = max(1, round(args.duration / args.slice_s))
        for _ in range(n_slices):
            for mode in modes:
                run_slice(mode, devices, args.duration / n_slices, out)
    finally:
        stop.set()
        for h in helpers:
            h.join(5)
        if setup is not None:
            stop_setup(setup)
    hz = os.sysconf("SC_CLK_TCK")
    for acc in out.values():
        acc["steal_pct"] = 100.0 * acc["steal_ticks"] / hz / (acc["seconds"] * os.cpu_count())
    out["extra"] = extra
    return out


def describe(name: str, late: np.ndarray, skipped: int) -> tuple[str, float]:
    n = late.size + skipped
    frac = 100.0 * (np.count_nonzero(late > LATE_S) + skipped) / n
    p50, p99 = np.percentile(late, [50, 99])
    return (f"{name:<60}{n:>8}{frac:>9.3f}{p50 * 1e3:>9.3f}{p99 * 1e3:>9.3f}{late.max() * 1e3:>9.2f}"
            f"{skipped:>8}"), frac


def parse_scheduling(spec: str) -> tuple[str, ServoScheduling]:
    """``spin_s=0.0008,slice_s=0.0001,nice=-20`` -> (a short tag, the ServoScheduling)."""
    kinds = {"spin_s": float, "slice_s": float, "nice": int}
    fields, tags = {}, []
    for part in filter(None, spec.split(",")):
        key, _, value = part.partition("=")
        if key not in kinds:
            raise argparse.ArgumentTypeError(f"{spec!r}: unknown field {key!r} (known: {', '.join(kinds)})")
        try:
            fields[key] = kinds[key](value)
            sched = ServoScheduling(**fields)
        except ValueError as exc:
            raise argparse.ArgumentTypeError(f"{spec!r}: {exc}") from None
        tags.append(f"{key.split('_')[0]} {value}")
    if not fields:
        raise argparse.ArgumentTypeError(f"{spec!r}: no field given")
    return " ".join(tags), sched


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--duration", type=float, default=60.0, help="seconds per load and scheduling (default 60)")
    ap.add_argument("--slice-s", type=float, default=5.0,
                    help="the schedulings take turns in slices this long (default 5 s)")
    ap.add_argument("--loads", default="spin,gc,setup", help="comma-separated: none, spin, gc, setup")
    ap.add_argument("--rt-priority", type=int, default=30,
                    help="SCHED_FIFO priority for the rt rows (0: none); above the setup's own servo threads (20, 21)")
    ap.add_argument("--tuned", action="append", default=[], type=parse_scheduling, metavar="SPEC",
                    help="also run the loops at this ServoScheduling, e.g. spin_s=0.0008,slice_s=0.0001,nice=-20 "
                         "(repeatable; no real-time policy)")
    ap.add_argument("--models", default=str(REPO / "models" / "ch2"), help="ch2 models for the 'setup' load")
    ap.add_argument("--gc-objects", type=int, default=1_000_000, help="heap size of the 'gc' load (containers)")
    ap.add_argument("--settle", type=float, default=5.0, help="s to let the 'setup' load start")
    args = ap.parse_args()
    loads = [x.strip() for x in args.loads.split(",") if x.strip()]
    bad = set(loads) - {"none", "spin", "gc", "setup"}
    if bad:
        ap.error(f"unknown loads {sorted(bad)} (known: none, spin, gc, setup)")
    modes = ([Mode("normal", 0, ServoScheduling())] + [Mode(f"tuned {spec}", 0, sched) for spec, sched in args.tuned]
             + ([Mode(f"SCHED_FIFO {args.rt_priority}/{args.rt_priority + 1}", args.rt_priority, ServoScheduling())]
                if args.rt_priority else []))
    print(f"1 kHz loops side by side, {args.duration:.0f} s per case in {args.slice_s:g} s slices taking turns, "
          f"{os.cpu_count()} cores, loadavg at start {os.getloadavg()[0]:.2f}", flush=True)
    rows, verdicts = [], []
    with tempfile.TemporaryDirectory() as tmp:
        for load in loads:
            r = run_load(load, modes, args, Path(tmp))
            for mode in modes:
                tag = f"{load}, {mode.name}"
                acc, fracs = r[mode.name], {}
                for loop in ("compiled", "python", "floor"):
                    line, fracs[loop] = describe(f"{loop:<9}[{tag}]", *acc[loop])
                    rows.append(line)
                    print(line, flush=True)
                rows.append(f"  vCPU steal {acc['steal_pct']:.2f} % of the case's CPU time")
                print(rows[-1], flush=True)
                verdicts.append((tag, fracs["compiled"], TARGETS[bool(mode.rt_priority)], fracs["floor"]))
            g = r["extra"].get("gc_pause_s")
            if g is not None and g.size:
                rows.append(f"  gc.collect(): {g.size} calls, median {np.median(g) * 1e3:.1f} ms, "
                            f"max {g.max() * 1e3:.1f} ms")
    print(f"loadavg at the end {os.getloadavg()[0]:.2f}")
    print(f"\n{'loop [load, scheduling]':<60}{'cycles':>8}{'late %':>9}{'p50 ms':>9}{'p99 ms':>9}{'max ms':>9}"
          f"{'skipped':>8}")
    for line in rows:
        print(line)
    print("(floor: an empty compiled loop at SCHED_FIFO 99 beside the two, the host's own lateness)")
    for tag, frac, target, floor in verdicts:
        verdict = "met" if frac < target else "NOT met"
        why = f"; the host floor itself {floor:.3f} %" + (" is above the target" if floor >= target else "")
        print(f"target compiled < {target} % late [{tag}]: {verdict} ({frac:.3f} %{why})")
    return 0


if __name__ == "__main__":
    sys.exit(main())
