"""Simulated stylus operator: tasks, skill differences, guidance effect, gesture labels."""

import numpy as np
import pytest
from lbg_net.sim.operators.stylus import (
    GESTURE_LABELS,
    IDLE,
    StylusOperator,
    make_operator,
    peg_task,
    run_trial,
    square_task,
    stylus_preset,
)
from lbg_net.devices.phantom.sim import SimStylusParams

SEEDS = (0, 1, 2)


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
    assert np.all(task.points >= np.array(p.workspace_lo_m)) and np.all(task.points <= np.array(p.workspace_hi_m))
    # each segment moves along its label's axis only
    for step, label in zip(np.diff(task.points, axis=0), task.labels):
        axis = {"right": 0, "left": 0, "up": 1, "down": 1, "in": 2, "out": 2}[label]
        assert np.count_nonzero(np.abs(step) > 1e-12) == 1 and abs(step[axis]) > 0


def test_peg_task_seeded():
    assert np.array_equal(peg_task(5).points, peg_task(5).points)
    assert not np.array_equal(peg_task(5).points, peg_task(6).points)


def rmse(task, skill, seed, k=0.0):
    return run_trial(make_operator(task, skill, seed=seed), stiffness=k).rmse_m()


@pytest.mark.parametrize("task", ["square", "peg"])
def test_expert_traces_closer_to_the_path_than_novice(task):
    expert = np.mean([rmse(task, "expert", s) for s in SEEDS])
    novice = np.mean([rmse(task, "novice", s) for s in SEEDS])
    assert expert < 0.5 * novice


def test_novice_is_slower():
    assert make_operator("square", "novice").end_time_s > make_operator("square", "expert").end_time_s


def test_constant_guidance_reduces_novice_error():
    for s in SEEDS:
        free = rmse("square", "novice", s)
        guided = rmse("square", "novice", s, k=118.0)  # CS-HG gain of ch. 2
        assert guided < 0.8 * free


def test_trials_are_seeded():
    a = run_trial(make_operator("square", "novice", seed=4))
    b = run_trial(make_operator("square", "novice", seed=4))
    c = run_trial(make_operator("square", "novice", seed=5))
    assert np.array_equal(a.x, b.x) and not np.array_equal(a.x, c.x)


def test_gesture_labels_segment_the_motion():
    trial = run_trial(make_operator("square", "expert", seed=0))
    assert trial.labels[0] == IDLE and trial.labels[-1] == IDLE
    performed = [lb for i, lb in enumerate(trial.labels) if lb != IDLE and (i == 0 or lb != trial.labels[i - 1])]
    assert [GESTURE_LABELS[i] for i in performed] == ["down", "right", "up", "left"]
    # while a gesture is labelled, the tool mostly moves in its direction
    direction = {"right": (1, 0, 0), "left": (-1, 0, 0), "up": (0, 1, 0), "down": (0, -1, 0)}
    for idx in performed:
        v = trial.v[trial.labels == idx]
        moving = v[np.linalg.norm(v, axis=1) > 0.02]
        cos = moving @ np.array(direction[GESTURE_LABELS[idx]], float) / np.linalg.norm(moving, axis=1)
        assert np.mean(cos > 0.9) > 0.9


def test_lapping_operator_traces_an_open_task_back_and_forth():
    op = StylusOperator(peg_task(), stylus_preset("expert"), seed=0, laps=0)
    n = len(peg_task().labels)
    t_lap = op._moves[-1].t_end
    assert GESTURE_LABELS[op.gesture_at(op.start_delay_s + 0.01)] == "out"
    assert GESTURE_LABELS[op.gesture_at(t_lap + 0.01)] == "out"  # the way back starts by lifting again
    op.gesture_at(3 * t_lap)  # plans the next laps
    back_end = op._moves[2 * n - 1]
    assert GESTURE_LABELS[back_end.label] == "in"
    assert np.allclose(op.reference(back_end.t1), peg_task().points[0])  # back where it started
    assert op.gesture_at(1e4) != IDLE  # still going


def test_later_laps_do_not_depend_on_the_servo_rate():
    """The same seed is the same subject whatever the loop rate: laps planned during the
    run draw from their own stream, not from the one the per-cycle wander/tremor use."""
    plans = []
    for dt in (0.001, 0.002):
        op = StylusOperator(peg_task(), stylus_preset("novice"), seed=4, laps=0)
        x, v = np.zeros(3), np.zeros(3)
        t_lap = op._moves[-1].t_end
        for k in range(int(1.2 * t_lap / dt)):
            op.hand_force(100.0 + k * dt, x, v)  # crosses into lap 2, which is planned then
        plans.append([(m.t0, m.t_end) for m in op._moves])
    assert len(plans[0]) == len(plans[1]) > len(peg_task().labels)
    assert plans[0] == plans[1]


def test_observations_are_ch2_features_at_50_hz():
    trial = run_trial(make_operator("square", "expert", seed=0))
    obs, labels = trial.observations(50.0)
    assert obs.shape[1] == 9 and obs.shape[0] == labels.shape[0]
    assert abs(obs.shape[0] - len(trial.t) / 20) <= 1
    assert np.allclose(obs[:, :3], trial.x[::20]) and np.allclose(obs[:, 3:6], trial.v[::20])
