"""The simulated executor: each trial of a protocol run by the lock-step simulation of
:mod:`lbg_net.trials` with the chapter study's simulated people (`--simulated-subjects N`).

People, worlds and models come from ``simulation.experiment`` (a configs/experiments
file); the protocol replaces its design keys. A trial's randomness is a function of the
study seed, the subject and the trial (the chapter study's seeding), never of the order
trials run in, so a resumed study stores the same rows as an uninterrupted one and a
protocol trial equals the simulated study's trial of the same subject, mode and index.
Models are trained once into the store's ``models/`` and reused on resume.
"""

from __future__ import annotations

import dataclasses
import json
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

from lbg_net.bus.config import build
from lbg_net.errors import ConfigError
from lbg_net.guidance.stylus import StylusGuidanceConfig
from lbg_net.study import ch2, ch4
from lbg_net.study.protocol.schedule import TrialPlan
from lbg_net.study.protocol.schema import Protocol
from lbg_net.study.protocol.tasks import COLUMNS
from lbg_net.study.runner import load_study
from lbg_net.trials.stylus import TrialSetup

#: ch2's mode label of each stylus guidance mode (its seeds are per label)
STYLUS_LABEL = {mode: label for label, mode in ch2.GUIDANCE_MODE.items()}
#: practice trials of a stylus subject use trial numbers from here (ch2 seeds hold k < 100)
STYLUS_PRACTICE_K = 50
TRAINING_MARK = "protocol_training.json"


@dataclass(frozen=True)
class TrialOutcome:
    metrics: dict
    end_reason: str            # goal_line | time_limit | key_press
    seed: int | None = None


def _experiment(protocol: Protocol, chapter: str, file: str):
    if protocol.simulation is None:
        raise ConfigError(f"the simulated executor needs 'simulation.experiment' (a configs/experiments/{chapter}"
                          "*.yaml)", file=file, key="simulation")
    module, cfg = load_study(protocol.simulation.experiment)
    if module is not {"ch4": ch4, "ch2": ch2}[chapter]:
        raise ConfigError(f"task {protocol.task} runs a {chapter} experiment, not {module.__name__}",
                          file=file, key="simulation.experiment")
    return cfg


def _guidance_configs(protocol: Protocol, base, file: str) -> dict[str, object]:
    """Each condition's guidance config: ``base`` with the condition's mode and ``params``
    (keys and types checked against the config class, errors naming the condition)."""
    out = {}
    for i, c in enumerate(protocol.conditions):
        built = build(type(base), c.params, file=file, key=f"conditions[{i}].params")
        changes = {k: getattr(built, k) for k in c.params}
        out[c.name] = dataclasses.replace(base, **changes, mode=c.guidance)
    return out


class SimulatedDrive:
    """Chapter 4: a simulated novice drives a random slalom track (lbg_net.trials.drive)."""

    name = "simulated"

    def __init__(self, protocol: Protocol, file: str, folder: Path, log: Callable[[str], None] = print):
        cfg = _experiment(protocol, "ch4", file)
        self.cfg = dataclasses.replace(cfg, subjects=protocol.subjects, trials=protocol.trials_per_condition,
                                       seed=protocol.seed, max_time_s=protocol.end.time_limit_s,
                                       paired_noise=True, negative_control=False)
        self.protocol, self.folder, self.log = protocol, Path(folder), log
        self.guidance = _guidance_configs(protocol, self.cfg.guidance, file)
        self.base = ch4.base_setup(self.cfg)
        self.spec = None

    def _models(self) -> Path:
        """inference.yaml, trained into ``models/`` unless a finished training of the same
        config is there (the mark is written last, so a training cut short is redone)."""
        if self.cfg.models is not None:
            return self.cfg.models
        mark = self.folder / "models" / TRAINING_MARK
        wanted = json.dumps(dataclasses.asdict(ch4.training_config(self.cfg)), sort_keys=True, default=str)
        if mark.is_file() and mark.read_text() == wanted:
            self.log(f"using the trained models in {mark.parent}")
            return mark.parent / "inference.yaml"
        self.log("training the chapter 4 models (once per study)")
        spec_path, _, _ = ch4.train_or_load(self.cfg, self.base, self.folder)
        mark.write_text(wanted)
        return spec_path

    def prepare(self) -> None:
        from lbg_net.sim.world.tracks import check_disjoint
        from lbg_net.training.drive import load_inference_spec, training_record

        if self.spec is not None:
            return
        spec_path = self._models()
        record = training_record(spec_path)
        ch4._check_people_and_tracks(self.cfg, record)
        if self.cfg.world is None and self.protocol.practice.trials:
            practice = [self._track(p) for p in self._practice_plans()]
            check_disjoint(record.get("track_seeds", []), practice, key="track_seed")
        self.spec = load_inference_spec(spec_path)

    def _practice_plans(self):
        n = self.protocol.practice.trials
        return [TrialPlan("", s, r, "practice", "", "", "", r, "") for s in range(self.cfg.subjects)
                for r in range(n)]

    def _track(self, plan: TrialPlan) -> int:
        """Test trial k of subject s: the study's k-th track of s (every mode the same track);
        practice tracks follow all test tracks."""
        c = self.cfg
        if plan.phase == "test":
            return c.track_seed + plan.subject_index * c.trials + plan.repetition
        return c.track_seed + c.subjects * c.trials + plan.subject_index * self.protocol.practice.trials + \
            plan.repetition

    def switch(self, plan: TrialPlan) -> None:
        """Nothing to switch: each lock-step trial builds its guidance from the condition."""

    def run(self, plan: TrialPlan) -> TrialOutcome:
        track = self._track(plan)
        setup = ch4.trial_setup(self.cfg, self.base, track)
        seed = ch4.trial_seed(self.cfg, track)
        person = ch4.study_person(self.cfg, plan.subject_index)
        tr = ch4.drive_mode(setup, person, plan.guidance, self.spec, self.guidance[plan.condition], seed)
        rec = ch4.trial_record(plan.subject_index, plan.condition, plan.repetition, tr,
                               track_seed=None if self.cfg.world else track, compliance=round(person.compliance, 4))
        return TrialOutcome({k: rec[k] for k in COLUMNS["drive"]}, "goal_line" if tr.finished else "time_limit", seed)

    def close(self) -> None:
        pass


