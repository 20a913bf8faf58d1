"""The study protocol file: typed, frozen, checked on load (errors name the file and the key).

A protocol says what a study runs with real (or simulated) people: the task and
its setup, the conditions (a guidance mode and its parameters each), the design
(within: every subject every condition, in a counterbalanced order; between: one
group per subject), practice, trials per condition, what ends a trial, rest
prompts, and the analysis run at the end. Reference: docs/studies.md.
"""

from __future__ import annotations

import dataclasses
import logging
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Literal

from lbg_net.bus.config import build, load_yaml
from lbg_net.errors import ConfigError
from lbg_net.study.protocol.counterbalance import orders_for
from lbg_net.study.protocol.tasks import known_metrics
from lbg_net.study.stats import MIN_SUBJECTS_REPEATED

log = logging.getLogger("lbg_net.study.protocol")

TaskKind = Literal["drive", "stylus", "drill"]
Method = Literal["balanced_latin_square", "full_permutation", "fixed"]
Population = Literal["novice", "expert", "resident"]

#: guidance modes each task's engine knows (the ``mode`` of WheelGuidanceConfig /
#: StylusGuidanceConfig; ``lbg`` is the chapter 3 expert-HCRF guidance)
GUIDANCE_MODES: dict[str, tuple[str, ...]] = {
    "drive": ("none", "constant", "sg_vic", "mg_vic"),
    "stylus": ("none", "constant", "hmm", "hcrf"),
    "drill": ("none", "lbg"),
}
#: the second within-subject factor a task can have (chapter 2: the two tasks)
TASK_LEVELS: dict[str, tuple[str, ...]] = {"drive": (), "stylus": ("square", "peg"), "drill": ()}


@dataclass(frozen=True)
class Condition:
    """One level of the study's factor: a name (the label in the tables) and the guidance
    mode it runs, with overrides of that task's guidance config (``params``: keys of
    WheelGuidanceConfig or StylusGuidanceConfig, checked by the executor)."""

    name: str
    guidance: str
    params: dict[str, Any] = field(default_factory=dict)


@dataclass(frozen=True)
class Group:
    """A between-subject group: its condition, its size and who is recruited into it."""

    name: str
    condition: str
    subjects: int
    population: Population = "novice"

    def __post_init__(self) -> None:
        if self.subjects < 1:
            raise ConfigError(f"must be >= 1 (got {self.subjects})", key="subjects")


@dataclass(frozen=True)
class Training:
    """Guidance models trained on some groups' own trials (chapter 3: the expert and the
    resident HCRF on the E-NG and R-NG drills): every subject of ``from_groups`` runs its test
    trials first, the models are trained once on them, then the ``before`` groups (whose
    guidance runs on those models) may run. ``lbg-net study run`` orders the subjects so."""

    from_groups: tuple[str, ...]
    before: tuple[str, ...]


#: guidance modes that run on models trained from a study's own trials (need ``training``)
TRAINED_GUIDANCE: dict[str, tuple[str, ...]] = {"drive": (), "stylus": (), "drill": ("lbg",)}


@dataclass(frozen=True)
class Counterbalancing:
    """Condition orders of a within design. ``balanced_latin_square``: n orders for an even
    number of conditions, the double square (2n: each row and its mirror) for an odd one,
    since a single odd square is not balanced for first-order carry-over; ``double_odd: false``
    asks for the single odd square and is refused. ``full_permutation``: all n! orders.
    ``fixed``: the listed order for everyone. ``seed`` shuffles which subject gets which
    order, block by block (each block of len(orders) subjects gets every order once)."""

    method: Method = "balanced_latin_square"
    seed: int = 0
    double_odd: bool = True


