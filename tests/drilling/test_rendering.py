"""Haptic rendering: contact force, removal, vibration, guidance, force limit, step API."""

from __future__ import annotations

import itertools
import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from lbg_net.sim.drilling import (
    BoneVolume,
    DrillingConfig,
    DrillingInputError,
    DrillingSim,
    Layer,
    Materials,
    VoxelContact,
    cap_depth_from_fraction,
    gain_from_similarity,
    guidance_force,
    make_femur_phantom,
)

SPACING = 0.5e-3
R = 1.5e-3
N = 32
SURFACE_Z = 8e-3  # the slab fills z < SURFACE_Z


def slab(density: float, layer: Layer = Layer.CORTICAL, n: int = N) -> BoneVolume:
    """A flat bone surface: material below z = SURFACE_Z, empty above."""
    d = np.zeros((n, n, n), np.float64)
    lab = np.zeros((n, n, n), np.uint8)
    k = round(SURFACE_Z / SPACING)
    d[:, :, :k] = density
    lab[:, :, :k] = layer
    return BoneVolume(d, lab, SPACING)


def tip_at_depth(depth: float) -> np.ndarray:
    # off the voxel grid in x/y so nothing relies on symmetry of the sampling
    return np.array([8.13e-3, 7.91e-3, SURFACE_Z + R - depth])


def test_cap_depth_inverts_cap_volume():
    for u in np.linspace(0, 2, 21):
        f = u * u * (3 - u) / 4
        assert cap_depth_from_fraction(f) == pytest.approx(u, abs=1e-9)


def test_flat_contact_is_penalty_along_surface_normal():
    mats = Materials()
    k = mats.layers[Layer.CORTICAL].stiffness
    contact = VoxelContact(slab(mats.layers[Layer.CORTICAL].reference_density), R, mats)
    for depth in (0.3e-3, 0.6e-3, 1.0e-3, 1.5e-3):
        c = contact.probe(tip_at_depth(depth))
        assert c.layer is Layer.CORTICAL
        assert c.penetration == pytest.approx(depth, rel=0.08)
        assert np.linalg.norm(c.force) == pytest.approx(k * depth, rel=0.1)
        cos = c.force[2] / np.linalg.norm(c.force)
        assert cos > math.cos(math.radians(2.0))  # pushes out of the surface (+z)


def test_force_increases_with_density_and_is_zero_when_empty():
    mats = Materials()
    tip = tip_at_depth(0.8e-3)
    forces = [np.linalg.norm(VoxelContact(slab(rho), R, mats).probe(tip).force)
              for rho in (0.0, 200.0, 600.0, 1200.0, 1850.0)]
    assert forces[0] == 0.0
    assert all(b > a for a, b in itertools.pairwise(forces))


def test_cortical_more_than_ten_times_stiffer_than_cancellous():
    mats = Materials()
    tip = tip_at_depth(0.8e-3)
    cort = VoxelContact(slab(mats.layers[Layer.CORTICAL].reference_density), R, mats).probe(tip)
    canc = VoxelContact(slab(mats.layers[Layer.CANCELLOUS].reference_density, Layer.CANCELLOUS),
                        R, mats).probe(tip)
    assert np.linalg.norm(cort.force) > 10 * np.linalg.norm(canc.force) > 0


def test_zero_force_in_empty_and_none_voxels():
    mats = Materials()
    vol = slab(1850.0)
    contact = VoxelContact(vol, R, mats)
    assert not np.any(contact.probe(np.array([8e-3, 8e-3, 13e-3])).force)  # in air
    assert not np.any(contact.probe(np.array([1.0, 1.0, 1.0])).force)  # outside the volume
    # tissue labelled NONE (e.g. unsegmented soft tissue) is not material, whatever its density
    soft = BoneVolume(np.full((N, N, N), 900.0), np.zeros((N, N, N), np.uint8), SPACING)
    c = VoxelContact(soft, R, mats).probe(tip_at_depth(1e-3))
    assert c.layer is Layer.NONE and not np.any(c.force)


