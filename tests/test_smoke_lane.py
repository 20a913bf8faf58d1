"""The smoke lane (``python -m pytest -m smoke``, README) keeps one test per layer: a
marker lost in a refactor fails here, not silently in somebody's edit-run loop."""

import ast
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


def _is_smoke(decorator: ast.expr) -> bool:
    return ast.unparse(decorator) == "pytest.mark.smoke"


def smoke_tests() -> list[str]:
    """``module::function`` of every test function marked smoke anywhere under tests/."""
    found = []
    for path in sorted((ROOT / "tests").rglob("test_*.py")):
        for node in ast.walk(ast.parse(path.read_text(), str(path))):
            if isinstance(node, ast.FunctionDef) and any(_is_smoke(d) for d in node.decorator_list):
                found.append(f"{path.relative_to(ROOT).as_posix()}::{node.name}")
    return found


def test_the_smoke_lane_has_one_test_in_every_layer_and_nothing_else():
    marked = smoke_tests()
    modules = [t.split("::")[0] for t in marked]
    assert sorted(modules) == sorted(LAYERS.values()), marked


def test_pytest_selects_exactly_the_marked_tests():
    out = subprocess.run([sys.executable, "-m", "pytest", "-m", "smoke", "--collect-only", "-q",
                          "-n", "0", "-p", "no:cacheprovider", *LAYERS.values()],
                         cwd=ROOT, capture_output=True, text=True, timeout=300)
    assert out.returncode == 0, out.stdout + out.stderr
    selected = {line.split("[")[0] for line in out.stdout.splitlines() if "::" in line}
    assert selected == set(smoke_tests())
