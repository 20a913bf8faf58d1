import lbg_net  # noqa: F401  (first: pins numpy's SIMD dispatch before anything imports numpy)
import time
from pathlib import Path

import pytest

from lbg_net.testing import connector_config, listener_config, wait_for  # noqa: F401
from lbg_net.bus.transport import Bus, close_open_buses
from tests.lanes import EXCLUSIVE, UNTIMED, bus_lane, group_of, lane_of, lane_scheduler, module_of


@pytest.fixture
def bus_pair():
    """Two Buses on rig 'test' joined over loopback (peer mode, no multicast)."""
    cfg, endpoint = listener_config()
    a = Bus.open(cfg, "test")
    b = Bus.open(connector_config(endpoint), "test")
    time.sleep(0.3)
    yield a, b, endpoint
    b.close()
    a.close()


SMALL_STUDIES = Path(__file__).resolve().parents[1] / "configs" / "experiments"


def pytest_addoption(parser):
    group = parser.getgroup("lbg_net lanes and load")
    group.addoption("--lane", choices=("all", "bus", "beside"), default="all",
                    help="run only the bus lane (buses, processes, servo loops, latency "
                         "bounds) or only the in-process numerics")
    group.addoption("--under-load", action="store_true",
                    help="run while a CPU hog (a plain busy-loop process, started and stopped "
                         "by this run) takes one core: the suite must stay green on a busy host")


def pytest_collection_modifyitems(config, items):
    """An xdist group per module (one for the small-study readers); ``--lane`` keeps one
    lane only."""
    lane = config.getoption("--lane")
    kept, dropped = [], []
    for item in items:
        module = module_of(item.fspath)
        item.add_marker(pytest.mark.xdist_group(group_of(module)))
        if lane in ("all", lane_of(module)):
            kept.append(item)
        else:
            dropped.append(item)
    if dropped:
        config.hook.pytest_deselected(items=dropped)
        items[:] = kept


def _is_xdist_worker(config) -> bool:
    return hasattr(config, "workerinput")


def pytest_configure(config):
    """Each process gets its own launcher runtime dir (``lbg-net list`` finds the hub of
    its own test, not another worker's); ``--under-load``: the controlling process starts
    the CPU hog once (xdist workers share it), before any test."""
    import os
    import tempfile

    from lbg_net.bus.discovery import RUNTIME_ENV

    worker = config.workerinput["workerid"] if _is_xdist_worker(config) else "main"
    os.environ[RUNTIME_ENV] = tempfile.mkdtemp(prefix=f"lbg-runtime-{worker}-")
    if config.getoption("--under-load") and not _is_xdist_worker(config):
        from lbg_net.testing import CpuHog

        config._lbg_cpu_hog = CpuHog().start()


def pytest_unconfigure(config):
    hog = getattr(config, "_lbg_cpu_hog", None)
    if hog is not None:
        hog.stop()


def run_root(tmp_path_factory) -> Path:
    """This run's base folder, shared by its xdist workers (each has its own below it)."""
    return tmp_path_factory.getbasetemp().parent


@pytest.fixture(scope="module", autouse=True)
def _bus_lane_share(request, tmp_path_factory):
    """Bus modules run two at a time under xdist (each in its own worker), an :data:`EXCLUSIVE` one
    alone, an :data:`UNTIMED` one beside any but an exclusive one (:func:`tests.lanes.bus_lane`),
    held for the whole module: its module fixtures launch setups too."""
    module = module_of(request.path)
    if lane_of(module) != "bus" or not hasattr(request.config, "workerinput"):
        yield
        return
    asked = time.monotonic()
    with bus_lane(run_root(tmp_path_factory), exclusive=module in EXCLUSIVE, slot=module not in UNTIMED):
        note_lane_wait(run_root(tmp_path_factory), request, time.monotonic() - asked)
        yield


#: per run (in :func:`run_root`): the time each module's first test waited for the bus lane
LANE_WAITS = "bus-lane-waits.jsonl"


