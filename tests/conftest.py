import lbg_net  # noqa: F401  (first: pins numpy's SIMD dispatch before anything imports numpy)
import time
from pathlib import Path

import pytest

from lbg_net.testing import connector_config, listener_config, wait_for  # noqa: F401
from lbg_net.bus.transport import Bus, close_open_buses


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

# -- lanes (pytest-xdist, ``-n auto --dist loadgroup`` in pyproject) -----------------------
# A test here runs beside any other: in-process numerics with no bus, no processes, no
# threads and no wall-clock bound. Every other test (Zenoh sessions, launched services,
# servo loops, latency bounds) runs in the one "serial" lane, one at a time, as on an idle
# machine; a new module is serial until it is listed here.
BESIDE_OTHERS = {
    "control/test_control_filters.py", "control/test_control_laws.py",
    "control/test_control_limits.py", "control/test_control_modulation.py",
    "control/test_control_paths.py", "control/test_passivity.py", "control/test_render.py",
    "devices/test_evdev.py", "drilling/test_rendering.py", "drilling/test_rerun_view.py",
    "drilling/test_skill.py", "drilling/test_study.py", "drilling/test_thermal.py", "viz/test_catalog_view.py",
    "drilling/test_volume.py", "drilling/test_xray.py", "faults/test_rig_setup.py",
    "fuzz/test_codec_properties.py", "fuzz/test_config_properties.py",
    "models/test_bic.py", "models/test_classify.py", "models/test_cli.py", "models/test_data.py",
    "models/test_hcrf.py", "models/test_hmm.py", "models/test_hmm_gmr.py",
    "models/test_hmm_gmr_batch.py", "models/test_modelfile.py", "models/test_real_data.py",
    "models/test_seds.py", "models/test_single_stream_paths.py", "models/test_streaming.py",
    "phantom/test_sim_stylus.py", "phantom/test_stylus_operator.py",
    "phantom/test_stylus_render.py", "record/test_data.py", "record/test_files.py",
    "record/test_schema_fast.py", "record/test_catalog_export.py", "servo/test_servo_bad_input.py",
    "servo/test_servo_equivalence.py", "servo/test_servo_estop.py",
    "servo/test_servo_live_limits.py", "study/test_ch2_physics.py", "study/test_ch3_compare.py",
    "study/test_ch3_runtime_path.py", "study/test_ch4_driver.py",
    "study/test_ch4_study_parts.py", "study/test_ch4_tracks.py", "study/test_ch4_training.py",
    "study/test_committed_results.py", "study/test_posthoc_oracles.py",
    "study/test_protocol.py", "study/test_protocol_checks.py",
    "study/test_protocol_simulated.py", "study/test_report_tables.py",
    "study/test_rm_anova_oracles.py", "study/test_stats_input.py",
    "study/test_study_run_identity.py", "study/test_study_setup.py", "stylus/test_ch2_study.py",
    "stylus/test_stylus_guidance.py", "stylus/test_stylus_sim.py",
    "stylus/test_stylus_training.py", "test_adding_a_device.py", "test_architecture.py",
    "test_ch4_study.py", "test_features.py", "test_guidance_commands.py", "test_messages.py",
    "test_metrics.py", "test_param_ranges.py", "test_seds_setpoints.py", "test_stats.py",
    # subprocesses without a wall-clock bound: a study killed and resumed, kernels compiled
    "study/test_protocol_resume.py", "models/test_kernels.py", "test_numba_cache.py",
    "study/test_study_workers.py",
}
# the small studies are run once per worker process (the small_study fixture): their
# readers share one lane so each study runs once
SMALL_STUDY_READERS = {"drilling/test_study.py", "stylus/test_ch2_study.py", "test_ch4_study.py",
                      "study/test_committed_results.py"}
TESTS = Path(__file__).resolve().parent


def lane_of(module: str) -> str:
    """The xdist group of a test module (a path relative to tests/)."""
    if module in SMALL_STUDY_READERS:
        return "small_studies"
    if module in BESIDE_OTHERS:
        return module
    return "serial"


def pytest_addoption(parser):
    group = parser.getgroup("lbg_net lanes and load")
    group.addoption("--lane", choices=("all", "serial", "beside"), default="all",
                    help="run only the serial lane (buses, processes, servo loops, latency "
                         "bounds) or only the tests that run beside others")
    group.addoption("--under-load", action="store_true",
                    help="run while a CPU hog (a plain busy-loop process, started and stopped "
                         "by this run) takes one core: the suite must stay green on a busy host")


def pytest_collection_modifyitems(config, items):
    """One xdist group per module beside others (its module fixtures are built once), one
    for the small-study readers, and one "serial" group for the rest; ``--lane`` keeps one
    side only."""
    lane = config.getoption("--lane")
    kept, dropped = [], []
    for item in items:
        group = lane_of(Path(str(item.fspath)).resolve().relative_to(TESTS).as_posix())
        item.add_marker(pytest.mark.xdist_group(group))
        if lane == "all" or (lane == "serial") == (group == "serial"):
            kept.append(item)
        else:
            dropped.append(item)
    if dropped:
        config.hook.pytest_deselected(items=dropped)
        items[:] = kept


def _is_xdist_worker(config) -> bool:
    return hasattr(config, "workerinput")


def pytest_configure(config):
    """``--under-load``: the controlling process starts the CPU hog once (xdist workers
    share it), before any test."""
    if config.getoption("--under-load") and not _is_xdist_worker(config):
        from lbg_net.testing import CpuHog

        config._lbg_cpu_hog = CpuHog().start()


def pytest_unconfigure(config):
    hog = getattr(config, "_lbg_cpu_hog", None)
    if hog is not None:
        hog.stop()


#: a test slower than this on the CI machine is a candidate for a shared fixture or a
#: smaller config (reported, not failed: a busy host must not turn it red)
SLOW_TEST_S = 60.0


def pytest_terminal_summary(terminalreporter, exitstatus, config):
    hog = getattr(config, "_lbg_cpu_hog", None)
    if hog is not None:
        hog.stop()
        terminalreporter.write_line(hog.summary())
    slow = sorted(((r.duration, r.nodeid) for r in terminalreporter.stats.get("passed", [])
                   + terminalreporter.stats.get("failed", [])
                   if getattr(r, "when", "") == "call" and r.duration > SLOW_TEST_S), reverse=True)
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
