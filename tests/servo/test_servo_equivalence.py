"""The compiled renderers and plant steps against the Python reference, sample by
sample to 1e-12, on random command/state streams that go through fades and clamps."""

from __future__ import annotations

import numpy as np
import pytest

from lbg_net.bus.messages import ImpedanceCommand, StylusImpedanceCommand
from lbg_net.control.limits import PHANTOM_OMNI, AxisLimits
from lbg_net.control.render import ImpedanceRenderer
from lbg_net.control.servo.renderers import CompiledAxisRenderer, CompiledStylusRenderer
from lbg_net.control.stylus_render import StylusRenderer

TOL = 1e-12


def axis_command(rng, seq: int, t: float) -> ImpedanceCommand:
    # gains and limits drawn past the device's ceilings (30, 3, 3) so clamps happen
    return ImpedanceCommand(seq=seq, stamp_s=t - rng.uniform(0, 0.01), axis="steer",
                            stiffness=rng.uniform(0, 60), damping=rng.uniform(0, 6),
                            setpoint_rad=rng.uniform(-2, 2), setpoint_rate_rad_s=rng.uniform(-5, 5),
                            force_limit=rng.uniform(0, 6), valid_until_s=t + rng.choice([0.0, 0.005, 0.05, 0.5]))


@pytest.mark.smoke
@pytest.mark.parametrize("seed", [0, 1, 2])
def test_axis_renderer_matches_python_sample_by_sample(seed):
    rng = np.random.default_rng(seed)
    lim = AxisLimits(k_max=30.0, b_max=3.0, force_max=3.0)
    ref, comp = ImpedanceRenderer(lim, fade_s=0.01), CompiledAxisRenderer(lim, fade_s=0.01)
    t, fading, clamped, zero = 1000.0, 0, 0, 0
    for i in range(6000):
        t += 0.002
        if rng.random() < 0.03:
            cmd = axis_command(rng, i, t)
            received = t - rng.uniform(0, 0.002)   # it arrived during the last cycle
            ref.set_command(cmd, received)
            comp.set_command(cmd, received)
        if rng.random() < 0.002:
            ref.clear()
            comp.clear()
        angle, rate = rng.uniform(-2.5, 2.5), rng.uniform(-10, 10)
        want = ref.torque(angle, rate, t)
        got = comp.torque(angle, rate, t)
        assert got == pytest.approx(want, abs=TOL), (i, want, got)
        g = ref.fade_gain(t)
        fading += 0.0 < g < 1.0
        clamped += want != 0.0 and abs(want) in (lim.force_max, ref._active[0].force_limit)
        zero += want == 0.0
        assert comp.fault == 0
    # the stream went through every branch
    assert fading > 20 and clamped > 200 and zero > 200


def random_path(rng, n: int) -> tuple[float, ...]:
    start = rng.uniform(-0.05, 0.05, 3)
    steps = rng.normal(0, 0.01, (n - 1, 3))
    pts = np.vstack([start, start + np.cumsum(steps, axis=0)]) if n > 1 else start[None]
    if n > 2 and rng.random() < 0.2:
        pts[1] = pts[0]   # a zero-length segment
    return tuple(pts.reshape(-1).tolist())


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_stylus_renderer_matches_python_sample_by_sample(seed):
    rng = np.random.default_rng(seed)
    ref, comp = StylusRenderer(PHANTOM_OMNI, fade_s=0.02), CompiledStylusRenderer(PHANTOM_OMNI, fade_s=0.02)
    t, fading, clamped = 500.0, 0, 0
    for i in range(5000):
        t += 0.001
        if rng.random() < 0.02:
            cmd = StylusImpedanceCommand(
                seq=i, stamp_s=t, stiffness=rng.uniform(0, 400), damping=rng.uniform(0, 4),
                force_limit=rng.uniform(0, 5), valid_until_s=t + rng.choice([0.0, 0.01, 0.1]),
                path_m=random_path(rng, int(rng.integers(1, 33))))
            ref.set_command(cmd, t)
            comp.set_command(cmd, t)
        x, v = rng.uniform(-0.08, 0.08, 3), rng.normal(0, 0.3, 3)
        want = PHANTOM_OMNI.clamp_force(ref.force(x, v, t))   # the device's own clamp after it
        got = comp.force(x, v, t)
        np.testing.assert_allclose(got, want, rtol=0, atol=TOL, err_msg=f"sample {i}")
        fading += 0.0 < ref.fade_gain(t) < 1.0
        clamped += bool(want.any()) and np.isclose(np.linalg.norm(want), ref._active.force_limit, rtol=1e-12)
    assert fading > 20 and clamped > 100


def test_wheel_pedal_plant_step_matches_python():
    from lbg_net.sim.world.plant_kernels import wheel_pedal_params, wheel_pedal_step
    from lbg_net.sim.world.wheel_pedal import WheelPedalPlant

    rng = np.random.default_rng(3)
    plant = WheelPedalPlant()
    prm, state = wheel_pedal_params(plant), np.zeros(4)
    stops = 0
    for i in range(5000):
        g = rng.normal(0, 4, 2)            # past the torque limits (3, 2 N·m)
        h = (rng.normal(0, 2), rng.normal(0, 30))
        plant.write_torque(*g)
        plant.apply_human(*h)
        plant.step(0.002)
        wheel_pedal_step(state, prm, g[0], g[1], h[0], h[1], 0.002)
        np.testing.assert_allclose(state, plant.reading(), rtol=0, atol=TOL, err_msg=f"step {i}")
        stops += plant.pedal in (0.0, plant.params.pedal_range_rad) or abs(plant.steer) == plant.params.steer_range_rad
    assert stops > 50   # the end stops were hit


def test_stylus_plant_step_matches_python():
    from lbg_net.sim.world.plant_kernels import stylus_params, stylus_step
    from lbg_net.sim.world.stylus import StylusPlant

    rng = np.random.default_rng(4)
    plant = StylusPlant()
    prm, state = stylus_params(plant, 0.001), np.zeros(6)
    walls = 0
    for i in range(5000):
        guidance = plant.limits.clamp_force(rng.normal(0, 3, 3))
        human = rng.normal(0, 2, 3)
        plant.write_force(guidance)
        plant.apply_human(human)
        plant.step(0.001)
        stylus_step(state, prm, human, guidance, 0.001)
        np.testing.assert_allclose(state, np.concatenate([plant.x, plant.v]), rtol=0, atol=TOL, err_msg=f"step {i}")
        walls += bool(np.any((plant.x == plant.lo) | (plant.x == plant.hi)))
    assert walls > 50