def test_sub_block_matches_full_volume():
    vol, _ = make_femur_phantom(spacing=0.5e-3)
    contact = VoxelContact(vol, R, Materials())
    rng = np.random.default_rng(7)
    checked = 0
    for p in rng.uniform(0, 1, size=(40, 3)) * vol.extent:
        fast, full = contact.probe(p), contact.probe_full_volume(p)
        assert fast.layer == full.layer
        assert np.allclose(fast.force, full.force, rtol=1e-9, atol=1e-12)
        checked += fast.in_contact
    assert checked > 5


def _drill_line(sim, start, end, steps, speed=200.0):
    results = []
    for s in np.linspace(0.0, 1.0, steps):
        results.append(sim.step(start + s * (end - start), 1e-3, speed))
    return results


def test_removal_conserves_mass_and_stays_local():
    vol, geom = make_femur_phantom(spacing=0.5e-3)
    original = vol.density.copy()
    mass0 = vol.total_mass()
    sim = DrillingSim(vol)
    start = np.array([0.039, 0.020, 0.066])
    end = np.asarray(geom.necrosis_centre)
    results = _drill_line(sim, start, end, 3000)
    removed = sum(r.removed_mass for r in results)
    assert removed > 0
    assert removed == pytest.approx(mass0 - vol.total_mass(), rel=1e-9)
    assert sim.removed_mass_total == pytest.approx(removed, rel=1e-12)
    assert np.all(vol.density >= 0)
    # nothing changed farther than r + one voxel from the drilled segment
    changed = np.argwhere(vol.density != original)
    centres = (changed + 0.5) * vol.spacing
    seg = end - start
    t = np.clip((centres - start) @ seg / (seg @ seg), 0, 1)
    dist = np.linalg.norm(centres - (start + t[:, None] * seg), axis=1)
    assert dist.max() <= R + vol.spacing.max()


def test_removal_rate_scales_with_speed_and_time():
    mats = Materials()
    masses = []
    for speed, dt in ((50.0, 1e-3), (100.0, 1e-3), (50.0, 2e-3)):
        vol = slab(1850.0)
        contact = VoxelContact(vol, R, mats)
        masses.append(contact.erode(contact.probe(tip_at_depth(0.5e-3)), speed, dt))
    assert masses[0] > 0
    assert masses[1] == pytest.approx(2 * masses[0], rel=1e-6)
    assert masses[2] == pytest.approx(2 * masses[0], rel=1e-6)
    # no spin, no cutting
    vol = slab(1850.0)
    contact = VoxelContact(vol, R, mats)
    assert contact.erode(contact.probe(tip_at_depth(0.5e-3)), 0.0, 1e-3) == 0.0


def test_drilling_through_head_sees_layers_in_order():
    vol, geom = make_femur_phantom(spacing=0.5e-3)
    sim = DrillingSim(vol)
    start = np.array([0.039, 0.020, 0.066])
    layers = [r.layer_in_contact for r in _drill_line(sim, start,
                                                       np.asarray(geom.necrosis_centre), 4000)]
    first = {layer: layers.index(layer) for layer in
             (Layer.CORTICAL, Layer.CANCELLOUS, Layer.NECROSIS)}
    assert first[Layer.CORTICAL] < first[Layer.CANCELLOUS] < first[Layer.NECROSIS]
    assert layers[0] is Layer.NONE


def test_force_never_exceeds_limit_nor_nan():
    vol, geom = make_femur_phantom(spacing=0.5e-3)
    limit = 3.3
    config = DrillingConfig(force_limit_n=limit)
    path = [[0.039, 0.020, 0.066], list(geom.necrosis_centre)]
    sim = DrillingSim(vol, planned_path=path, config=config)
    rng = np.random.default_rng(11)
    # carve a deep tunnel first, then probe inside it, at its walls and everywhere
    _drill_line(sim, np.array(path[0]), np.array(path[1]), 3000, speed=2000.0)
    points = np.concatenate([
        rng.uniform(0, 1, size=(1500, 3)) * vol.extent,
        np.array(path[0]) + rng.uniform(0, 1, (500, 1)) * (np.array(path[1]) - path[0])
        + rng.normal(0, 1e-3, (500, 3)),
        rng.uniform(-0.05, 0.15, size=(200, 3)),
    ])
    worst = 0.0
    for p in points:
        r = sim.step(p, 1e-3, 150.0, guidance_gain=250.0)
        norm = float(np.linalg.norm(r.force))
        assert np.all(np.isfinite(r.force)) and norm <= limit * (1 + 1e-12)
        worst = max(worst, norm)
    assert worst == pytest.approx(limit)  # the limit is actually reached, so the test bites


