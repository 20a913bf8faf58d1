import numpy as np
import pytest

from lbg_net.control.paths import Polyline, closest_point, path_length, resample_points


def brute_force(points, x):
    """Loop over segments, each projected independently: the obvious reference."""
    best = (np.inf, None, None, None)
    for i in range(len(points) - 1):
        a, b = points[i], points[i + 1]
        ab = b - a
        denom = ab @ ab
        t = 0.0 if denom == 0 else min(max((x - a) @ ab / denom, 0.0), 1.0)
        p = a + t * ab
        d = np.linalg.norm(x - p)
        if d < best[0]:
            best = (d, p, i, t)
    return best


@pytest.mark.parametrize("dim", [2, 3])
def test_closest_matches_brute_force_on_random_polylines(dim):
    rng = np.random.default_rng(dim)
    for _ in range(40):
        n = rng.integers(2, 30)
        pts = rng.normal(size=(n, dim))
        if n > 3:
            pts[2] = pts[1]  # a zero-length segment
        poly = Polyline(pts)
        for x in rng.normal(scale=2.0, size=(10, dim)):
            d, p, i, t = brute_force(pts, x)
            cp = poly.closest(x)
            assert cp.distance == pytest.approx(d, abs=1e-12)
            if cp.segment == i:  # ties (equal distances) may pick another segment
                np.testing.assert_allclose(cp.point, p, atol=1e-9)
                assert cp.t == pytest.approx(t, abs=1e-9)
            assert np.linalg.norm(x - cp.point) == pytest.approx(d, abs=1e-12)
            lengths = np.linalg.norm(np.diff(pts, axis=0), axis=1)
            assert cp.s == pytest.approx(lengths[:cp.segment].sum() + cp.t * lengths[cp.segment])


def test_closest_many_equals_single_queries():
    rng = np.random.default_rng(7)
    pts = rng.normal(size=(50, 3))
    poly = Polyline(pts)
    xs = rng.normal(size=(200, 3))
    p, seg, t, d = poly.closest_many(xs)
    for k in range(0, 200, 17):
        cp = poly.closest(xs[k])
        assert d[k] == pytest.approx(cp.distance)
        assert t[k] == pytest.approx(cp.t)
        np.testing.assert_allclose(p[k], cp.point)
        assert seg[k] == cp.segment


def test_hand_example():
    cp = closest_point([[0, 0, 0], [1, 0, 0], [1, 1, 0]], [0.5, 0.3, 0.1])
    np.testing.assert_allclose(cp.point, [0.5, 0, 0])
    assert (cp.segment, cp.t, cp.s) == (0, 0.5, 0.5)
    assert cp.distance == pytest.approx(np.sqrt(0.09 + 0.01))
    np.testing.assert_allclose(cp.tangent, [1, 0, 0])
    cp = closest_point([[0, 0], [1, 0], [1, 1]], [3.0, 0.5])
    np.testing.assert_allclose(cp.point, [1, 0.5])
    assert cp.segment == 1 and cp.s == pytest.approx(1.5) and cp.distance == pytest.approx(2.0)


def test_single_point_path():
    poly = Polyline([[1.0, 2.0, 3.0]])
    cp = poly.closest([1.0, 2.0, 4.0])
    assert cp.distance == pytest.approx(1.0) and poly.length == 0.0


def test_length_and_resample():
    square = np.array([[0, 0], [1, 0], [1, 1], [0, 1], [0, 0]], dtype=float)
    assert path_length(square) == pytest.approx(4.0)
    assert Polyline(square).length == pytest.approx(4.0)
    r = resample_points(square, n=9)
    assert r.shape == (9, 2)
    np.testing.assert_allclose(r[1], [0.5, 0])
    np.testing.assert_allclose(r[2], [1, 0])
    np.testing.assert_allclose(r[3], [1, 0.5])
    np.testing.assert_allclose(r[-1], [0, 0])
    r = Polyline(square).resample(spacing=0.3)
    steps = np.linalg.norm(np.diff(r.points, axis=0), axis=1)
    # the resampled path lies on the square, evenly spaced except at corners/end
    assert r.points.shape[0] == 15
    assert np.all(steps <= 0.3 + 1e-12)
    np.testing.assert_allclose(r.points[-1], [0, 0])


def test_path_length_skips_nan_rows():
    assert path_length([[0, 0], [np.nan, 1], [3, 4]]) == pytest.approx(5.0)


def test_local_piece():
    pts = np.stack([np.arange(10.0), np.zeros(10)], axis=1)
    poly = Polyline(pts)
    piece = poly.local_piece([4.5, 1.0], segments_before=1, segments_after=2)
    np.testing.assert_allclose(piece[:, 0], [3, 4, 5, 6, 7])
    piece = poly.local_piece([0.2, 0.0], segments_before=2, segments_after=1)
    np.testing.assert_allclose(piece[:, 0], [0, 1, 2])
    piece = poly.local_piece([100.0, 0.0], segments_before=1, segments_after=3)
    np.testing.assert_allclose(piece[:, 0], [7, 8, 9])


def test_bad_input():
    with pytest.raises(ValueError):
        Polyline(np.zeros((0, 3)))
    with pytest.raises(ValueError):
        Polyline([[0, 0], [np.nan, 1]])
    with pytest.raises(ValueError):
        Polyline([[0, 0], [1, 1]]).closest([np.nan, 0])
    with pytest.raises(ValueError):
        Polyline([[0, 0], [1, 1]]).closest([0, 0, 0])
