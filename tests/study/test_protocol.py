"""Study protocols: loading (errors naming file and key), counterbalancing, schedules, the
results store (torn rows, journal, aborted trials) and sessions (refusal, resume, abort)."""

from __future__ import annotations

import itertools
from collections import Counter
from pathlib import Path

import pytest
import yaml

from lbg_net.errors import ConfigError
from lbg_net.study.protocol.counterbalance import assign_orders, balanced_latin_square, orders_for
from lbg_net.study.protocol.schedule import run_order, schedule_for, training_subjects
from lbg_net.study.protocol.schema import load_protocol
from lbg_net.study.protocol.session import LinePrompter, SessionStopped, TrialAborted, run_session
from lbg_net.study.protocol.simulated import TrialOutcome
from lbg_net.study.protocol.store import JOURNAL, TRIALS, ResultsStore

ROOT = Path(__file__).resolve().parents[2]
STUDIES = ROOT / "configs" / "studies"
BASE = {
    "task": "drive", "design": "within", "subjects": 6, "seed": 0,
    "conditions": [{"name": "NG", "guidance": "none"}, {"name": "SG", "guidance": "sg_vic"},
                   {"name": "MG", "guidance": "mg_vic"}],
    "trials_per_condition": 2, "practice": {"trials": 1, "condition": "NG"},
    "rest": {"between_conditions": True, "seconds": 5},
    "analysis": {"metrics": ["collisions", "time_s"]},
}


def write(tmp_path: Path, data: dict, name: str = "p.yaml") -> Path:
    path = tmp_path / name
    path.write_text(yaml.safe_dump(data))
    return path


def with_(**changes) -> dict:
    return {**BASE, **changes}


# --------------------------------------------------------------------------- counterbalancing


@pytest.mark.parametrize("n", [2, 3, 4, 5, 6])
def test_balanced_latin_square_balances_positions_and_carry_over(n):
    rows = balanced_latin_square(n)
    assert len(rows) == (n if n % 2 == 0 else 2 * n)
    assert all(sorted(r) == list(range(n)) for r in rows)
    for pos in range(n):  # every condition equally often at every position
        assert len(set(Counter(r[pos] for r in rows).values())) == 1
    pairs = Counter((a, b) for r in rows for a, b in zip(r, r[1:]))
    assert set(pairs) == {(a, b) for a in range(n) for b in range(n) if a != b}
    assert len(set(pairs.values())) == 1  # each ordered pair equally often (once, or twice when doubled)


def test_single_odd_square_is_refused_and_permutations_are_all_orders():
    with pytest.raises(ValueError, match="odd"):
        balanced_latin_square(3, double_odd=False)
    assert set(orders_for("full_permutation", "ABC")) == set(itertools.permutations("ABC"))
    assert orders_for("fixed", "ABC") == [("A", "B", "C")]


def test_orders_are_assigned_block_by_block_and_seeded():
    a = assign_orders(6, 20, seed=0)
    assert a == assign_orders(6, 20, seed=0)
    assert a != assign_orders(6, 20, seed=1)
    for block in range(3):  # each complete block of 6 subjects takes all 6 orders
        assert sorted(a[6 * block: 6 * block + 6]) == list(range(6))


# --------------------------------------------------------------------------- loading errors


@pytest.mark.parametrize("changes, key, words", [
    ({"practice": {"trials": 1, "condition": "XX"}}, "practice.condition", "unknown condition 'XX'"),
    ({"conditions": [{"name": "NG", "guidance": "none"}, {"name": "Q", "guidance": "warp"}]},
     "conditions[1].guidance", "unknown guidance mode 'warp'"),
    ({"counterbalancing": {"method": "balanced_latin_square", "double_odd": False}},
     "counterbalancing.double_odd", "odd"),
    ({"counterbalancing": {"method": "full_permutation"}, "subjects": 5, "practice": {"trials": 0},
      "conditions": [{"name": n, "guidance": "none"} for n in "ABCD"]},
     "counterbalancing.method", "24 orders, more than the 5 subjects"),
    ({"analysis": {"metrics": ["speed_of_light"]}}, "analysis.metrics[0]", "unknown metric"),
    ({"trails_per_condition": 1}, "trails_per_condition", "unknown key"),
    ({"design": "between", "groups": [{"name": "G", "condition": "NOPE", "subjects": 6}],
      "analysis": {"metrics": ["time_s"], "design": "between"}}, "groups[0].condition", "unknown condition"),
    ({"subjects": 1}, "subjects", "needs >= 2 subjects"),
    ({"live": {"setup": "s.yaml", "models": "study"}}, "live.models", "needs 'simulation.experiment'"),
    # (an optional section's builder error names the section)
    ({"live": {"setup": "s.yaml", "models": "trained"}}, "live", "must be one of ['setup', 'study'], got 'trained'"),
])
def test_bad_protocols_name_file_and_key(tmp_path, changes, key, words):
    path = write(tmp_path, with_(**changes))
    with pytest.raises(ConfigError) as err:
        load_protocol(path)
    assert err.value.file == str(path)
    assert err.value.key == key
    assert words in str(err.value)