def test_vibration_stiffer_layer_lower_frequency_higher_amplitude():
    mats = Materials()
    spectra = {}
    for layer in (Layer.CORTICAL, Layer.CANCELLOUS):
        vol = slab(mats.layers[layer].reference_density, layer)
        sim = DrillingSim(vol, config=DrillingConfig(materials=mats))
        tip = tip_at_depth(0.4e-3)
        axis = np.array([0.0, 0.0, 1.0])
        # a long hold would drill the slab away: tiny speed cuts ~nothing but still vibrates
        vib = np.array([sim.step(tip, 1e-3, 1e-6, drill_axis=axis).vibration[2]
                        for _ in range(1000)])
        freqs = np.fft.rfftfreq(vib.size, 1e-3)
        spectra[layer] = (freqs[np.argmax(np.abs(np.fft.rfft(vib)))], np.abs(vib).max())
        assert spectra[layer][0] == pytest.approx(mats.layers[layer].vibration_hz, abs=1.5)
    assert spectra[Layer.CORTICAL][0] < spectra[Layer.CANCELLOUS][0]
    assert spectra[Layer.CORTICAL][1] > spectra[Layer.CANCELLOUS][1]
    # drill button released: no vibration
    sim = DrillingSim(slab(1850.0))
    assert not np.any(sim.step(tip_at_depth(0.4e-3), 1e-3, 0.0).vibration)


def test_guidance_pulls_toward_closest_point_on_path():
    vol = slab(1850.0)
    path = [[2e-3, 4e-3, 12e-3], [14e-3, 4e-3, 12e-3]]  # line along x in air
    sim = DrillingSim(vol, planned_path=path)
    p = np.array([6e-3, 6e-3, 13e-3])  # 2 mm off in y, 1 mm in z
    r = sim.step(p, 1e-3, 0.0, guidance_gain=200.0)
    assert np.allclose(r.closest_point, [6e-3, 4e-3, 12e-3])
    assert np.allclose(r.guidance_force, [0.0, -200.0 * 2e-3, -200.0 * 1e-3])
    assert np.allclose(r.force, r.guidance_force)  # no contact up here
    assert np.allclose(guidance_force(p, 0.0, r.closest_point), 0.0)
    # eq. 17, ch. 3: MS in [-2500, 0] -> K in [250, 0] N/m
    assert gain_from_similarity(-2500.0) == pytest.approx(250.0)
    assert gain_from_similarity(0.0) == pytest.approx(0.0)
    assert gain_from_similarity(-1250.0) == pytest.approx(125.0)
    assert gain_from_similarity(-1e6) == pytest.approx(250.0)


def test_kinematics_and_features():
    sim = DrillingSim(slab(1850.0))
    v = np.array([0.01, -0.02, 0.005])
    p0 = np.array([3e-3, 12e-3, 13e-3])
    dt = 1e-3
    results = [sim.step(p0 + v * dt * i, dt, 0.0) for i in range(5)]
    assert np.allclose(results[-1].velocity, v)
    assert np.allclose(results[-1].acceleration, 0.0, atol=1e-9)
    assert results[-1].time_s == pytest.approx(5 * dt)
    feats = results[-1].features
    assert feats.shape == (12,) and np.allclose(feats[:3], results[-1].position)


def test_drilling_heats_bone_only_in_contact():
    sim = DrillingSim(slab(1850.0))
    air = np.array([8e-3, 8e-3, 13e-3])
    for _ in range(500):
        r = sim.step(air, 1e-3, 150.0)
    assert r.temperature == pytest.approx(37.0)
    for _ in range(500):
        r = sim.step(tip_at_depth(0.8e-3), 1e-3, 150.0)
    assert r.temperature > 37.0


