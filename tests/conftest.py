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
