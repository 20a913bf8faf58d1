"""Simulated stylus operator: tasks, skill differences, perception delay, gesture sequencing,
arm impedance under guidance, gesture labels."""

import numpy as np
import pytest
from lbg_net.sim.operators.stylus import (
    GESTURE_LABELS,
    IDLE,
    STROKE_BOX_M,
    StylusOperator,
    blend_skill,
    make_operator,
    peg_task,
    run_trial,
    square_task,
    stroke_task,
    stylus_preset,
)
from lbg_net.devices.phantom.sim import SimStylusParams

SEEDS = (0, 1)
SMALL = square_task(0.05)


def test_square_task_is_down_right_up_left_of_equal_sides():
    task = square_task(0.10)
    assert task.labels == ("down", "right", "up", "left")
    assert task.closed
    sides = np.linalg.norm(np.diff(task.points, axis=0), axis=1)
    assert np.allclose(sides, 0.10)
    steps = np.diff(task.points, axis=0)
    assert steps[0][1] < 0 and steps[1][0] > 0 and steps[2][1] > 0 and steps[3][0] < 0


@pytest.mark.parametrize("seed", [None, 3, 7, 11])
def test_peg_task_uses_thesis_gestures_of_variable_size_inside_the_workspace(seed):
    task = peg_task(seed)
    assert set(task.labels) <= set(GESTURE_LABELS)
    assert task.labels[0] == "out" and task.labels[-1] == "in"  # lift off, set down
    lengths = np.linalg.norm(np.diff(task.points, axis=0), axis=1)
    assert len(np.unique(np.round(lengths, 4))) >= 3
    p = SimStylusParams()
    assert np.all(task.points >= np.array(p.workspace_lo_m)) and np.all(
        task.points <= np.array(p.workspace_hi_m)
    )
    # each segment moves along its label's axis only
    for step, label in zip(np.diff(task.points, axis=0), task.labels):
        axis = {"right": 0, "left": 0, "up": 1, "down": 1, "in": 2, "out": 2}[label]
        assert np.count_nonzero(np.abs(step) > 1e-12) == 1 and abs(step[axis]) > 0


def test_default_peg_task_is_the_more_complex_one():
    # ch. 2.5.3: "more steps and gestures as well as longer path length" than the square
    peg, square = peg_task(), square_task(0.10)
    assert len(peg.labels) > 2 * len(square.labels)
    assert peg.polyline.length > square.polyline.length


def test_peg_task_seeded():
    assert np.array_equal(peg_task(5).points, peg_task(5).points)
    assert not np.array_equal(peg_task(5).points, peg_task(6).points)


@pytest.mark.parametrize("label", GESTURE_LABELS)
def test_strokes_are_one_gesture_inside_the_box(label):
    rng = np.random.default_rng(3)
    lo, hi = (np.array(b) for b in STROKE_BOX_M)
    for _ in range(20):
        s = stroke_task(label, rng)
        assert s.labels == (label,)
        assert np.all(s.points >= lo - 1e-12) and np.all(s.points <= hi + 1e-12)


def rmse(task, skill, seed, k=0.0):
    op = StylusOperator(task, stylus_preset(skill), seed=seed)
    return run_trial(op, stiffness=k, max_s=6.0).rmse_m()  # the first 6 s are enough


@pytest.mark.parametrize("task", [SMALL, peg_task()], ids=["square", "peg"])
def test_expert_traces_closer_to_the_path_than_novice(task):
    expert = np.mean([rmse(task, "expert", s) for s in SEEDS])
    novice = np.mean([rmse(task, "novice", s) for s in SEEDS])
    assert expert < 0.5 * novice


def test_novice_plans_slower():
    assert (
        make_operator("square", "novice").planned_time_s
        > make_operator("square", "expert").planned_time_s
    )


def test_constant_guidance_reduces_novice_error():
    for s in SEEDS:
        free = rmse(SMALL, "novice", s)
        guided = rmse(SMALL, "novice", s, k=118.0)  # CS-HG gain of ch. 2
        assert guided < 0.8 * free