@pytest.mark.parametrize(
    "kwargs, key",
    [
        ({"tool_position": [np.nan, 0, 0], "dt": 1e-3, "drill_speed": 1.0}, "tool_position"),
        ({"tool_position": [0, 0], "dt": 1e-3, "drill_speed": 1.0}, "tool_position"),
        ({"tool_position": [0, 0, 0], "dt": 0.0, "drill_speed": 1.0}, "dt"),
        ({"tool_position": [0, 0, 0], "dt": 1e-3, "drill_speed": -1.0}, "drill_speed"),
        ({"tool_position": [0, 0, 0], "dt": 1e-3, "drill_speed": 1.0, "guidance_gain": 10.0},
         "planned_path"),
    ],
)
def test_bad_step_input(kwargs, key):
    sim = DrillingSim(slab(1850.0))
    with pytest.raises(DrillingInputError) as err:
        sim.step(**kwargs)
    assert err.value.key == key


def test_bad_sim_setup():
    vol = slab(1850.0)
    with pytest.raises(DrillingInputError) as err:
        DrillingSim(vol, planned_path=[[1e-3, 1e-3, 1e-3], [0.5, 0.0, 0.0]])  # leaves the box
    assert err.value.key == "planned_path" and "vertex 1" in str(err.value)
    with pytest.raises(DrillingInputError, match="planned_path"):
        DrillingSim(vol, planned_path=[[1e-3, 1e-3, 1e-3]])
    empty = BoneVolume(np.zeros((4, 4, 4)), np.zeros((4, 4, 4), np.uint8), SPACING)
    with pytest.raises(DrillingInputError) as err:
        DrillingSim(empty)
    assert err.value.key == "volume.labels"
    with pytest.raises(DrillingInputError, match="bit_radius_m"):
        DrillingConfig(bit_radius_m=0.0)
    with pytest.raises(ValueError, match="force_limit_n"):
        DrillingConfig(force_limit_n=float("inf"))


def test_probe_touches_only_the_bit_neighbourhood():
    # O(r^3): the block read and written is bounded by the bit, not by the volume
    for n in (32, 96):
        vol = slab(1850.0, n=n)
        contact = VoxelContact(vol, R, Materials())
        c = contact.probe(tip_at_depth(0.7e-3))
        bound = int(np.ceil(2 * (R + 0.5 * SPACING) / SPACING)) + 1
        sizes = [s.stop - s.start for s in c.block]
        assert all(0 < size <= bound for size in sizes)
        assert c.weights.shape == tuple(sizes)


def test_demo_drills_through_the_layers():
    from lbg_net.ops.drill_demo import run

    summary = run(None, feed_mm_s=4.0, rpm=1000.0, similarity=-1000.0)
    layers = [name for _, name in summary["timeline"]]
    assert layers[:4] == ["NONE", "CORTICAL", "CANCELLOUS", "NECROSIS"]
    assert 0 < summary["peak_force_n"] <= 3.3
    assert summary["removed_mass_g"] > 0 and summary["final_temperature_c"] > 37.0


_finite = {"allow_nan": False, "allow_infinity": False}


@settings(max_examples=200, deadline=None)
@given(
    p=st.tuples(*[st.floats(-0.05, 0.05, **_finite)] * 3),
    gain=st.floats(0.0, 1e9, **_finite),
    speed=st.floats(0.0, 5000.0, **_finite),
    dt=st.floats(1e-6, 0.1, **_finite),
)
def test_any_finite_input_gives_a_bounded_finite_force(p, gain, speed, dt):
    sim = DrillingSim(slab(1850.0), planned_path=[[2e-3, 2e-3, 2e-3], [14e-3, 14e-3, 6e-3]])
    r = sim.step(np.array(p) + 8e-3, dt, speed, guidance_gain=gain)
    assert np.all(np.isfinite(r.force)) and np.linalg.norm(r.force) <= 3.3 * (1 + 1e-12)
    assert np.isfinite(r.temperature) and r.removed_mass >= 0.0