@dataclass(frozen=True)
class Practice:
    """Familiarisation trials before the test trials (thesis: 5 or 10 minutes with the
    setup); recorded with ``phase=practice`` and left out of the analysis."""

    trials: int = 0
    condition: str | None = None  # default: the subject's first condition

    def __post_init__(self) -> None:
        if self.trials < 0:
            raise ConfigError(f"must be >= 0 (got {self.trials})", key="trials")


@dataclass(frozen=True)
class TrialEnd:
    """What ends a trial: the goal line (the task's finish), the time limit, and (live) a
    key press of the experimenter; the end reason is stored with the trial."""

    goal_line: bool = True
    time_limit_s: float = 90.0
    key_press: bool = True

    def __post_init__(self) -> None:
        if not self.time_limit_s > 0:
            raise ConfigError(f"must be > 0 (got {self.time_limit_s})", key="time_limit_s")


@dataclass(frozen=True)
class Rest:
    """Rest prompts: between two conditions and/or after every ``every_trials`` trials."""

    between_conditions: bool = True
    every_trials: int = 0       # 0: only between conditions
    seconds: float = 60.0

    def __post_init__(self) -> None:
        if self.every_trials < 0:
            raise ConfigError(f"must be >= 0 (got {self.every_trials})", key="every_trials")
        if not self.seconds >= 0:
            raise ConfigError(f"must be >= 0 (got {self.seconds})", key="seconds")


@dataclass(frozen=True)
class Analysis:
    """The statistics of :mod:`lbg_net.study.report` run on the stored test trials."""

    metrics: tuple[str, ...]
    design: Literal["repeated", "between"] = "repeated"
    posthoc: Literal["bonferroni", "holm", "tukey"] = "bonferroni"
    second_factor: Literal["task"] | None = None
    title: str = ""


@dataclass(frozen=True)
class Simulation:
    """The simulated executor's people, worlds and models: a simulated study's config
    (configs/experiments/*.yaml) whose design keys (subjects, modes, trials) the protocol
    replaces."""

    experiment: Path


@dataclass(frozen=True)
class Live:
    """The live executor: the setup launched once, the service whose ``mode_param`` switches
    the guidance (live parameters), and the recorder that writes one MCAP per session."""

    setup: Path
    guidance_service: str = "wheel_guidance"
    mode_param: str = "mode"
    params_path: str = "wheel"     # where a condition's params sit in the guidance service's params
    recorder: str = "recorder"     # the session recorder's service name
    world: Path | None = None      # the obstacle world, stored in the MCAP (cones-hit metric)
    #: services whose live ``episode`` the executor steps before each trial, which puts a
    #: simulated robot back at its world's start (``robot`` with driver sim, ``sim_robot``);
    #: empty (a real robot): the executor asks the experimenter to put it back, and waits
    reset: tuple[str, ...] = ()
    #: where the inference models come from: ``setup`` (the setup's own ``spec``) or
    #: ``study``: the models the simulated executor trains from ``simulation.experiment``,
    #: trained once into the store's ``models/`` before the first live session and put
    #: into ``inference_service``'s ``spec`` of the session's setup copy
    models: Literal["setup", "study"] = "setup"
    inference_service: str = "inference"


@dataclass(frozen=True)
class Protocol:
    task: TaskKind
    design: Literal["within", "between"]
    subjects: int
    conditions: tuple[Condition, ...]
    analysis: Analysis
    name: str = ""                        # default: the file's stem
    seed: int = 0
    trials_per_condition: int = 1
    #: aborted attempts of one trial in one session before the session stops (a trial that
    #: keeps aborting is a rig problem, not something to retry forever; --resume offers it again)
    max_attempts_per_trial: int = 3
    tasks: tuple[str, ...] = ()           # stylus: the tasks each subject does (a within factor)
    groups: tuple[Group, ...] = ()        # between designs
    training: Training | None = None      # between designs: groups whose trials train the others' guidance
    counterbalancing: Counterbalancing | None = None
    practice: Practice = Practice()
    end: TrialEnd = TrialEnd()
    rest: Rest = Rest()
    simulation: Simulation | None = None
    live: Live | None = None

    def condition(self, name: str) -> Condition:
        return next(c for c in self.conditions if c.name == name)

    @property
    def condition_names(self) -> tuple[str, ...]:
        return tuple(c.name for c in self.conditions)

    def subject_ids(self) -> tuple[str, ...]:
        """S01..SNN; in a between design the groups' populations take consecutive blocks
        (docs/studies.md), so the experimenter knows which IDs to give to whom."""
        width = max(2, len(str(self.subjects)))
        return tuple(f"S{i + 1:0{width}d}" for i in range(self.subjects))