def test_bad_yaml_names_the_file(tmp_path):
    path = tmp_path / "bad.yaml"
    path.write_text("task: drive\nconditions: [\n")
    with pytest.raises(ConfigError, match="bad.yaml"):
        load_protocol(path)


@pytest.mark.parametrize("name", ["ch2.yaml", "ch3.yaml", "ch4.yaml", "ch4_small.yaml"])
def test_the_thesis_protocols_load_with_the_thesis_designs(name):
    p = load_protocol(STUDIES / name)
    expected = {"ch2.yaml": (18, "within", 4), "ch3.yaml": (19, "between", 3), "ch4.yaml": (20, "within", 3),
                "ch4_small.yaml": (20, "within", 3)}[name]
    assert (p.subjects, p.design, len(p.conditions)) == expected
    for subject in p.subject_ids():
        s = schedule_for(p, subject)
        tests = [t for t in s.trials if t.phase == "test"]
        assert len(tests) == len(s.order) * p.trials_per_condition * max(1, len(p.tasks))


@pytest.mark.parametrize("training, key, words", [
    (None, "training", "R-LbG run guidance trained on other groups' trials"),
    ({"from_groups": ["E-NG", "R-NG"], "before": ["NOPE"]}, "training.before[0]", "unknown group 'NOPE'"),
    ({"from_groups": [], "before": ["R-LbG"]}, "training.from_groups", "name at least one group"),
    ({"from_groups": ["E-NG", "R-LbG"], "before": ["R-LbG"]}, "training.before", "cannot train the models and wait"),
    ({"from_groups": ["E-NG"], "before": ["R-NG"]}, "training.before", "'R-LbG' runs trained guidance"),
    ({"from_groups": ["R-LbG"], "before": ["R-LbG"]}, "training.before", "cannot train"),
])
def test_a_trained_guidance_group_needs_its_training_groups_named(tmp_path, training, key, words):
    data = yaml.safe_load((STUDIES / "ch3.yaml").read_text())
    data["simulation"]["experiment"] = str(STUDIES / data["simulation"]["experiment"])
    if training is None:
        del data["training"]
    else:
        data["training"] = training
    path = write(tmp_path, data)
    with pytest.raises(ConfigError) as err:
        load_protocol(path)
    assert (err.value.file, err.value.key) == (str(path), key) and words in str(err.value)


def test_the_training_groups_run_first():
    p = load_protocol(STUDIES / "ch3.yaml")
    groups = {s: schedule_for(p, s).group for s in p.subject_ids()}
    order = run_order(p, list(p.subject_ids()))
    assert sorted(order) == list(p.subject_ids())
    assert [groups[s] for s in order[:12]].count("R-LbG") == 0 and {groups[s] for s in order[12:]} == {"R-LbG"}
    assert training_subjects(p) == tuple(s for s in p.subject_ids() if groups[s] in ("E-NG", "R-NG"))
    assert run_order(load_protocol(STUDIES / "ch4.yaml"), ["S02", "S01"]) == ["S02", "S01"]   # no training


# --------------------------------------------------------------------------- schedules


def test_schedule_practice_first_then_order_blocks_with_rests(tmp_path):
    p = load_protocol(write(tmp_path, BASE))
    orders = Counter()
    for subject in p.subject_ids():
        s = schedule_for(p, subject)
        orders[s.order] += 1
        assert [t.phase for t in s.trials] == ["practice"] + ["test"] * 6
        assert s.trials[0].condition == "NG"
        tests = s.trials[1:]
        assert [t.condition for t in tests] == [c for c in s.order for _ in range(2)]
        assert [t.repetition for t in tests] == [0, 1] * 3
        # a rest before each condition's first trial (the first after the practice too), none inside
        assert [t.rest_before_s for t in tests] == [5.0, 0.0] * 3
        assert [t.index for t in s.trials] == list(range(7))
    assert len(orders) == 6 and set(orders.values()) == {1}  # 6 subjects, the 6 double-square orders


