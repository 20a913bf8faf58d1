"""Virtual X-rays: DRRs against analytic projections, and point projection."""

from __future__ import annotations

import numpy as np
import pytest
from scipy import ndimage

from lbg_net.sim.drilling import (
    BoneVolume,
    DrillingInputError,
    Layer,
    make_femur_phantom,
    radiograph,
    standard_views,
)
from lbg_net.sim.drilling.phantom import sphere_chord

S = 0.5e-3


def _grid(shape, spacing=S):
    axes = [(np.arange(n) + 0.5) * spacing for n in shape]
    return np.stack(np.meshgrid(*axes, indexing="ij"), axis=-1)


def _sphere_volume(radius=6e-3, rho=1000.0, shape=(40, 44, 36)):
    grid = _grid(shape)
    centre = np.array([9.7e-3, 11.2e-3, 8.9e-3])
    inside = np.linalg.norm(grid - centre, axis=-1) <= radius
    vol = BoneVolume(np.where(inside, rho, 0.0), inside.astype(np.uint8), S)
    return vol, centre, radius, rho


@pytest.fixture(scope="module")
def phantom():
    return make_femur_phantom(spacing=S)


def _head_side_view_errors(vol, geom, spacing):
    drr = radiograph(vol, "side")  # rays along x, image [y, z]
    ny, nz = drr.line_integral.shape
    rows, cols = np.meshgrid(np.arange(ny), np.arange(nz), indexing="ij")
    y = (rows + 0.5) * spacing
    z = (cols + 0.5) * spacing
    head_only = z > geom.shaft_z[1] + spacing  # above the shaft: rays cross only the head
    pts = np.stack([np.zeros_like(y), y, z], axis=-1)[head_only]
    expected = geom.head_line_integral(pts, np.array([1.0, 0.0, 0.0]))
    return drr.line_integral[head_only], expected


def test_side_view_of_head_matches_nested_sphere_chords(phantom):
    vol, geom = phantom
    got, expected = _head_side_view_errors(vol, geom, S)
    hit = expected > 0
    assert hit.sum() > 500
    # voxel-centre sampling: each of the 3 nested boundaries can add or drop a voxel per end
    d = geom.densities
    bound = 2 * S * (d.cortical + abs(d.cancellous - d.cortical) + abs(d.necrosis - d.cancellous))
    err = got - expected
    assert np.max(np.abs(err)) <= bound
    scale = np.mean(expected[hit])
    assert np.mean(np.abs(err[hit])) / scale < 0.03
    assert abs(np.mean(err[hit])) / scale < 0.005  # no bias: errors are sampling, not geometry


def test_drr_error_shrinks_with_voxel_size(phantom):
    vol, geom = phantom
    fine = _head_side_view_errors(vol, geom, S)
    coarse_vol, _ = make_femur_phantom(spacing=2 * S)
    coarse = _head_side_view_errors(coarse_vol, geom, 2 * S)
    mae = [np.mean(np.abs(g - e)[e > 0]) for g, e in (coarse, fine)]
    assert mae[1] < 0.6 * mae[0]  # first order in the voxel size


def test_axis_views_of_sphere_match_chord_length(phantom):
    vol, centre, radius, rho = _sphere_volume()
    for view, ray in (("front", 1), ("side", 0), ("top", 2)):
        drr = radiograph(vol, view)
        rest = [a for a in range(3) if a != ray]
        shape = drr.line_integral.shape
        assert shape == tuple(vol.shape[a] for a in rest)
        rows, cols = np.meshgrid(np.arange(shape[0]), np.arange(shape[1]), indexing="ij")
        pts = np.zeros(shape + (3,))
        pts[..., rest[0]] = (rows + 0.5) * S
        pts[..., rest[1]] = (cols + 0.5) * S
        direction = np.eye(3)[ray]
        expected = rho * sphere_chord(pts.reshape(-1, 3), direction, centre, radius).reshape(shape)
        assert np.max(np.abs(drr.line_integral - expected)) <= 2 * rho * S
        inner = expected > 0.5 * expected.max()
        rel = np.abs(drr.line_integral - expected)[inner] / expected[inner]
        assert rel.mean() < 0.02
        assert np.allclose(drr.intensity, np.exp(-0.02 * drr.line_integral))


