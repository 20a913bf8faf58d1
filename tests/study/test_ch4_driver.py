"""The simulated driver models a person: it plans from what it sees, reacts after its
delay, moves through a neuromuscular lag, and its arm is a spring-damper that
yields to (compliance > 0) or resists (< 0) felt torques; it reads nothing of the
guidance."""

from __future__ import annotations

import ast
import dataclasses
from pathlib import Path

import numpy as np
import pytest

import lbg_net.sim.operators.driver as driver_module
from lbg_net.control.teleop import TeleopMapping
from lbg_net.sim.operators.driver import PRESETS, DriverOperator, DriverParams, preset, subject, widest_gap
from lbg_net.sim.world.obstacles import World, WorldSpec
from lbg_net.sim.world.tracks import TrackConfig, generate_track
from lbg_net.sim.world.wheel_pedal import SimWheelPedalParams, WheelPedalPlant

QUIET = dict(motor_noise=0.0, motor_floor_rad=0.0, tremor_nm=0.0, plan_noise_m=0.0)
CORRIDOR = WorldSpec(goal_x_m=50.0, segments=((-1.0, 1.2, 60.0, 1.2), (-1.0, -1.2, 60.0, -1.2)))


def hold(params: DriverParams, torque_nm: float, seconds: float = 4.0, step_at: float | None = None):
    """The operator sits still at the start of a straight corridor (intent: wheel straight)
    while a constant external torque acts on the wheel; returns (times, wheel angles) at 50 Hz."""
    plant, op = WheelPedalPlant(), DriverOperator(params, World(CORRIDOR), TeleopMapping())
    ts, angles = [], []
    for i in range(int(seconds * 500)):
        t = i / 500
        if i % 10 == 0:
            op.observe(t, 0.0, 0.0, 0.0)
            op.plan(t)
            ts.append(t)
            angles.append(plant.steer)
        plant.write_torque(torque_nm if step_at is None or t >= step_at else 0.0, 0.0)
        s = plant.reading()
        plant.apply_human(*op.limb_torques(*s))
        plant.step(1 / 500)
    return np.array(ts), np.array(angles)


def test_the_arm_is_a_spring_damper_a_compliant_arm_yields_more():
    base = preset("expert", **QUIET)
    tau = 0.3
    held = {c: hold(dataclasses.replace(base, compliance=c), tau)[1][-1] for c in (-0.5, 0.0, 0.5)}
    assert held[-0.5] < held[0.0] < held[0.5]
    spring = SimWheelPedalParams().steer_spring
    # without compliance: the static deflection of a spring K_arm against the wheel's own spring
    assert held[0.0] == pytest.approx(tau / (base.hand_stiffness + spring), rel=0.03)
    # yielding by c adds c·τ/K_arm to the aim: deflection (1 + c)·τ/(K_arm + K_wheel)
    assert held[0.5] == pytest.approx(1.5 * tau / (base.hand_stiffness + spring), rel=0.05)
    stiff = hold(dataclasses.replace(base, hand_stiffness=3 * base.hand_stiffness), tau)[1][-1]
    assert stiff < held[0.0] / 2  # a co-contracted arm gives way less


def react(params: DriverParams, seconds: float = 2.0):
    """The robot is seen 0.5 m left of the corridor's line from 0.2 s on: (time the intent
    turns right, times, wheel angles), the wheel moved by the operator's hand."""
    plant, op = WheelPedalPlant(), DriverOperator(params, World(CORRIDOR), TeleopMapping())
    first, ts, angles = None, [], []
    for i in range(int(seconds * 500)):
        t = i / 500
        if i % 10 == 0:
            op.observe(t, 0.0, 0.0 if t < 0.2 else 0.5, 0.0)
            op.plan(t)
            if first is None and op.intent[0] < -0.05:
                first = t
            ts.append(t)
            angles.append(plant.steer)
        plant.apply_human(*op.limb_torques(*plant.reading()))
        plant.step(1 / 500)
    return first, np.array(ts), np.array(angles)


def test_delay_postpones_the_reaction_and_bandwidth_slows_the_limb():
    for delay in (0.1, 0.4):
        first, _, _ = react(preset("expert", **QUIET, reaction_delay_s=delay))
        assert first == pytest.approx(0.2 + delay, abs=0.03)

    def rise_time(params):
        first, t, a = react(params)
        after = t >= first
        return t[after][np.argmax(a[after] <= 0.63 * a[-1])] - first

    fast, slow = preset("expert", **QUIET), preset("expert", **QUIET, bandwidth_hz=0.5)
    assert rise_time(slow) > rise_time(fast) + 0.15


