"""Simulated user studies (`lbg-net experiment CONFIG`) and their reproducible results folders.

A study YAML names its ``study`` (ch2, ch3, ch4); the rest of the file is that
study's typed config. Each study module exposes ``Config`` (a frozen dataclass)
and ``run(config, out_dir) -> StudyResult``; this module loads the file, runs the
study, and writes the results folder:

* ``config.yaml`` -- the file used;
* ``trials.csv`` -- raw per-trial data;
* ``table.txt``, ``table.md``, ``means.csv``, ``anova.csv``, ``pairs.csv`` (and
  ``anova2.csv``, ``simple_effects.csv``, ``cells.csv`` for a second factor) --
  the thesis-style tables (:mod:`lbg_net.study.report`);
* one PNG chart per metric (and per level / interaction);
* ``preregistration.json`` -- every value of the config with its source and the
  rule values (:mod:`lbg_net.study.preregistration`), written before the first
  trial; a folder whose pre-registration differs from the config's stops the run;
* ``manifest.json`` -- the config, every seed, the git commit and whether the
  tree was dirty, the package and library versions, the wall time, the
  SHA-256 of every table and chart and of the pre-registration.

Everything but ``manifest.json`` (which holds the wall time and the commit) is
byte-for-byte the same for the same config and code; :func:`compare_results`
checks a fresh folder against a committed one (``docs/results/<name>/``).
"""

from __future__ import annotations

import dataclasses
import hashlib
import importlib
import inspect
import json
import platform
import shutil
import subprocess
import time
from collections.abc import Callable
from dataclasses import dataclass
from datetime import datetime, timezone
from importlib import metadata
from pathlib import Path
from typing import Any

from lbg_net.bus.config import build, load_yaml
from lbg_net.simd import ENV as SIMD_ENV, simd_in_use
from lbg_net.bus.registry import LazyRegistry
from lbg_net.errors import ConfigError
from lbg_net.study.stats import MIN_SUBJECTS_REPEATED

STUDIES = LazyRegistry(
    "study",
    {
        "ch2": "lbg_net.study.ch2",
        "ch3": "lbg_net.study.ch3",
        "ch4": "lbg_net.study.ch4",
    },
)

MANIFEST = "manifest.json"
CONFIG_COPY = "config.yaml"
_REPO = Path(__file__).resolve().parents[2]


@dataclass(frozen=True)
class StudyResult:
    """Per-trial records (one dict per trial: subject, mode, metrics...) and the
    metric names to tabulate, with the design for the statistics.

    ``second_factor`` names a second within-subject column of the records (e.g.
    ``"task"``, levels in ``second_levels`` order): the report then adds the
    two-way repeated-measures ANOVA and the simple effects (thesis ch. 2 Tables 3, 4).
    """

    records: list[dict]
    metrics: tuple[str, ...]
    modes: tuple[str, ...] | None = None  # table/chart order
    design: str = "repeated"      # repeated | between
    posthoc: str = "bonferroni"   # bonferroni | holm | tukey
    title: str = ""
    second_factor: str | None = None
    second_levels: tuple[str, ...] | None = None


def _check_design(module: Any, body: dict, file: str) -> None:
    """The keys every study shares, checked before the study's own Config so the
    error names the file and the key: ``modes`` against the study's ``MODES`` and
    ``subjects`` against what a repeated-measures ANOVA needs."""
    known = getattr(module, "MODES", None)
    modes = body.get("modes")
    if known is not None and isinstance(modes, list):
        for i, mode in enumerate(modes):
            if mode not in known:
                raise ConfigError(f"unknown mode {mode!r} (known: {', '.join(known)})",
                                  file=file, key=f"modes[{i}]")
    subjects = body.get("subjects")
    if isinstance(subjects, int) and not isinstance(subjects, bool) and \
            subjects < MIN_SUBJECTS_REPEATED:
        raise ConfigError(f"a repeated-measures design needs >= {MIN_SUBJECTS_REPEATED} subjects "
                          f"(got {subjects})", file=file, key="subjects")


def load_study(path: str | Path):
    """-> (study module, typed config)."""
    data = load_yaml(path)
    if not isinstance(data, dict) or "study" not in data:
        raise ConfigError("expected a mapping with a 'study' key (ch2, ch3, ch4)", file=str(path))
    body = dict(data)
    name = body.pop("study")
    module_name = STUDIES._entries.get(name) if isinstance(name, str) else None
    if module_name is None:
        raise ConfigError(f"unknown study {name!r} (known: {', '.join(STUDIES.names())})", file=str(path), key="study")
    module = importlib.import_module(module_name)
    _check_design(module, body, str(path))
    return module, build(module.Config, body, file=str(path))