def test_between_groups_take_their_population_blocks(tmp_path):
    p = load_protocol(STUDIES / "ch3.yaml")
    groups = [schedule_for(p, s).group for s in p.subject_ids()]
    assert groups[:5] == ["E-NG"] * 5
    assert Counter(groups[5:]) == {"R-LbG": 7, "R-NG": 7}


# --------------------------------------------------------------------------- the store


def store_for(tmp_path: Path, data: dict = BASE) -> tuple:
    path = write(tmp_path, data)
    p = load_protocol(path)
    return p, path, ResultsStore(tmp_path / "out", p.name, path, ("collisions", "time_s"))


def test_store_cuts_a_torn_row_and_journal_marks_the_trial_aborted(tmp_path):
    p, path, store = store_for(tmp_path)
    plans = schedule_for(p, "S01").trials
    store.begin(plans[0], "simulated")
    store.append(store.plan_row(plans[0], "finished", "goal_line", "simulated", 7, {"collisions": 1, "time_s": 2.5}))
    store.begin(plans[1], "simulated")
    with (store.folder / TRIALS).open("a") as fh:  # a crash in the middle of writing row 2
        fh.write("S01,SG,test,1,,0,order")
    reopened = ResultsStore(tmp_path / "out", p.name, path, ("collisions", "time_s"))
    assert reopened.torn_bytes == len("S01,SG,test,1,,0,order")
    assert [r["index"] for r in reopened.rows()] == ["0"]
    lost = reopened.recover(plans)
    assert [x.index for x in lost] == [1]
    rows = reopened.rows("S01")
    assert [(r["index"], r["status"], r["end_reason"]) for r in rows] == \
        [("0", "finished", "goal_line"), ("1", "aborted", "interrupted")]
    assert reopened.finished_indices("S01") == {0}
    assert reopened.recover(plans) == []  # marked once


def test_store_refuses_a_changed_protocol(tmp_path):
    p, path, store = store_for(tmp_path)
    path.write_text(yaml.safe_dump(with_(seed=1)))
    with pytest.raises(ConfigError, match="another version of the protocol"):
        ResultsStore(tmp_path / "out", p.name, path, ("collisions", "time_s"))


# --------------------------------------------------------------------------- sessions


class ScriptedExecutor:
    """Runs nothing: returns a metric from the plan, or aborts the trial indices it is told to."""

    name = "scripted"

    def __init__(self, abort_once=(), crash_at=None):
        self.abort_once, self.crash_at, self.ran, self.prepared = set(abort_once), crash_at, [], 0

    def prepare(self):
        self.prepared += 1

    def switch(self, plan):
        pass

    def run(self, plan):
        if plan.index == self.crash_at:
            raise RuntimeError("power cut")
        if plan.index in self.abort_once:
            self.abort_once.discard(plan.index)
            raise TrialAborted("e-stop")
        self.ran.append(plan.index)
        return TrialOutcome({"collisions": plan.index, "time_s": 1.0 + plan.repetition}, "goal_line", plan.index)


def test_session_stores_aborted_trials_and_runs_them_again(tmp_path):
    p, _, store = store_for(tmp_path)
    ex = ScriptedExecutor(abort_once={3})
    result = run_session(p, "S02", ex, store, LinePrompter(lambda _m: None))
    assert (result.ran, result.aborted, result.left) == (7, 1, 0)
    rows = store.rows("S02")
    assert [(r["index"], r["status"]) for r in rows] == [("0", "finished"), ("1", "finished"), ("2", "finished"),
                                                         ("3", "aborted"), ("3", "finished"), ("4", "finished"),
                                                         ("5", "finished"), ("6", "finished")]
    assert rows[3]["end_reason"] == "e-stop" and rows[3]["collisions"] == ""


def test_a_finished_subject_is_refused_and_resume_has_nothing_left(tmp_path):
    p, _, store = store_for(tmp_path)
    run_session(p, "S01", ScriptedExecutor(), store, LinePrompter(lambda _m: None))
    with pytest.raises(ConfigError, match="subject S01 is finished") as err:
        run_session(p, "S01", ScriptedExecutor(), store, LinePrompter(lambda _m: None))
    assert err.value.key == "--subject"
    again = ScriptedExecutor()
    assert run_session(p, "S01", again, store, resume=True).left == 0
    assert again.ran == [] and again.prepared == 0