def test_the_plan_passes_each_cone_through_its_widest_gap_and_speed_follows_the_plan():
    spec = generate_track(TrackConfig(), 4)
    world = World(spec)
    op = DriverOperator(preset("expert", **QUIET), world, TeleopMapping())
    path = op.make_plan(0.0, 0.0)
    for x, y, r in spec.circles:
        gap_y = widest_gap(world, x, y, r)
        assert np.sign(gap_y) == -np.sign(y)  # the far side of the cone from the centre line
        on_path = path[np.argmin(abs(path[:, 0] - x))]
        assert world.clearance(on_path) > spec.robot_radius_m  # the smoothed plan clears the cone
    # on a straight it drives its cruise speed; where its plan bends it slows for the lateral acceleration
    straight = DriverOperator(preset("expert", **QUIET), World(CORRIDOR), TeleopMapping())
    straight.observe(0.0, 0.0, 0.0, 0.0)
    straight.plan(1.0)
    assert straight.intent[1] == pytest.approx(TeleopMapping().pedal_for(preset("expert").cruise_m_s))
    x, y, _ = spec.circles[1]
    k = int(np.argmin(abs(path[:, 0] - x)))  # passing the second cone, heading along the plan
    op.observe(0.0, *path[k], float(np.arctan2(*(path[k + 1] - path[k])[::-1])))
    op.plan(1.0)
    assert op.intent[1] < straight.intent[1]


def test_planning_noise_moves_the_chosen_gaps_and_seeds_repeat():
    world = World(generate_track(TrackConfig(), 4))

    def plan(seed, noise):
        return DriverOperator(preset("novice", seed, plan_noise_m=noise), world, TeleopMapping()).make_plan(0, 0)

    assert np.array_equal(plan(1, 0.1), plan(1, 0.1))
    assert not np.array_equal(plan(1, 0.1), plan(2, 0.1))
    assert np.array_equal(plan(1, 0.0), plan(2, 0.0))


def test_novice_and_expert_differ_only_in_documented_parameters():
    differing = {f.name for f in dataclasses.fields(DriverParams)
                 if getattr(PRESETS["expert"], f.name) != getattr(PRESETS["novice"], f.name)}
    assert differing >= {"reaction_delay_s", "lookahead_m", "plan_noise_m", "bandwidth_hz", "motor_noise",
                         "hand_stiffness"}
    doc = Path(__file__).resolve().parents[2] / "docs" / "chapter4.md"
    text = doc.read_text()
    for name in differing - {"skill"}:
        assert f"`{name}`" in text, f"docs/chapter4.md does not document {name}"
    a, b = subject("novice", 5, 0.15, 0.3), subject("novice", 6, 0.15, 0.3)
    assert a != b and subject("novice", 5, 0.15, 0.3) == a and -0.9 <= a.compliance <= 0.9


def test_bad_driver_parameters_are_refused():
    with pytest.raises(ValueError, match="compliance"):
        DriverParams(compliance=1.5)
    with pytest.raises(ValueError, match="bandwidth_hz"):
        DriverParams(bandwidth_hz=0.0)
    with pytest.raises(ValueError, match="reaction_delay_s"):
        DriverParams(reaction_delay_s=float("nan"))


def test_the_driver_reads_nothing_of_the_guidance():
    """What the simulated person can know: its own module imports no guidance, inference,
    study, trial or bus-message code, and its inputs are the robot pose and the wheel state."""
    tree = ast.parse(Path(driver_module.__file__).read_text())
    imported = {n.module for n in ast.walk(tree) if isinstance(n, ast.ImportFrom)} | \
               {a.name for n in ast.walk(tree) if isinstance(n, ast.Import) for a in n.names}
    forbidden = ("lbg_net.guidance", "lbg_net.study", "lbg_net.trials", "lbg_net.training", "lbg_net.bus")
    assert not [m for m in imported if m and m.startswith(forbidden)]
    assert set(DriverOperator.observe.__code__.co_varnames[:5]) == {"self", "t", "x", "y", "heading"}
    assert DriverOperator.limb_torques.__code__.co_varnames[:5] == ("self", "steer", "steer_rate", "pedal",
                                                                    "pedal_rate")