def run_study(path: str | Path, out_dir: str | Path | None = None, *, quiet: bool = False,
              progress: Callable[[int, int, str], None] | None = None,
              workers: int = 1) -> tuple[StudyResult, str, Path]:
    """Run the study in ``path``; write the results folder; return (result, table text, folder).
    ``progress(done, total, note)`` is called after each trial by studies whose ``run``
    takes a ``progress`` parameter; ``workers`` > 1 runs the trials of studies whose ``run``
    takes ``workers`` (chapter 3) in that many processes, with the same results."""
    from lbg_net.study.report import write_outputs

    t0 = time.perf_counter()
    started = datetime.now(timezone.utc)
    from lbg_net.study import preregistration as prereg

    module, config = load_study(path)
    study = load_yaml(path)["study"]
    out = Path(out_dir) if out_dir else Path("results") / Path(path).stem
    # the pre-registration: computed and checked before anything is written, written before the first trial
    registered = prereg.document(study, preregistration(module, study, config, str(path)), str(path))
    prereg.check_unchanged(out / prereg.FILE, registered)
    out.mkdir(parents=True, exist_ok=True)
    prereg_sha = prereg.write(out / prereg.FILE, registered)
    shutil.copyfile(path, out / CONFIG_COPY)
    code = git_state()
    takes = inspect.signature(module.run).parameters
    extra: dict = {}
    if progress is not None and "progress" in takes:
        extra["progress"] = progress
    if workers > 1 and "workers" in takes:
        extra["workers"] = workers
    result: StudyResult = module.run(config, out, quiet=quiet, **extra)
    files = write_outputs(result.records, list(result.metrics), out, modes=result.modes,
                          design=result.design, posthoc=result.posthoc, title=result.title,
                          second_factor=result.second_factor, second_levels=result.second_levels)
    manifest = {
        "study": study,
        "config_file": str(path),
        "config": _jsonable(dataclasses.asdict(config)),
        "seeds": find_seeds(config, result.records),
        "git": code,
        "package": {"name": "lbg-net", "version": _version("lbg-net")},
        "environment": {"python": platform.python_version(),
                        **{lib: _version(lib) for lib in ("numpy", "scipy", "matplotlib")},
                        "numpy_simd": simd_in_use()},
        "outputs": {p.name: _sha256(p) for p in sorted([out / CONFIG_COPY, *files.tables])},
        "plots": {p.name: _sha256(p) for p in sorted(files.plots)},
        "preregistration": {"file": prereg.FILE, "sha256": prereg_sha, "hash": registered["hash"]},
        "started_utc": started.isoformat(timespec="seconds"),
        "wall_time_s": round(time.perf_counter() - t0, 3),
    }
    (out / MANIFEST).write_text(json.dumps(manifest, indent=2) + "\n")
    return result, files.text, out


def preregistration(module: Any, study: str, config: Any, file: str | None = None) -> list:
    """Every pre-registered value of a study (:mod:`lbg_net.study.preregistration`): the
    config's values and the module's ``preregistration_entries`` (its rules), if any."""
    from lbg_net.study import preregistration as prereg

    hook = getattr(module, "preregistration_entries", None)
    return prereg.entries(study, config, file=file, rules=hook(config, file=file) if hook else ())


# --------------------------------------------------------------------------- manifest parts