def _check(p: Protocol, file: str) -> None:
    """Cross-key rules the types cannot say; each error names the key."""
    def fail(key: str, reason: str) -> None:
        raise ConfigError(reason, file=file, key=key)

    modes = GUIDANCE_MODES[p.task]
    names = [c.name for c in p.conditions]
    if not p.conditions:
        fail("conditions", "at least one condition is needed")
    for i, c in enumerate(p.conditions):
        if c.guidance not in modes:
            fail(f"conditions[{i}].guidance", f"unknown guidance mode {c.guidance!r} for task {p.task} "
                                              f"(known: {', '.join(modes)})")
        if names.count(c.name) > 1:
            fail(f"conditions[{i}].name", f"condition {c.name!r} is defined twice")
    if p.subjects < 1:
        fail("subjects", f"must be >= 1 (got {p.subjects})")
    if p.trials_per_condition < 1:
        fail("trials_per_condition", f"must be >= 1 (got {p.trials_per_condition})")
    if p.max_attempts_per_trial < 1:
        fail("max_attempts_per_trial", f"must be >= 1 (got {p.max_attempts_per_trial})")
    for i, t in enumerate(p.tasks):
        if t not in TASK_LEVELS[p.task]:
            known = ", ".join(TASK_LEVELS[p.task]) or "none"
            fail(f"tasks[{i}]", f"unknown task {t!r} for {p.task} (known: {known})")
    if len(set(p.tasks)) != len(p.tasks):
        fail("tasks", "a task is listed twice")
    if p.practice.condition is not None and p.practice.condition not in names:
        fail("practice.condition", f"unknown condition {p.practice.condition!r} (defined: {', '.join(names)})")
    known = known_metrics(p.task)
    if not p.analysis.metrics:
        fail("analysis.metrics", "name at least one metric")
    for i, m in enumerate(p.analysis.metrics):
        if m not in known:
            fail(f"analysis.metrics[{i}]", f"unknown metric {m!r} for task {p.task} (known: {', '.join(known)})")
    if p.analysis.second_factor == "task" and len(p.tasks) < 2:
        fail("analysis.second_factor", "a second factor 'task' needs >= 2 tasks")
    if p.live is not None and p.live.models == "study":
        if p.simulation is None:
            fail("live.models", "models: study trains the simulated executor's models: it needs "
                                "'simulation.experiment'")
        if p.task != "drive":
            fail("live.models", f"models: study is only known for the drive task so far (task {p.task})")
    if p.design == "within":
        _check_within(p, fail)
    else:
        _check_between(p, names, fail)
        _check_training(p, fail)


def _check_training(p: Protocol, fail) -> None:
    groups = {g.name: g for g in p.groups}
    trained = [g.name for g in p.groups if p.condition(g.condition).guidance in TRAINED_GUIDANCE[p.task]]
    t = p.training
    if t is None:
        if trained:
            fail("training", f"group(s) {', '.join(trained)} run guidance trained on other groups' trials: "
                             "name them in training: {from_groups: [...], before: [...]}")
        return
    for key in ("from_groups", "before"):
        listed = getattr(t, key)
        if not listed:
            fail(f"training.{key}", "name at least one group")
        for i, name in enumerate(listed):
            if name not in groups:
                fail(f"training.{key}[{i}]", f"unknown group {name!r} (defined: {', '.join(groups)})")
    both = sorted(set(t.from_groups) & set(t.before))
    if both:
        fail("training.before", f"group(s) {', '.join(both)} cannot train the models and wait for them")
    for name in trained:
        if name not in t.before:
            fail("training.before", f"group {name!r} runs trained guidance: it must run after the training groups")
    for name in t.from_groups:
        if p.condition(groups[name].condition).guidance != "none":
            fail("training.from_groups", f"group {name!r} is guided: the models train on unguided trials")