def note_lane_wait(root: Path, request, waited_s: float) -> None:
    """Bill the wait for the lane to the lane, not to the test whose setup it was in (the
    module's first test here: a module's tests run in one worker, in collection order)."""
    import json

    if waited_s < 0.5:
        return
    first = next(item.nodeid for item in request.session.items if item.path == request.path)
    with open(root / LANE_WAITS, "a") as fh:
        fh.write(json.dumps({"nodeid": first, "wait_s": round(waited_s, 2)}) + "\n")


def lane_waits(config) -> dict[str, float]:
    """nodeid -> seconds its setup waited for the bus lane (xdist workers wrote them)."""
    import json

    factory = getattr(config, "_tmp_path_factory", None)
    path = factory.getbasetemp() / LANE_WAITS if factory is not None else None
    if path is None or not path.is_file():
        return {}
    return {w["nodeid"]: w["wait_s"] for w in map(json.loads, path.read_text().splitlines())}


def pytest_xdist_auto_num_workers(config):
    """``-n auto``: one worker more than the cores this process may use. Bus modules spend
    most of their time on the wall clock (real-time drives, launched services, deadlines),
    so a third worker keeps two cores busy: on the 2-core CI machine the suite took
    11:03 with two workers and 9:40 with three (same commit, docs/reliability.md)."""
    import os

    cores = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count() or 1
    return cores + 1


def pytest_xdist_make_scheduler(config, log):
    """``--dist loadgroup`` (pyproject) with each worker's next module chosen by lane
    (:func:`tests.lanes.pick_group`): a module the bus lane would hold waiting is passed
    over while another can start, and the long ones go first."""
    if config.getvalue("dist") == "loadgroup":
        return lane_scheduler(config, log)
    return None


#: a test slower than this on the CI machine is a candidate for a shared fixture or a
#: smaller config (reported, not failed: a busy host must not turn it red)
SLOW_TEST_S = 60.0


def pytest_terminal_summary(terminalreporter, exitstatus, config):
    hog = getattr(config, "_lbg_cpu_hog", None)
    if hog is not None:
        hog.stop()
        terminalreporter.write_line(hog.summary())
    # a test's time is its setup (a module fixture it is the first to need) plus its call
    spent: dict[str, float] = {}
    for r in [r for reports in terminalreporter.stats.values() for r in reports]:
        if getattr(r, "when", "") in ("setup", "call", "teardown") and hasattr(r, "duration"):
            spent[r.nodeid] = spent.get(r.nodeid, 0.0) + r.duration
    # the wait for the bus lane in a module's first setup is the lane's time, not the test's
    waits = lane_waits(config)
    if waits:
        terminalreporter.write_line(f"conftest: {len(waits)} modules waited for the bus lane, "
                                    f"{sum(waits.values()):.1f} s in all (not billed to their first tests)")
    own = {n: d - waits.get(n, 0.0) for n, d in spent.items()}
    slow = sorted(((d, n) for n, d in own.items() if d > SLOW_TEST_S), reverse=True)
    for duration, nodeid in slow:
        terminalreporter.write_line(f"conftest: over {SLOW_TEST_S:.0f} s: {duration:.1f} s {nodeid}")


@pytest.fixture(scope="session")
def small_study(tmp_path_factory):
    """``small_study("ch3")`` -> ``run_study(configs/experiments/ch3_small.yaml)``'s
    (result, table, folder), run at most once a session: the committed-results check
    and the study tests read the same 20-90 s run instead of each repeating it. The
    run is shared: read it, never write into it (copy the folder first)."""
    from lbg_net.study.runner import run_study

    runs = {}

    def run(name: str):
        if name not in runs:
            out = tmp_path_factory.mktemp(f"{name}_small") / f"{name}_small"
            runs[name] = run_study(SMALL_STUDIES / f"{name}_small.yaml", out, quiet=True)
        return runs[name]

    return run


def pytest_sessionfinish(session, exitstatus):
    """A test that failed before closing its Bus leaves Zenoh's callback threads running,
    and the interpreter would wait for them forever after the last test (a CI run once
    timed out so): close what is left, and say so."""
    left = close_open_buses()
    if left:
        print(f"\nconftest: closed {left} Zenoh bus(es) a test left open", flush=True)
    _exit_watchdog(int(exitstatus))


#: how long the interpreter may take to exit after the last test before the run is ended
EXIT_GRACE_S = 60.0


