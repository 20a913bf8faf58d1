"""A tiny study module for the runner tests (registered as ``synthetic`` in the tests only).

It is a fixture for the report pipeline, not a model of people: each subject has a
seeded overall speed, each mode and task a fixed multiplier, and each trial seeded
noise, so a config gives the same records every time and different seeds give
different records.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from lbg_net.errors import ConfigError
from lbg_net.study.runner import StudyResult

MODES = ("NG", "SG-VIC", "MG-VIC")
TASKS = ("low", "medium")
_MODE_FACTOR = {"NG": 1.0, "SG-VIC": 0.93, "MG-VIC": 0.85}
_TASK_FACTOR = {"low": 1.0, "medium": 1.4}


@dataclass(frozen=True)
class Config:
    subjects: int = 6
    seed: int = 0
    modes: tuple[str, ...] = MODES
    trials: int = 2
    two_factor: bool = True
    noise_seed: int = 5

    def __post_init__(self) -> None:
        if self.trials < 1:
            raise ConfigError("must be >= 1", key="trials")


def run(config: Config, out_dir: Path, quiet: bool = False) -> StudyResult:
    rng = np.random.default_rng(config.seed)
    speed = rng.lognormal(0.0, 0.2, config.subjects)
    tasks = TASKS if config.two_factor else TASKS[:1]
    records = []
    for i in range(config.subjects):
        for task in tasks:
            for j, mode in enumerate(config.modes):
                for k in range(config.trials):
                    seed = config.noise_seed * 10_000 + 100 * i + 10 * j + k
                    noise = np.random.default_rng(seed).normal(0.0, 2.0)
                    base = 40.0 * speed[i] * _MODE_FACTOR[mode] * _TASK_FACTOR[task]
                    records.append({"subject": f"s{i + 1:02d}", "mode": mode, "task": task,
                                    "trial": k + 1, "seed": seed, "time_s": base + noise,
                                    "collisions": int(abs(noise) > 2.5)})
    return StudyResult(records, ("time_s",), modes=tuple(config.modes),
                       design="repeated", posthoc="holm", title="Synthetic study",
                       second_factor="task" if config.two_factor else None,
                       second_levels=tasks if config.two_factor else None)
