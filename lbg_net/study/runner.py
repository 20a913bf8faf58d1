"""Simulated user studies (`lbg-net experiment CONFIG`).

A study YAML names its ``study`` (ch2, ch3, ch4); the rest of the file is that
study's typed config. Each study module exposes ``Config`` (a frozen dataclass)
and ``run(config, out_dir) -> StudyResult``; this module loads the file, runs the
study, and writes the results folder: ``config.yaml`` (the file used),
``trials.csv`` (raw per-trial data), ``table.txt`` (the thesis-style table with
ANOVA and pairwise tests) and one PNG bar chart per metric.
"""

from __future__ import annotations

import shutil
from dataclasses import dataclass
from pathlib import Path

from lbg_net.bus.config import build, load_yaml
from lbg_net.errors import ConfigError
from lbg_net.bus.registry import LazyRegistry

STUDIES = LazyRegistry(
    "study",
    {
        "ch2": "lbg_net.study.ch2",
        "ch3": "lbg_net.study.ch3",
        "ch4": "lbg_net.study.ch4",
    },
)


@dataclass(frozen=True)
class StudyResult:
    """Per-trial records (one dict per trial: subject, mode, metrics...) and the
    metric names to tabulate, with the design for the statistics."""

    records: list[dict]
    metrics: tuple[str, ...]
    modes: tuple[str, ...] | None = None  # table/chart order
    design: str = "repeated"      # repeated | between
    posthoc: str = "bonferroni"   # bonferroni | tukey
    title: str = ""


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
    import importlib

    module = importlib.import_module(module_name)
    return module, build(module.Config, body, file=str(path))


def run_study(path: str | Path, out_dir: str | Path | None = None, *, quiet: bool = False) -> tuple[StudyResult, str, Path]:
    """Run the study in ``path``; write the results folder; return (result, table text, folder)."""
    from lbg_net.study.report import write_report

    module, config = load_study(path)
    out = Path(out_dir) if out_dir else Path("results") / Path(path).stem
    out.mkdir(parents=True, exist_ok=True)
    shutil.copyfile(path, out / "config.yaml")
    result: StudyResult = module.run(config, out, quiet=quiet)
    table = write_report(result.records, list(result.metrics), out, modes=result.modes, design=result.design,
                         posthoc=result.posthoc, title=result.title)
    return result, table, out