class SimulatedStylus:
    """Chapter 2: a simulated subject traces the square or the peg task with the Phantom
    (lbg_net.trials.stylus), with the gesture HMM/HCRF models of the study."""

    name = "simulated"

    def __init__(self, protocol: Protocol, file: str, folder: Path, log: Callable[[str], None] = print):
        cfg = _experiment(protocol, "ch2", file)
        labels = tuple(dict.fromkeys(STYLUS_LABEL[c.guidance] for c in protocol.conditions))
        if protocol.trials_per_condition > STYLUS_PRACTICE_K or protocol.practice.trials > STYLUS_PRACTICE_K:
            raise ConfigError(f"the simulated stylus trials hold <= {STYLUS_PRACTICE_K} trials per condition",
                              file=file, key="trials_per_condition")
        self.cfg = dataclasses.replace(cfg, subjects=protocol.subjects, trials=protocol.trials_per_condition,
                                       seed=protocol.seed, max_time_s=protocol.end.time_limit_s,
                                       tasks=protocol.tasks or ("square",),
                                       modes=labels if len(labels) > 1 else cfg.modes)
        self.protocol, self.folder, self.log = protocol, Path(folder), log
        base = StylusGuidanceConfig(constant_stiffness=self.cfg.constant_stiffness, damping=self.cfg.damping)
        self.guidance = _guidance_configs(protocol, base, file)
        self.engines: dict[str, object] | None = None
        self.skills = ch2.subject_draws(self.cfg)

    def prepare(self) -> None:
        from lbg_net.guidance.inference import InferenceEngine
        from lbg_net.training.drive import load_inference_spec

        if self.engines is not None:
            return
        self.engines = {}
        learned = {"hmm": ch2.HMM_SPEC, "hcrf": ch2.HCRF_SPEC}
        wanted = {c.guidance for c in self.protocol.conditions} & set(learned)
        if wanted:
            models = ch2.prepare_models(self.cfg, self.folder, self.log)
            self.engines = {g: InferenceEngine(load_inference_spec(models / learned[g])) for g in wanted}

    def switch(self, plan: TrialPlan) -> None:
        """Nothing to switch (see SimulatedDrive.switch)."""

    def run(self, plan: TrialPlan) -> TrialOutcome:
        i, task_name = plan.subject_index, plan.task or self.cfg.tasks[0]
        u = self.skills[i]
        k = plan.repetition + (STYLUS_PRACTICE_K if plan.phase == "practice" else 0)
        record, _ = ch2.run_trial(self.cfg, self.engines.get(plan.guidance), TrialSetup(
            max_time_s=self.cfg.max_time_s), ch2.route_for(self.cfg, task_name, i), task_name,
            self.cfg.tasks.index(task_name), plan.subject, i, u, ch2.subject_skill(self.cfg, u, plan.subject), k,
            STYLUS_LABEL[plan.guidance], guidance=self.guidance[plan.condition])
        return TrialOutcome({c: record[c] for c in COLUMNS["stylus"]},
                            "goal_line" if record["finished"] else "time_limit", record["seed"])

    def close(self) -> None:
        pass


EXECUTORS = {"drive": SimulatedDrive, "stylus": SimulatedStylus}


def simulated_executor(protocol: Protocol, file: str, folder: Path, log: Callable[[str], None] = print):
    cls = EXECUTORS.get(protocol.task)
    if cls is None:
        raise ConfigError(f"the simulated executor does not run {protocol.task} trials yet (docs/studies.md)",
                          file=file, key="task")
    return cls(protocol, file, folder, log)