def test_trials_are_seeded():
    def trial(seed):
        return run_trial(StylusOperator(SMALL, stylus_preset("novice"), seed=seed), max_s=2.0)

    a, b, c = trial(4), trial(4), trial(5)
    assert np.array_equal(a.x, b.x) and not np.array_equal(a.x, c.x)


def test_gesture_labels_segment_the_motion():
    trial = run_trial(make_operator("square", "expert", seed=0))
    assert trial.finished
    assert trial.labels[0] == IDLE and trial.labels[-1] == IDLE
    performed = [
        lb
        for i, lb in enumerate(trial.labels)
        if lb != IDLE and (i == 0 or lb != trial.labels[i - 1])
    ]
    assert [GESTURE_LABELS[i] for i in performed] == ["down", "right", "up", "left"]
    # while a gesture is labelled, the tool mostly moves in its direction
    direction = {"right": (1, 0, 0), "left": (-1, 0, 0), "up": (0, 1, 0), "down": (0, -1, 0)}
    for idx in performed:
        v = trial.v[trial.labels == idx]
        moving = v[np.linalg.norm(v, axis=1) > 0.02]
        cos = (
            moving
            @ np.array(direction[GESTURE_LABELS[idx]], float)
            / np.linalg.norm(moving, axis=1)
        )
        assert np.mean(cos > 0.9) > 0.9


def drive(op, tool, until_s, dt=1e-3):
    """Call the operator at the servo rate with the tool where ``tool(op, t)`` puts it."""
    for k in range(int(until_s / dt)):
        t = k * dt
        op.hand_force(t, tool(op, t), np.zeros(3))


def test_a_perfect_tool_finishes_on_schedule_whichever_sequencing():
    # the pace is the plan's: a tool that is exactly where the operator intends it
    # arrives at every corner on time, so arrival sequencing costs nothing
    for rule in ("on_arrival", "on_schedule"):
        op = StylusOperator(square_task(0.05), stylus_preset("expert", next_gesture=rule), seed=2)
        drive(op, lambda o, t: o.intent, op.planned_time_s + 1.0)
        assert op.finished
        assert op.finish_time_s == pytest.approx(op.planned_time_s, abs=2e-3)


def test_on_arrival_waits_for_the_tool_and_on_schedule_does_not():
    stuck = lambda o, t: o.task.points[0]  # a tool that never leaves the start
    waits = StylusOperator(square_task(0.05), stylus_preset("expert"), seed=2)
    drive(waits, stuck, waits.planned_time_s + 2.0)
    assert not waits.finished
    assert GESTURE_LABELS[waits.gesture_at(waits.planned_time_s)] == "down"  # still the first
    ticks = StylusOperator(
        square_task(0.05), stylus_preset("expert", next_gesture="on_schedule"), seed=2
    )
    drive(ticks, stuck, ticks.planned_time_s + 0.5)
    assert ticks.finished


def test_the_operator_reacts_to_what_it_saw_a_reaction_delay_ago():
    skill = stylus_preset("novice", wander_m=0.0, tremor_n=0.0)
    op = StylusOperator(square_task(0.05), skill, seed=0, start_delay_s=5.0)  # resting
    p0 = op.task.points[0]
    jump_at = 0.5
    seen_at = None
    for k in range(1500):
        t = k * 1e-3
        x = p0 + (np.array([0.0, 0.0, 0.004]) if t >= jump_at else 0.0)
        op.hand_force(t, x, np.zeros(3))
        if seen_at is None and np.any(op.correction != 0.0):
            seen_at = t
    assert seen_at == pytest.approx(jump_at + skill.reaction_delay_s, abs=2e-3)
    assert op.correction[2] < 0  # it pushes the tool back towards where it should be


