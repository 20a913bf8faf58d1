"""One subject's session: walk the schedule from the first trial not yet finished, switch
the condition, run each trial through an executor, store its row once it has ended.

Executors (simulated: :mod:`lbg_net.study.protocol.simulated`; live:
:mod:`lbg_net.ops.study_live`) share one interface::

    name: str                       # the row's "executor"
    prepare() -> None               # idempotent; the first call trains/loads models or launches the setup
    switch(plan) -> None            # put the rig in the plan's condition (live: ParamClient)
    run(plan) -> TrialOutcome       # run one trial; raise TrialAborted to abort it
    close() -> None

A prompter shows the experimenter and the operator what comes next (terminal lines; the
live one waits for Enter). An aborted trial is stored as aborted and offered again.
"""

from __future__ import annotations

from dataclasses import dataclass

from lbg_net.errors import ConfigError, LbgError
from lbg_net.study.protocol.schedule import SubjectSchedule, TrialPlan, schedule_for, training_subjects
from lbg_net.study.protocol.schema import Protocol
from lbg_net.study.protocol.store import ABORTED, FINISHED, ResultsStore


class TrialAborted(LbgError):
    """The trial was stopped before its end (e-stop, the experimenter's abort key, a lost
    service); ``reason`` is stored in the row's end_reason."""

    def __init__(self, reason: str):
        self.reason = reason
        super().__init__(f"trial aborted: {reason}")


class SessionStopped(LbgError):
    """The experimenter ended the session; ``--resume`` continues it."""


class LinePrompter:
    """What comes next, as terminal lines; nothing waits (simulated subjects)."""

    def __init__(self, out=print):
        self.out = out

    def session(self, schedule: SubjectSchedule, remaining: int) -> None:
        self.out(f"subject {schedule.subject} ({schedule.group}, order {' > '.join(schedule.order)}): "
                 f"{remaining} of {len(schedule.trials)} trials to run")

    def rest(self, plan: TrialPlan) -> None:
        self.out(f"  rest {plan.rest_before_s:g} s before the next trial")

    def next(self, plan: TrialPlan) -> None:
        self.out(f"  next: {plan.describe()}")

    def reposition(self, plan: TrialPlan) -> None:
        """A real robot is put back at the start by hand before each trial (live executor)."""
        self.out("  put the robot back at the start line")

    def latched(self, plan: TrialPlan, reason: str) -> None:
        """The rig is e-stopped or a service faulted: the next trial waits for a release."""
        self.out(f"  {reason}: release the e-stop (lbg-net estop --release) before the next trial")

    def ended(self, plan: TrialPlan, end_reason: str, metrics: dict) -> None:
        shown = ", ".join(f"{k}={v:.3g}" if isinstance(v, float) else f"{k}={v}" for k, v in list(metrics.items())[:4])
        self.out(f"  ended ({end_reason}): {shown}")

    def aborted(self, plan: TrialPlan, reason: str) -> bool:
        """True: run the trial again now; False: stop the session."""
        self.out(f"  aborted ({reason}); running it again")
        return True


@dataclass(frozen=True)
class SessionResult:
    subject: str
    ran: int             # trials finished in this session
    aborted: int         # trials stored as aborted in this session (recovered ones included)
    left: int            # trials still to run (0: the subject is done)


def _check_trained_first(protocol: Protocol, schedule: SubjectSchedule, store: ResultsStore) -> None:
    """A subject of a ``training.before`` group runs only once every subject of the training
    groups has finished its test trials (its guidance is trained on them)."""
    if protocol.training is None or schedule.group not in protocol.training.before:
        return
    waiting = [s for s in training_subjects(protocol)
               if not {p.index for p in schedule_for(protocol, s).trials if p.phase == "test"}
               <= store.finished_indices(s)]
    if waiting:
        raise ConfigError(f"subject {schedule.subject} ({schedule.group}) runs guidance trained on the "
                          f"{', '.join(protocol.training.from_groups)} trials: {', '.join(waiting)} must finish "
                          "their test trials first", key="--subject")


def run_session(protocol: Protocol, subject: str, executor, store: ResultsStore, prompter=None,
                resume: bool = False) -> SessionResult:
    """Run ``subject``'s remaining trials. Without ``resume`` a subject with any stored trial
    is refused; with it, a finished subject is reported as having nothing left."""
    prompter = prompter or LinePrompter()
    schedule = schedule_for(protocol, subject)
    if (store.rows(subject) or store.started(subject)) and not resume:
        done = len(store.finished_indices(subject))
        state = "is finished" if done == len(schedule.trials) else f"has {done} finished trial(s)"
        raise ConfigError(f"subject {subject} {state} in {store.folder} (--resume continues a subject)",
                          key="--subject")
    _check_trained_first(protocol, schedule, store)
    lost = store.recover(schedule.trials)
    done = store.finished_indices(subject)
    remaining = [p for p in schedule.trials if p.index not in done]
    if not remaining:
        return SessionResult(subject, 0, len(lost), 0)
    executor.prepare()  # idempotent: once per process
    prompter.session(schedule, len(remaining))
    ran, aborted = 0, len(lost)
    for plan in remaining:
        if plan.rest_before_s:
            prompter.rest(plan)
        for attempt in range(1, protocol.max_attempts_per_trial + 1):
            prompter.next(plan)
            store.begin(plan, executor.name)
            try:
                executor.switch(plan)  # a condition the rig refused aborts the trial
                outcome = executor.run(plan)
            except TrialAborted as exc:
                store.append(store.plan_row(plan, ABORTED, exc.reason, executor.name))
                aborted += 1
                if attempt == protocol.max_attempts_per_trial:
                    raise SessionStopped(
                        f"session of {subject} stopped: trial {plan.index + 1} ({plan.describe()}) aborted "
                        f"{attempt} times (max_attempts_per_trial), last: {exc.reason}; fix the rig, then "
                        "--resume offers the trial again") from None
                if prompter.aborted(plan, exc.reason):
                    continue
                raise SessionStopped(f"session of {subject} stopped after an aborted trial; --resume continues "
                                     f"at trial {plan.index + 1}") from None
            except BaseException as exc:  # Ctrl-C, a crash: the trial is marked, then the error goes on
                store.append(store.plan_row(plan, ABORTED, f"interrupted ({type(exc).__name__})", executor.name))
                raise
            break
        store.append(store.plan_row(plan, FINISHED, outcome.end_reason, executor.name, outcome.seed, outcome.metrics))
        prompter.ended(plan, outcome.end_reason, outcome.metrics)
        ran += 1
    return SessionResult(subject, ran, aborted, 0)
