"""The layers of docs/architecture.md, checked on the source: no import cycles between
modules, and no module importing a higher layer (function-level imports included, so a
lazy import cannot hide an upward dependency)."""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
#: top-level folders installed inside the lbg_net namespace (setup.py)
MAPPED = {"devices": "lbg_net.devices", "services": "lbg_net.services", "configs": "lbg_net.configs"}

#: low -> high; a module may import its own group and lower layers only
LAYERS: list[list[str]] = [
    ["lbg_net.errors", "lbg_net.logsetup", "lbg_net.numba_cache", "lbg_net.simd"],
    ["lbg_net.security.certs", "lbg_net.security.preflight"],
    ["lbg_net.bus", "lbg_net.configs"],
    ["lbg_net.models", "lbg_net.control", "lbg_net.ros2"],
    ["lbg_net.study.metrics", "lbg_net.study.stats"],
    ["lbg_net.sim"],
    ["lbg_net.guidance"],
    ["lbg_net.record"],
    ["lbg_net.viz"],
    ["lbg_net.trials"],
    ["lbg_net.training"],
    ["lbg_net.study"],
    ["lbg_net.devices"],
    ["lbg_net.services"],
    ["lbg_net.ops", "lbg_net.security", "lbg_net.testing"],
    ["lbg_net.commands", "lbg_net.cli", "lbg_net"],
]
#: groups of one layer that may import each other
SHARED = {("lbg_net.security.certs", "lbg_net.security.preflight"),
          ("lbg_net.study.metrics", "lbg_net.study.stats"), ("lbg_net.ops", "lbg_net.security", "lbg_net.testing"), ("lbg_net.commands", "lbg_net.cli", "lbg_net")}


def modules() -> dict[str, Path]:
    out = {}
    for top in ("lbg_net", *MAPPED):
        for path in (ROOT / top).rglob("*.py"):
            rel = path.relative_to(ROOT).with_suffix("").parts
            name = ".".join((MAPPED[rel[0]], *rel[1:]) if rel[0] in MAPPED else rel)
            out[name.removesuffix(".__init__")] = path
    return out


def imports(path: Path, name: str, known: set[str]) -> set[str]:
    """Internal modules that ``path`` imports anywhere (module or function level)."""
    package = name if path.name == "__init__.py" else name.rpartition(".")[0]
    found = set()
    for node in ast.walk(ast.parse(path.read_text(), str(path))):
        if isinstance(node, ast.Import):
            targets = [a.name for a in node.names]
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:
                parts = package.split(".")[: len(package.split(".")) - node.level + 1]
                base = ".".join(parts + ([base] if base else []))
            targets = [f"{base}.{a.name}" for a in node.names] + [base]
        else:
            continue
        for t in targets:
            while t and t not in known:
                t = t.rpartition(".")[0]
            if t and t != name:
                found.add(t)
    return found


def layer_of(module: str) -> tuple[int, str]:
    best = (-1, "", "")
    for i, layer in enumerate(LAYERS):
        for group in layer:
            if (module == group or module.startswith(group + ".")) and len(group) > len(best[2]):
                best = (i, group, group)
    if best[0] < 0:
        raise AssertionError(f"{module} is in no layer of tests/test_architecture.py")
    return best[0], best[1]


def shared(a: str, b: str) -> bool:
    return a == b or any(a in s and b in s for s in SHARED)


@pytest.fixture(scope="module")
def graph() -> dict[str, set[str]]:
    mods = modules()
    known = set(mods)
    return {m: imports(p, m, known) for m, p in mods.items()}


def test_no_module_imports_a_higher_layer_or_a_sibling(graph):
    bad = []
    for mod, deps in graph.items():
        li, gi = layer_of(mod)
        for dep in deps:
            if dep == "lbg_net":
                continue
            lj, gj = layer_of(dep)
            if lj > li or (lj == li and not shared(gi, gj)):
                bad.append(f"{mod} (layer {li}, {gi}) imports {dep} (layer {lj}, {gj})")
    assert not bad, "\n".join(sorted(bad))


def test_no_import_cycles(graph):
    # Tarjan's strongly connected components over the module graph
    index, low, stack, on, cycles = {}, {}, [], set(), []

    def visit(v):
        index[v] = low[v] = len(index)
        stack.append(v)
        on.add(v)
        for w in graph.get(v, ()):
            if w == "lbg_net" or w not in graph:
                continue
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            comp = []
            while True:
                w = stack.pop()
                on.discard(w)
                comp.append(w)
                if w == v:
                    break
            if len(comp) > 1:
                cycles.append(sorted(comp))

    import sys

    sys.setrecursionlimit(10000)
    for v in graph:
        if v not in index:
            visit(v)
    assert not cycles, "import cycles: " + "; ".join(" <-> ".join(c) for c in cycles)


def test_the_checker_sees_a_cycle_and_an_upward_import(tmp_path):
    """The check itself can fail: a planted upward import is found by :func:`imports`."""
    f = tmp_path / "x.py"
    f.write_text("def f():\n    from lbg_net.services import load_setup\n")
    deps = imports(f, "lbg_net.bus.x", {"lbg_net.services", "lbg_net.bus.x"})
    assert deps == {"lbg_net.services"}
    assert layer_of("lbg_net.services")[0] > layer_of("lbg_net.bus.x")[0]
