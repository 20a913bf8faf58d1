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
from lbg_net.study import ch2, ch3, ch4
from lbg_net.study import preregistration as prereg
from lbg_net.study.protocol.schedule import TrialPlan, schedule_for, training_subjects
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
    if module is not {"ch4": ch4, "ch2": ch2, "ch3": ch3}[chapter]:
        raise ConfigError(f"task {protocol.task} runs a {chapter} experiment, not {module.__name__}",
                          file=file, key="simulation.experiment")
    return cfg


def preregister(chapter: str, cfg, protocol: Protocol, folder: Path) -> None:
    """The session's ``preregistration.json`` (the experiment's values as the protocol runs
    them, :mod:`lbg_net.study.preregistration`), written before the first trial; a folder
    whose pre-registration differs stops the session naming the file and key."""
    from lbg_net.study.runner import preregistration

    source = str(protocol.simulation.experiment)
    module = {"ch4": ch4, "ch2": ch2, "ch3": ch3}[chapter]
    items = preregistration(module, chapter, cfg, source) + protocol_entries(chapter, protocol)
    body = prereg.document(chapter, items, source)
    prereg.check_unchanged(Path(folder) / prereg.FILE, body)
    prereg.write(Path(folder) / prereg.FILE, body)


#: where a condition's ``params`` keys sit in its chapter's experiment config (the row of
#: the chapter's pre-registration table that classifies them)
PARAM_PREFIX = {"ch4": "guidance.", "ch2": "", "ch3": ""}


def protocol_entries(chapter: str, protocol: Protocol) -> list:
    """The protocol's own numbers beside its experiment's: each condition's guidance mode
    and ``params`` (classified as the experiment key they override: a thesis constant, a
    design choice, an option), and the session's rest, practice and trial-end settings."""
    out = []
    for c in protocol.conditions:
        out.append(prereg.Entry(f"conditions.{c.name}.guidance", c.guidance, "design",
                                rule="the protocol's arms, fixed before the first session",
                                source="the protocol's condition: its guidance mode"))
        for key, value in prereg.flatten(c.params).items():
            kind, src, rule = prereg.classify(chapter, PARAM_PREFIX[chapter] + key)
            out.append(prereg.Entry(f"conditions.{c.name}.{key}", value, kind, rule=rule, source=src))
    session = {"practice": protocol.practice, "end": protocol.end, "rest": protocol.rest}
    for part, value in session.items():
        for key, leaf in prereg.flatten(value).items():
            out.append(prereg.Entry(f"protocol.{part}.{key}", leaf, "design",
                                    rule="the session's schedule, the same for every subject",
                                    source="the protocol's session (docs/studies.md)"))
    return out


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
        cfg = dataclasses.replace(cfg, subjects=protocol.subjects, trials=protocol.trials_per_condition,
                                  seed=protocol.seed, max_time_s=protocol.end.time_limit_s,
                                  paired_noise=True, negative_control=False)
        preregister("ch4", cfg, protocol, folder)
        self.cfg = ch4.resolve(cfg, file=str(protocol.simulation.experiment))
        self.protocol, self.folder, self.log = protocol, Path(folder), log
        self.guidance = _guidance_configs(protocol, self.cfg.guidance, file)
        self.base = ch4.base_setup(self.cfg)
        self.spec = None

    def trained_models(self) -> Path:
        """inference.yaml, trained into ``models/`` unless a finished training of the same
        config is there (the mark is written last, so a training cut short is redone). The
        live executor's ``live.models: study`` runs the same training."""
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
        spec_path = self.trained_models()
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
        preregister("ch2", self.cfg, protocol, folder)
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
            max_time_s=self.cfg.max_time_s, passivity=self.cfg.passivity), ch2.route_for(self.cfg, task_name, i), task_name,
            self.cfg.tasks.index(task_name), plan.subject, i, u, ch2.subject_skill(self.cfg, u, plan.subject), k,
            STYLUS_LABEL[plan.guidance], guidance=self.guidance[plan.condition])
        return TrialOutcome({c: record[c] for c in COLUMNS["stylus"]},
                            "goal_line" if record["finished"] else "time_limit", record["seed"])

    def close(self) -> None:
        pass


#: the chapter 3 group of a protocol group: (population, guidance) -> the ch3 study's mode (its seeds)
DRILL_MODE = {("expert", "none"): "E-NG", ("resident", "lbg"): "R-LbG", ("resident", "none"): "R-NG"}
#: practice drills of a subject use trial numbers from here (ch3's noise streams hold 1..trials)
DRILL_PRACTICE_K = 1000
DRILL_MODELS = "drill_training.json"