def test_a_crash_marks_the_trial_aborted_and_resume_continues_after_the_last_finished(tmp_path):
    p, _, store = store_for(tmp_path)
    with pytest.raises(RuntimeError):
        run_session(p, "S03", ScriptedExecutor(crash_at=4), store, LinePrompter(lambda _m: None))
    assert store.finished_indices("S03") == {0, 1, 2, 3}
    assert store.rows("S03")[-1]["end_reason"] == "interrupted (RuntimeError)"
    with pytest.raises(ConfigError, match="has 4 finished trial"):
        run_session(p, "S03", ScriptedExecutor(), store, LinePrompter(lambda _m: None))
    ex = ScriptedExecutor()
    run_session(p, "S03", ex, store, LinePrompter(lambda _m: None), resume=True)
    assert ex.ran == [4, 5, 6]
    assert store.finished_indices("S03") == set(range(7))


def test_a_stopped_session_after_an_abort_says_how_to_resume(tmp_path):
    p, _, store = store_for(tmp_path)

    class Stop(LinePrompter):
        def aborted(self, plan, reason):
            return False

    with pytest.raises(SessionStopped, match="--resume continues at trial 3"):
        run_session(p, "S04", ScriptedExecutor(abort_once={2}), store, Stop(lambda _m: None))
    assert [r["status"] for r in store.rows("S04")] == ["finished", "finished", "aborted"]
    assert (store.folder / JOURNAL).read_text().count('"S04"') == 3


def test_a_refused_condition_aborts_the_trial_and_a_started_subject_needs_resume(tmp_path):
    p, _, store = store_for(tmp_path)

    class RefusesOnce(ScriptedExecutor):
        refused = False

        def switch(self, plan):
            if plan.index == 1 and not self.refused:
                self.refused = True
                raise TrialAborted("condition SG not applied: mode refused")

    run_session(p, "S05", RefusesOnce(), store, LinePrompter(lambda _m: None))
    rows = store.rows("S05")
    assert (rows[1]["index"], rows[1]["status"], rows[1]["end_reason"]) == \
        ("1", "aborted", "condition SG not applied: mode refused")
    assert store.finished_indices("S05") == set(range(7))
    # killed during its very first trial: a journalled start and no row yet
    store.begin(schedule_for(p, "S06").trials[0], "scripted")
    with pytest.raises(ConfigError, match="S06 has 0 finished"):
        run_session(p, "S06", ScriptedExecutor(), store, LinePrompter(lambda _m: None))
    run_session(p, "S06", ScriptedExecutor(), store, LinePrompter(lambda _m: None), resume=True)
    assert [r["status"] for r in store.rows("S06")][:2] == ["aborted", "finished"]


class AlwaysAborts(ScriptedExecutor):
    attempts = 0

    def run(self, plan):
        if plan.index == 2 and self.attempts < 10:   # (10: the test ends if nothing stops it)
            self.attempts += 1
            raise TrialAborted(f"e-stop engaged (attempt {self.attempts})")
        return super().run(plan)


def test_a_trial_that_keeps_aborting_stops_the_session_after_max_attempts(tmp_path):
    """LinePrompter (and a terminal prompter without a terminal) always answers "again":
    the protocol's max_attempts_per_trial bounds it, naming subject, trial and last reason."""
    p, _, store = store_for(tmp_path)
    assert p.max_attempts_per_trial == 3
    ex = AlwaysAborts()
    with pytest.raises(SessionStopped, match=r"S05 stopped: trial 3 \(S05 trial 3 .*aborted 3 times "
                                             r"\(max_attempts_per_trial\), last: e-stop engaged \(attempt 3\)"):
        run_session(p, "S05", ex, store, LinePrompter(lambda _m: None))
    assert ex.attempts == 3
    assert [(r["index"], r["status"]) for r in store.rows("S05")] == \
        [("0", "finished"), ("1", "finished")] + [("2", "aborted")] * 3
    # --resume offers the trial again (which now runs)
    again = ScriptedExecutor()
    run_session(p, "S05", again, store, LinePrompter(lambda _m: None), resume=True)
    assert again.ran == [2, 3, 4, 5, 6]


def test_max_attempts_per_trial_is_checked(tmp_path):
    path = tmp_path / "p.yaml"
    path.write_text(yaml.safe_dump(with_(max_attempts_per_trial=0)))
    with pytest.raises(ConfigError, match="max_attempts_per_trial: must be >= 1"):
        load_protocol(path)
    path.write_text(yaml.safe_dump(with_(max_attempts_per_trial=1)))
    assert load_protocol(path).max_attempts_per_trial == 1