def _exit_watchdog(exitstatus: int) -> None:
    """If some other non-daemon thread still keeps the interpreter from exiting, name it
    and end the run with a failure instead of hanging CI until its time-out."""
    import os
    import threading

    def bite():
        stuck = [t.name for t in threading.enumerate()
                 if not t.daemon and t is not threading.main_thread() and t.is_alive()]
        print(f"\nconftest: the run could not exit {EXIT_GRACE_S:.0f} s after the last test; "
              f"threads still running: {stuck}", flush=True)
        os._exit(exitstatus or 3)

    timer = threading.Timer(EXIT_GRACE_S, bite)
    timer.daemon = True
    timer.start()


#: the smallest drive model set worth serving (2 s): K = 5, one mixture, 3 EM iterations
TINY_DRIVE_TRAINING = {"demonstrations": 2, "calibration_runs": 1, "n_states": 5, "n_mix": 1, "n_iter": 3,
                       "setpoint_check_starts": 0}


@pytest.fixture(scope="session")
def tiny_drive_models(tmp_path_factory):
    """(inference spec, novice seed 3's lock-step drive) on the shipped slalom (30 s at most),
    the models trained with TINY_DRIVE_TRAINING once a session for the inference tests
    (test_inference_service, test_params_inference, record/test_replay_inference), which
    each trained the same set. Read them; never write into the spec's folder."""
    from lbg_net.sim.operators.driver import preset
    from lbg_net.study.ch4 import preregistered_training
    from lbg_net.training.drive import DriveTrainingConfig, train_drive_models
    from lbg_net.trials.drive import DriveSetup, run_drive

    setup = DriveSetup.from_world_file(Path(__file__).resolve().parents[1] / "configs" / "worlds" / "slalom.yaml",
                                       max_time_s=30)
    spec = train_drive_models(setup, tmp_path_factory.mktemp("tiny_drive_models"),
                              preregistered_training(DriveTrainingConfig(**TINY_DRIVE_TRAINING)))
    return spec, run_drive(setup, preset("novice", 3), seed=3)


SLALOM = Path(__file__).resolve().parents[1] / "configs" / "worlds" / "slalom.yaml"


def short_slalom(folder: Path, goal_x_m: float = 5.0) -> Path:
    """The shipped slalom cut before ``goal_x_m`` (default 5 m: after its second cone),
    written into ``folder``: for tests of a loop, an executor or a setup, not of the track,
    which drive it in half the time or less."""
    import yaml

    world = yaml.safe_load(SLALOM.read_text())
    world.update(name="slalom_short", goal_x_m=goal_x_m,
                 circles=[c for c in world["circles"] if c[0] < goal_x_m],
                 route=[r for r in world["route"] if r[0] <= goal_x_m + 2.0])
    path = Path(folder) / f"slalom_short_{goal_x_m:g}.yaml"
    path.write_text(yaml.safe_dump(world))
    return path


def setup_on_world(setup: Path, world: Path, folder: Path) -> Path:
    """A copy of the shipped ``setup`` in ``folder`` with each of its ``worlds/slalom.yaml``
    (the operator's, the robot's, the viewer's world) replaced by ``world``."""
    text = Path(setup).read_text()
    assert "worlds/slalom.yaml" in text, setup
    path = Path(folder) / Path(setup).name
    path.write_text(text.replace("worlds/slalom.yaml", str(world)))
    return path


def built_once_a_run(tmp_path_factory, name: str, build) -> Path:
    """``build(folder) -> Path``'s result for a fixture that several xdist workers ask for
    (session fixtures are per worker): built once a run in the workers' shared base folder,
    the first worker to ask building it under a lock, the others waiting for it and then
    reading it (never write into it). Without xdist: built in this run's temporary folder."""
    import fcntl
    import os

    if not os.environ.get("PYTEST_XDIST_WORKER"):
        return build(tmp_path_factory.mktemp(name))
    root = run_root(tmp_path_factory)
    done = root / f"{name}.built"
    with open(root / f"{name}.lock", "w") as lock:
        fcntl.flock(lock, fcntl.LOCK_EX)
        if not done.is_file():
            folder = root / name
            folder.mkdir(exist_ok=True)
            done.write_text(str(build(folder)))
    return Path(done.read_text())
