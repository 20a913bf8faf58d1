"""Each subject's schedule: the practice trials, then the test trials in the subject's
condition order (within) or its group's condition (between), with the rest prompts.

The schedule is a pure function of the protocol and the subject's ID, so a resumed
session walks exactly the trials an uninterrupted one would have.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

import numpy as np

from lbg_net.errors import ConfigError
from lbg_net.study.protocol.counterbalance import assign_orders, orders_for
from lbg_net.study.protocol.schema import Counterbalancing, Protocol


@dataclass(frozen=True)
class TrialPlan:
    """One trial to run. ``index`` is its place in the subject's schedule (the resume key);
    ``repetition`` counts the trials of the same (phase, task, condition) from 0."""

    subject: str
    subject_index: int
    index: int
    phase: Literal["practice", "test"]
    condition: str
    guidance: str
    task: str
    repetition: int
    group: str
    rest_before_s: float = 0.0

    def describe(self) -> str:
        task = f" task {self.task}" if self.task else ""
        return (f"{self.subject} trial {self.index + 1} ({self.phase}{task}): condition {self.condition} "
                f"[guidance {self.guidance}], repetition {self.repetition + 1}")


@dataclass(frozen=True)
class SubjectSchedule:
    subject: str
    subject_index: int
    group: str                       # between: the group name; within: "order <k>"
    order: tuple[str, ...]           # the subject's condition order
    trials: tuple[TrialPlan, ...]


def subject_index(protocol: Protocol, subject: str) -> int:
    ids = protocol.subject_ids()
    if subject not in ids:
        raise ConfigError(f"unknown subject {subject!r} (this protocol has {ids[0]}..{ids[-1]})", key="--subject")
    return ids.index(subject)


def _group_of(protocol: Protocol, index: int) -> tuple[str, str]:
    """(group name, its condition) of subject ``index`` in a between design: each population
    takes a block of consecutive IDs, shuffled (seeded) over that population's groups."""
    start = 0
    for population in dict.fromkeys(g.population for g in protocol.groups):
        groups = [g for g in protocol.groups if g.population == population]
        size = sum(g.subjects for g in groups)
        if index < start + size:
            slots = [g for g in groups for _ in range(g.subjects)]
            rng = np.random.default_rng([protocol.seed, sum(map(ord, population))])
            g = slots[int(rng.permutation(size)[index - start])]
            return g.name, g.condition
        start += size
    raise AssertionError("subject index outside the groups (checked on load)")


def _order_of(protocol: Protocol, index: int) -> tuple[int, tuple[str, ...]]:
    cb = protocol.counterbalancing or Counterbalancing()
    orders = orders_for(cb.method, protocol.condition_names, cb.double_odd)
    k = assign_orders(len(orders), protocol.subjects, cb.seed)[index]
    return k, orders[k]


def schedule_for(protocol: Protocol, subject: str) -> SubjectSchedule:
    index = subject_index(protocol, subject)
    if protocol.design == "between":
        group, condition = _group_of(protocol, index)
        order: tuple[str, ...] = (condition,)
    else:
        k, order = _order_of(protocol, index)
        group = f"order {k + 1}"
    tasks = protocol.tasks or ("",)
    plans: list[TrialPlan] = []

    def add(phase, condition, task, repetition, rest):
        plans.append(TrialPlan(subject, index, len(plans), phase, condition, protocol.condition(condition).guidance,
                               task, repetition, group, rest))

    practice = protocol.practice.condition or order[0]
    for r in range(protocol.practice.trials):
        add("practice", practice, tasks[0], r, 0.0)
    rest, done, previous = protocol.rest, 0, ("practice" if protocol.practice.trials else None)
    for task in tasks:
        for condition in order:
            for k in range(protocol.trials_per_condition):
                changed = previous is not None and previous != (task, condition)
                due = (rest.between_conditions and changed) or \
                      (rest.every_trials > 0 and done > 0 and done % rest.every_trials == 0)
                add("test", condition, task, k, rest.seconds if due else 0.0)
                previous, done = (task, condition), done + 1
    return SubjectSchedule(subject, index, group, order, tuple(plans))


def training_subjects(protocol: Protocol) -> tuple[str, ...]:
    """The subjects whose test trials train the models of ``protocol.training`` (none without it)."""
    if protocol.training is None:
        return ()
    return tuple(s for s in protocol.subject_ids() if schedule_for(protocol, s).group in protocol.training.from_groups)


def run_order(protocol: Protocol, subjects: list[str]) -> list[str]:
    """``subjects`` in the order they may run: the training groups' subjects first."""
    first = [s for s in subjects if s in training_subjects(protocol)]
    return first + [s for s in subjects if s not in first]