@pytest.mark.parametrize("euler", [(0.0, 0.0, 0.0), (0.4, -0.7, 1.1), (np.pi / 2, 0.2, -0.3)])
def test_euler_view_of_sphere_is_the_chord_disk(euler):
    vol, centre, radius, rho = _sphere_volume()
    drr = radiograph(vol, euler=euler)
    c = drr.project(centre)
    n = drr.line_integral.shape[0]
    rows, cols = np.meshgrid(np.arange(n), np.arange(n), indexing="ij")
    b = np.hypot((rows - c[0]) * drr.pixel_size[0], (cols - c[1]) * drr.pixel_size[1])
    expected = 2 * rho * np.sqrt(np.clip(radius**2 - b**2, 0, None))
    inner = b < radius - 2 * S
    rel = np.abs(drr.line_integral - expected)[inner] / expected[inner]
    assert rel.mean() < 0.03
    assert np.all(drr.line_integral[b > radius + 2 * S] < 1e-6)


def test_euler_view_of_cylinder_matches_chord_perpendicular_to_axis():
    # a cylinder along z seen from the side by a rotated camera: rays along R e_z
    shape = (40, 40, 60)
    grid = _grid(shape)
    axis_xy = np.array([10.1e-3, 9.8e-3])
    radius, rho = 5e-3, 1500.0
    inside = np.linalg.norm(grid[..., :2] - axis_xy, axis=-1) <= radius
    vol = BoneVolume(np.where(inside, rho, 0.0), inside.astype(np.uint8), S)
    drr = radiograph(vol, euler=(np.pi / 2, 0.0, 0.3), seq="xyz")
    ray = drr.ray_axis
    assert abs(ray[2]) < 1e-9  # the rotated rays are perpendicular to the cylinder axis
    # sample the image at model points in the plane through the axis perpendicular to the rays
    lateral = np.cross(ray, [0.0, 0.0, 1.0])
    b = np.linspace(-0.8 * radius, 0.8 * radius, 15)
    for z in (8e-3, 15e-3, 22e-3):
        pts = np.column_stack([axis_xy[0] + b * lateral[0], axis_xy[1] + b * lateral[1],
                               np.full_like(b, z)])
        px = drr.project(pts)
        got = ndimage.map_coordinates(drr.line_integral, px.T, order=1)
        expected = 2 * rho * np.sqrt(radius**2 - b**2)
        assert np.all(np.abs(got - expected) / expected < 0.05)


@pytest.mark.parametrize("view", ["front", "side", "top", (0.3, 1.0, -0.5)])
def test_projected_point_lands_on_its_shadow(view):
    # a small dense cube centred on a known point: its shadow is centred where project() puts it
    shape = (30, 34, 38)
    d = np.zeros(shape)
    idx = np.array([7, 20, 25])
    d[idx[0] - 1:idx[0] + 2, idx[1] - 1:idx[1] + 2, idx[2] - 1:idx[2] + 2] = 2000.0
    vol = BoneVolume(d, (d > 0).astype(np.uint8), S, origin=(0.1, -0.2, 0.05))
    point = vol.voxel_centres(idx)
    drr = radiograph(vol, euler=view) if isinstance(view, tuple) else radiograph(vol, view)
    shadow = np.array(ndimage.center_of_mass(drr.line_integral))
    assert np.all(np.abs(drr.project(point) - shadow) <= 0.25)
    # a planned path projects vertex by vertex
    path = np.array([point, point + 2e-3])
    assert drr.project(path).shape == (2, 2)


def test_standard_views_and_bad_input(phantom):
    vol, _ = phantom
    views = standard_views(vol)
    assert set(views) == {"front", "side", "top"}
    # same total mass seen from every axis
    areas = {"front": S * S, "side": S * S, "top": S * S}
    masses = [views[v].line_integral.sum() * areas[v] for v in views]
    assert np.allclose(masses, vol.total_mass(), rtol=1e-9)
    with pytest.raises(DrillingInputError, match="view"):
        radiograph(vol, "oblique")
    with pytest.raises(DrillingInputError, match="euler"):
        radiograph(vol, "euler")
    with pytest.raises(DrillingInputError, match="euler"):
        radiograph(vol, euler=(0.0, np.nan, 0.0))
    with pytest.raises(DrillingInputError, match="mass_attenuation"):
        radiograph(vol, "top", mass_attenuation=-1.0)
    with pytest.raises(DrillingInputError, match="points"):
        views["top"].project([1.0, 2.0])
    assert Layer.CORTICAL in np.unique(vol.labels)
