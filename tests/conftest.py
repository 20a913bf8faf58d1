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