def _jsonable(value: Any) -> Any:
    if isinstance(value, dict):
        return {str(k): _jsonable(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_jsonable(v) for v in value]
    if isinstance(value, (str, int, float, bool)) or value is None:
        return value
    return str(value)  # Path, enums


def find_seeds(config: Any, records: list[dict] | None = None) -> dict[str, Any]:
    """Every seed of a run: config fields named ``seed`` / ``*_seed`` at any depth (by key
    path), and the per-trial ``seed`` column of the records when the study records one."""
    found: dict[str, Any] = {}

    def walk(value: Any, where: str) -> None:
        if isinstance(value, dict):
            for k, v in value.items():
                key = f"{where}.{k}" if where else str(k)
                if (k == "seed" or str(k).endswith("_seed")) and isinstance(v, int):
                    found[key] = v
                else:
                    walk(v, key)

    walk(dataclasses.asdict(config) if dataclasses.is_dataclass(config) else config, "")
    trial = [r["seed"] for r in records or [] if isinstance(r.get("seed"), int)]
    if trial:
        found["trials"] = trial
    return found


#: committed study outputs: a run exporting into them while another runs is not a code change
RESULTS_DIR = "docs/results"


def git_state(repo: Path = _REPO) -> dict[str, Any]:
    """{'commit': sha or None, 'dirty': bool or None, 'reason': why None}: dirty when a tracked
    file outside :data:`RESULTS_DIR` differs from the commit. Taken when the run starts, so
    it describes the code that ran, not what was edited while it ran."""
    def git(*args: str) -> str:
        # --no-optional-locks: status must not take .git/index.lock (a concurrent commit would fail)
        return subprocess.run(["git", "--no-optional-locks", "-C", str(repo), *args], check=True,
                              capture_output=True, text=True, timeout=30).stdout

    try:
        commit = git("rev-parse", "HEAD").strip()
        dirty = bool(git("status", "--porcelain", "--untracked-files=no", "--", ".",
                         f":(exclude){RESULTS_DIR}").strip())
    except (OSError, subprocess.SubprocessError) as exc:
        return {"commit": None, "dirty": None, "reason": f"git unavailable: {exc}"}
    return {"commit": commit, "dirty": dirty}


def _version(dist: str) -> str | None:
    try:
        return metadata.version(dist)
    except metadata.PackageNotFoundError:
        return None


def _sha256(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


# --------------------------------------------------------------------------- comparison


def read_manifest(folder: str | Path) -> dict:
    """The manifest of a results folder; ``ConfigError`` naming the file when absent or bad."""
    path = Path(folder) / MANIFEST
    try:
        data = json.loads(path.read_text())
    except FileNotFoundError:
        raise ConfigError("no manifest (not a results folder of `lbg-net experiment`)",
                          file=str(path)) from None
    except ValueError as exc:
        raise ConfigError(f"bad JSON: {exc}", file=str(path)) from None
    if not isinstance(data, dict) or not isinstance(data.get("outputs"), dict):
        raise ConfigError("expected a mapping with 'outputs'", file=str(path))
    return data


def _first_difference(name: str, committed: bytes, fresh: bytes) -> str:
    try:
        a, b = committed.decode().splitlines(), fresh.decode().splitlines()
    except UnicodeDecodeError:
        return f"{name}: bytes differ"
    for i, (x, y) in enumerate(zip(a, b), start=1):
        if x != y:
            return f"{name}: line {i} differs:\n  committed: {x}\n  fresh:     {y}"
    if len(a) != len(b):
        return f"{name}: committed has {len(a)} lines, fresh {len(b)}"
    return f"{name}: line endings or trailing bytes differ"


def compare_results(fresh_dir: str | Path, committed_dir: str | Path, *,
                    include_plots: bool = False) -> list[str]:
    """Differences between a fresh results folder and a committed one; empty when identical.

    Every table, CSV and the config copy listed in either manifest is compared
    byte for byte (charts too with ``include_plots``; they depend on the
    matplotlib/FreeType build). ``manifest.json`` itself is not compared: it holds
    the wall time and the commit.
    """
    fresh, committed = Path(fresh_dir), Path(committed_dir)
    ref, new = read_manifest(committed), read_manifest(fresh)
    kinds = ["outputs"] + (["plots"] if include_plots else [])
    diffs = []
    for kind in kinds:
        listed_ref, listed_new = ref.get(kind, {}), new.get(kind, {})
        for name in sorted(set(listed_ref) | set(listed_new)):
            if name not in listed_ref:
                diffs.append(f"{name}: written by the fresh run, not in {committed}")
            elif name not in listed_new or not (fresh / name).is_file():
                diffs.append(f"{name}: in {committed}, not written by the fresh run")
            elif not (committed / name).is_file():
                diffs.append(f"{name}: listed in {committed / MANIFEST} but missing")
            else:
                a, b = (committed / name).read_bytes(), (fresh / name).read_bytes()
                if a != b:
                    diffs.append(_first_difference(name, a, b))
    simd_ref = ref.get("environment", {}).get("numpy_simd")
    simd_new = new.get("environment", {}).get("numpy_simd")
    if diffs and simd_new is not None and simd_ref != simd_new:
        diffs.append(f"(numpy SIMD differs: fresh {simd_new}, committed {simd_ref or 'not recorded'}; "
                     f"lbg_net pins the portable set through {SIMD_ENV} unless it is set or numpy "
                     f"was imported first: see lbg_net/simd.py)")
    return diffs


#: hand-written files of a committed results folder that an export keeps
EXPORT_KEEPS = ("deviations.md",)


def export_results(run_dir: str | Path, dest: str | Path) -> list[Path]:
    """Make ``dest`` a copy of the results folder ``run_dir``: every file the run wrote
    (sub-folders too: models, options), and no file of an earlier run, but for the
    hand-written :data:`EXPORT_KEEPS` at its top. A ``dest`` that is not empty and not a
    results folder (no manifest) is refused, so a mistyped path deletes nothing."""
    run, dest = Path(run_dir), Path(dest)
    read_manifest(run)
    if dest.is_dir() and any(dest.iterdir()) and not (dest / MANIFEST).is_file():
        raise ConfigError("not a results folder (no manifest) and not empty: refusing to export into it",
                          file=str(dest))
    wanted = {p.relative_to(run) for p in run.rglob("*") if p.is_file()}
    if dest.is_dir():
        for p in sorted(dest.rglob("*"), key=lambda q: len(q.parts), reverse=True):
            rel = p.relative_to(dest)
            if p.is_file() and rel not in wanted and str(rel) not in EXPORT_KEEPS:
                p.unlink()
            elif p.is_dir() and not any(p.iterdir()):
                p.rmdir()
    copied = []
    for rel in sorted(wanted):
        (dest / rel).parent.mkdir(parents=True, exist_ok=True)
        copied.append(Path(shutil.copyfile(run / rel, dest / rel)))
    return copied
