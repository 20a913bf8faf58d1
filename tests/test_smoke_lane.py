"""The smoke lane (``python -m pytest -m smoke``, README) keeps one test per layer: a
marker lost in a refactor fails here, not silently in somebody's edit-run loop."""

import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]

#: layer -> the module holding its smoke test
LAYERS = {
    "codec": "tests/test_messages.py",
    "a service on the bus": "tests/test_service_bus.py",
    "a servo kernel": "tests/servo/test_servo_equivalence.py",
    "a model fit": "tests/models/test_hmm.py",
    "a study": "tests/study/test_protocol_simulated.py",
    "the CLI": "tests/cli/test_cli.py",
}


def test_the_smoke_lane_has_a_test_in_every_layer():
    out = subprocess.run([sys.executable, "-m", "pytest", "-m", "smoke", "--collect-only", "-q",
                          "-n", "0", "-p", "no:cacheprovider"],
                         cwd=ROOT, capture_output=True, text=True, timeout=300)
    assert out.returncode == 0, out.stdout + out.stderr
    ids = [line for line in out.stdout.splitlines() if "::" in line]
    modules = {line.split("::")[0] for line in ids}
    missing = {layer: m for layer, m in LAYERS.items() if m not in modules}
    assert not missing, f"no smoke test in {missing}"
    # one test function per layer (parametrised cases count once), nothing else
    functions = {line.split("[")[0] for line in ids}
    assert len(functions) == len(LAYERS) and modules == set(LAYERS.values()), sorted(functions)