class SimulatedDrill:
    """Chapter 3: a simulated expert or resident drills the planned path in the femur
    phantom (lbg_net.sim.operators.drilling); R-LbG drills with the expert HCRF guidance,
    trained once on the training groups' test drills (``protocol.training``) and cached in
    ``models/``. Subject ``i`` of a group (by ID) is the ch3 study's subject ``i`` of that group."""

    name = "simulated"

    def __init__(self, protocol: Protocol, file: str, folder: Path, log: Callable[[str], None] = print):
        cfg = _experiment(protocol, "ch3", file)
        self.protocol, self.folder, self.log = protocol, Path(folder), log
        self.mode: dict[str, str] = {}          # protocol group -> ch3 mode
        for i, g in enumerate(protocol.groups):
            mode = DRILL_MODE.get((g.population, protocol.condition(g.condition).guidance))
            if mode is None or mode in self.mode.values():
                raise ConfigError(f"the chapter 3 study has one group each of {', '.join(DRILL_MODE.values())} "
                                  "(expert/none, resident/lbg, resident/none)", file=file, key=f"groups[{i}]")
            self.mode[g.name] = mode
        size = {self.mode[g.name]: g.subjects for g in protocol.groups}
        self.cfg = dataclasses.replace(cfg, experts=size.get("E-NG", 0), residents_lbg=size.get("R-LbG", 0),
                                       residents_ng=size.get("R-NG", 0), trials=protocol.trials_per_condition,
                                       seed=protocol.seed, max_time_s=protocol.end.time_limit_s,
                                       compare_options=())
        preregister("ch3", self.cfg, protocol, folder)
        self.rank: dict[str, int] = {}          # subject -> its place in its group (the ch3 subject index)
        for s in protocol.subject_ids():
            group = schedule_for(protocol, s).group
            self.rank[s] = sum(1 for other in self.rank if schedule_for(protocol, other).group == group)
        self.world = None
        self.drills: dict[tuple[str, int], object] = {}   # training drills run in this process
        self.lbg = None                                    # the guidance factory, once trained

    def prepare(self) -> None:
        if self.world is None:
            self.world = ch3.world(self.cfg)

    def switch(self, plan: TrialPlan) -> None:
        """Nothing to switch (see SimulatedDrive.switch)."""

    def _drill(self, subject: str, group: str, k: int, guidance=None):
        return ch3.subject_trial(*self.world, self.cfg, self.mode[group], self.rank[subject], k, guidance=guidance)

    def run(self, plan: TrialPlan) -> TrialOutcome:
        k = plan.repetition + (DRILL_PRACTICE_K if plan.phase == "practice" else 0)
        guidance = self._guidance()() if plan.guidance == "lbg" else None
        trial = self._drill(plan.subject, plan.group, k, guidance)
        if plan.phase == "test" and plan.guidance == "none":
            self.drills[(plan.subject, k)] = trial
        record = ch3.trial_metrics(trial)
        return TrialOutcome({c: record[c] for c in COLUMNS["drill"]},
                            "goal_line" if trial.completed else "time_limit")

    def _guidance(self):
        """The R-LbG guidance factory: the trained models of ``models/`` when a training of
        this config finished there, else trained now on the training groups' test drills
        (those of this process; a resumed study draws the others again from their seeds)."""
        from lbg_net.models.modelfile import load_model

        if self.lbg is not None:
            return self.lbg
        models = self.folder / "models"
        mark = models / DRILL_MODELS
        config = json.dumps(dataclasses.asdict(self.cfg), sort_keys=True, default=str)
        if mark.is_file() and json.loads(mark.read_text())["config"] == config:
            self.log(f"using the trained chapter 3 models in {models}")
            saved = json.loads(mark.read_text())
            calibrated, ms_min_pretest = saved["calibrated"], saved.get("pretest")
            expert = load_model(models / "expert_hcrf.npz").model
        else:
            drills = {"expert": [], "resident": []}
            for s in training_subjects(self.protocol):
                group = schedule_for(self.protocol, s).group
                for k in range(self.cfg.trials):
                    drill = self.drills.get((s, k)) or self._drill(s, group, k)
                    drills[ch3.LEVEL[self.mode[group]]].append(drill)
            self.log(f"training the chapter 3 models on {len(drills['expert'])} expert and "
                     f"{len(drills['resident'])} resident drills (once per study)")
            trained, calibrated = ch3.train(self.cfg, drills["expert"], drills["resident"])
            expert = trained.expert_
            ms_min_pretest = None
            if self.cfg.uses_pretest:   # the pretest cohort: its own people and streams, as the study's
                cohort = {mode: ch3.run_group(ch3.LEVEL[mode], mode, self.cfg, self.log) for mode in ch3.PRETEST}
                ms_min_pretest, _ = ch3.pretest_ranges(expert, cohort, self.cfg)
                self.log("pretest MS_min: " + ", ".join(f"{k} {v:.4g}" for k, v in ms_min_pretest.items()))
            models.mkdir(parents=True, exist_ok=True)
            ch3.save_models(models, trained, self.cfg)
            mark.write_text(json.dumps({"config": config, "calibrated": calibrated,   # last: the training is whole
                                        "pretest": ms_min_pretest}))
        self.lbg = ch3.guidance_factory(expert, self.cfg.default_option, self.cfg, calibrated, ms_min_pretest)
        return self.lbg

    def close(self) -> None:
        pass


EXECUTORS = {"drive": SimulatedDrive, "stylus": SimulatedStylus, "drill": SimulatedDrill}


def simulated_executor(protocol: Protocol, file: str, folder: Path, log: Callable[[str], None] = print):
    cls = EXECUTORS.get(protocol.task)
    if cls is None:
        raise ConfigError(f"the simulated executor does not run {protocol.task} trials yet (docs/studies.md)",
                          file=file, key="task")
    return cls(protocol, file, folder, log)