def test_the_arm_yields_to_guidance_by_its_compliance():
    # at rest, hand at h, guidance K towards x_d: x = (K_a h + K x_d) / (K_a + K)
    from lbg_net.bus.messages import StylusImpedanceCommand
    from lbg_net.sim.world.stylus import RenderedStylus

    for ka in (60.0, 300.0):
        dev = RenderedStylus()
        dev.reset(np.zeros(3))
        line = (-0.05, 0.0, 0.0, 0.05, 0.0, 0.0)
        cmd = StylusImpedanceCommand(
            seq=0, stamp_s=0.0, stiffness=118.0, damping=0.0, force_limit=3.3,
            valid_until_s=np.inf, path_m=line,
        )
        dev.set_command(cmd, 0.0)
        h = np.array([0.0, 0.006, 0.0])
        for k in range(4000):
            x, v, _ = dev.servo(k * 1e-3)
            dev.apply_human(ka * (h - x))
            dev.step(1e-3)
        assert dev.x[1] == pytest.approx(ka * h[1] / (ka + 118.0), abs=2e-5)


def test_blend_interpolates_between_the_presets():
    nov, exp = stylus_preset("novice"), stylus_preset("expert")
    mid = blend_skill(0.5, "s")
    assert mid.arm_stiffness == pytest.approx(0.5 * (nov.arm_stiffness + exp.arm_stiffness))
    assert mid.reaction_delay_s == pytest.approx(0.5 * (nov.reaction_delay_s + exp.reaction_delay_s))
    assert blend_skill(0.49, "s").profile == "linear" and mid.profile == "min_jerk"
    with pytest.raises(ValueError, match="skill fraction"):
        blend_skill(1.5, "s")


def test_bad_skill_values_are_named():
    with pytest.raises(ValueError, match="reaction_delay_s"):
        stylus_preset("expert", reaction_delay_s=float("nan"))
    with pytest.raises(ValueError, match="next_gesture"):
        stylus_preset("expert", next_gesture="whenever")
    with pytest.raises(ValueError, match="unknown skill"):
        stylus_preset("master")


def test_lapping_operator_traces_an_open_task_back_and_forth():
    task = peg_task()
    op = StylusOperator(task, stylus_preset("expert"), seed=0, laps=0)
    lap = op.planned_time_s - op.start_delay_s
    trial = run_trial(op, max_s=op.start_delay_s + 2.6 * lap)
    assert not trial.finished  # forever
    starts = [i for i in range(1, len(trial.labels)) if trial.labels[i] != trial.labels[i - 1]]
    performed = [GESTURE_LABELS[trial.labels[i]] for i in starts if trial.labels[i] != IDLE]
    n = len(task.labels)
    assert performed[:n] == list(task.labels)
    assert performed[n : 2 * n] == list(task.reversed().labels)  # the way back
    assert performed[2 * n] == "out"  # and again
    back_home = trial.x[starts[2 * n]]
    assert np.linalg.norm(back_home - task.points[0]) < op.skill.arrival_tolerance_m + 2e-3


def test_later_laps_do_not_depend_on_the_servo_rate():
    """The same seed is the same subject whatever the loop rate: laps planned during the
    run draw from their own stream, not from the one the per-cycle drift/tremor use."""
    plans = []
    for dt in (0.001, 0.002):
        op = StylusOperator(SMALL, stylus_preset("expert"), seed=4, laps=0)
        run_trial(op, dt=dt, max_s=2.5 * op.planned_time_s)
        plans.append(op.lap_plans)
    assert len(plans[0]) >= 2 and len(plans[1]) >= 2
    n = min(len(plans[0]), len(plans[1]))
    assert plans[0][:n] == plans[1][:n]


def test_observations_are_ch2_features_at_50_hz():
    trial = run_trial(make_operator("square", "expert", seed=0))
    obs, labels = trial.observations(50.0)
    assert obs.shape[1] == 9 and obs.shape[0] == labels.shape[0]
    assert abs(obs.shape[0] - len(trial.t) / 20) <= 1
    assert np.allclose(obs[:, :3], trial.x[::20]) and np.allclose(obs[:, 3:6], trial.v[::20])