def _check_within(p: Protocol, fail) -> None:
    if p.training is not None:
        fail("training", "a within design trains no models on its own groups")
    if p.groups:
        fail("groups", "a within design has no groups (every subject runs every condition)")
    if p.analysis.design != "repeated":
        fail("analysis.design", "a within design is analysed as 'repeated'")
    if len(p.conditions) > 1 and p.subjects < MIN_SUBJECTS_REPEATED:
        fail("subjects", f"a repeated-measures design needs >= {MIN_SUBJECTS_REPEATED} subjects (got {p.subjects})")
    cb = p.counterbalancing or Counterbalancing()
    try:
        orders = orders_for(cb.method, p.condition_names, cb.double_odd)
    except ValueError as exc:
        fail("counterbalancing.method" if cb.double_odd else "counterbalancing.double_odd", str(exc))
    if len(orders) > p.subjects:
        fail("counterbalancing.method", f"{cb.method} of {len(p.conditions)} conditions has {len(orders)} orders, "
                                        f"more than the {p.subjects} subjects can take (each order needs a subject)")


def _check_between(p: Protocol, names: list[str], fail) -> None:
    if p.counterbalancing is not None:
        fail("counterbalancing", "a between design has one condition per subject: nothing to counterbalance")
    if not p.groups:
        fail("groups", "a between design needs groups")
    for i, g in enumerate(p.groups):
        if g.condition not in names:
            fail(f"groups[{i}].condition", f"unknown condition {g.condition!r} (defined: {', '.join(names)})")
    if len({g.name for g in p.groups}) != len(p.groups):
        fail("groups", "a group name is used twice")
    total = sum(g.subjects for g in p.groups)
    if total != p.subjects:
        fail("subjects", f"the groups hold {total} subjects, the protocol says {p.subjects}")
    if p.analysis.design != "between":
        fail("analysis.design", "a between design is analysed as 'between'")


def counterbalancing_warning(p: Protocol) -> str | None:
    """A within design whose subjects are not a multiple of its orders: the last block gets
    only some orders, so the orders (and positions) are not equally often run."""
    if p.design != "within" or len(p.conditions) < 2:
        return None
    cb = p.counterbalancing or Counterbalancing()
    n = len(orders_for(cb.method, p.condition_names, cb.double_odd))
    if p.subjects % n == 0:
        return None
    return (f"uneven counterbalancing: {p.subjects} subjects are not a multiple of the {n} {cb.method} orders "
            f"(the last {p.subjects % n} subject(s) take only some orders; {p.subjects - p.subjects % n} or "
            f"{p.subjects - p.subjects % n + n} subjects would balance them)")


def load_protocol(path: str | Path, *, warn: bool = True) -> Protocol:
    """Read and check a protocol file; ConfigError naming the file and key on any problem.
    ``warn``: log the uneven-counterbalancing warning (a warning, not an error)."""
    data = load_yaml(path)
    file = str(path)
    if not isinstance(data, dict):
        raise ConfigError("expected a mapping (a study protocol)", file=file)
    protocol = build(Protocol, data, file=file)
    _check(protocol, file)
    warning = counterbalancing_warning(protocol)
    if warn and warning:
        log.warning("%s: %s", file, warning)
    if not protocol.name:
        protocol = dataclasses.replace(protocol, name=Path(path).stem)
    return protocol
