"""Reference paths as polylines: closest point (x_d of eq. 9/16), local pieces, resampling.

The desired position ``x_d`` in eq. 9 and 16 is the point of the reference
path closest to the tool.  A path is a polyline of N vertices in 2-D or 3-D
(any dimension works); the closest point is found over all N-1 segments at
once with numpy -- no Python loop over segments.

Zero-length segments (repeated vertices) are allowed: their parameter is 0.
A single-vertex path is a point.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

# Keep the (points x segments) work arrays of closest_many() below ~8 MB each.
_CHUNK_ELEMENTS = 1_000_000


@dataclass(frozen=True)
class ClosestPoint:
    """Closest point of a polyline to a query point.

    Attributes
    ----------
    point : ndarray, shape (D,)
        The closest point x_d.
    segment : int
        Index i of the segment [p_i, p_{i+1}] holding it (first one on ties).
    t : float
        Position along that segment, in [0, 1].
    s : float
        Arc length from the first vertex to ``point`` (m).
    distance : float
        Euclidean distance from the query to ``point`` (m).
    tangent : ndarray, shape (D,)
        Unit direction of the segment (zeros for a zero-length segment).
    """

    point: np.ndarray
    segment: int
    t: float
    s: float
    distance: float
    tangent: np.ndarray


class Polyline:
    """A reference path.

    Parameters
    ----------
    points : array-like, shape (N, D), N >= 1, finite
    """

    def __init__(self, points: np.ndarray):
        p = np.array(points, dtype=float, copy=True)
        if p.ndim != 2 or p.shape[0] < 1 or p.shape[1] < 1:
            raise ValueError(f"points must have shape (N, D) with N >= 1 (got {p.shape})")
        if not np.all(np.isfinite(p)):
            raise ValueError("points must be finite")
        p.setflags(write=False)
        self.points = p
        if p.shape[0] == 1:
            # A point: one degenerate segment keeps every code path the same.
            self._a = p
            self._ab = np.zeros_like(p)
        else:
            self._a = p[:-1]
            self._ab = p[1:] - p[:-1]
        self._len2 = np.einsum("ij,ij->i", self._ab, self._ab)
        self.segment_lengths = np.sqrt(self._len2)
        self.cumulative = np.concatenate(([0.0], np.cumsum(self.segment_lengths)))
        with np.errstate(invalid="ignore", divide="ignore"):
            tangents = self._ab / self.segment_lengths[:, None]
        self._tangents = np.where(self.segment_lengths[:, None] > 0, tangents, 0.0)
        self._inv_len2 = np.divide(
            1.0, self._len2, out=np.zeros_like(self._len2), where=self._len2 > 0
        )

    @property
    def dim(self) -> int:
        return self.points.shape[1]

    @property
    def n_segments(self) -> int:
        return self._a.shape[0]

    @property
    def length(self) -> float:
        """Total arc length (m)."""
        return float(self.cumulative[-1])

    def closest(self, x: np.ndarray) -> ClosestPoint:
        """Closest point to ``x`` (shape (D,), finite)."""
        q = np.asarray(x, dtype=float).reshape(-1)
        if q.shape[0] != self.dim:
            raise ValueError(f"query has dimension {q.shape[0]}, path has {self.dim}")
        if not np.isfinite(q).all():  # the method, not np.all(): this runs every servo cycle
            raise ValueError("query point must be finite")
        rel = q - self._a  # (S, D)
        # np.minimum/np.maximum: np.clip's values, without its Python-level dispatch
        t = np.minimum(np.maximum(np.einsum("sd,sd->s", rel, self._ab) * self._inv_len2, 0.0), 1.0)
        diff = rel - t[:, None] * self._ab
        d2 = np.einsum("ij,ij->i", diff, diff)
        i = int(d2.argmin())
        return ClosestPoint(
            point=self._a[i] + t[i] * self._ab[i],  # the projection of the winning segment only
            segment=i,
            t=float(t[i]),
            s=float(self.cumulative[i] + t[i] * self.segment_lengths[i]),
            distance=math.sqrt(float(d2[i])),
            tangent=self._tangents[i].copy(),
        )

    def closest_many(self, xs: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """Closest points for many queries, vectorised over queries and segments.

        Parameters
        ----------
        xs : array-like, shape (M, D), finite

        Returns
        -------
        points : (M, D), segments : (M,) int, t : (M,), distances : (M,)
        """
        q = np.asarray(xs, dtype=float)
        if q.ndim != 2 or q.shape[1] != self.dim:
            raise ValueError(f"queries must have shape (M, {self.dim}) (got {q.shape})")
        if not np.all(np.isfinite(q)):
            raise ValueError("query points must be finite")
        m = q.shape[0]
        seg = np.empty(m, dtype=int)
        tt = np.empty(m)
        dist = np.empty(m)
        step = max(1, _CHUNK_ELEMENTS // max(1, self.n_segments))
        for start in range(0, m, step):  # loop over chunks of queries, never over segments
            qc = q[start:start + step]
            rel = qc[:, None, :] - self._a[None, :, :]  # (m, S, D)
            t = np.clip(np.einsum("msd,sd->ms", rel, self._ab) * self._inv_len2, 0.0, 1.0)
            diff = rel - t[:, :, None] * self._ab[None, :, :]
            d2 = np.einsum("msd,msd->ms", diff, diff)
            i = np.argmin(d2, axis=1)
            rows = np.arange(qc.shape[0])
            seg[start:start + step] = i
            tt[start:start + step] = t[rows, i]
            dist[start:start + step] = np.sqrt(d2[rows, i])
        pts = self._a[seg] + tt[:, None] * self._ab[seg]
        return pts, seg, tt, dist

    def point_at(self, s: float | np.ndarray) -> np.ndarray:
        """Point(s) at arc length ``s`` (clamped to [0, length]); shape (D,) or (M, D)."""
        s_arr = np.clip(np.asarray(s, dtype=float), 0.0, self.length)
        idx = np.clip(np.searchsorted(self.cumulative, s_arr, side="right") - 1,
                      0, self.n_segments - 1)
        seg_len = self.segment_lengths[idx]
        t = np.divide(s_arr - self.cumulative[idx], seg_len,
                      out=np.zeros_like(s_arr, dtype=float), where=seg_len > 0)
        t = np.clip(t, 0.0, 1.0)
        return self._a[idx] + t[..., None] * self._ab[idx]

    def local_piece(self, x: np.ndarray, segments_before: int = 1,
                    segments_after: int = 3) -> np.ndarray:
        """Vertices of the few segments around the point closest to ``x``.

        The piece holds the closest segment plus up to ``segments_before``
        segments before it and ``segments_after`` after it, clipped at the path
        ends -- small enough to send to a device that renders the path locally.

        Returns
        -------
        ndarray, shape (k, D), k <= segments_before + segments_after + 2
        """
        if segments_before < 0 or segments_after < 0:
            raise ValueError("segment counts must be >= 0")
        seg = self.closest(x).segment
        first = max(0, seg - segments_before)
        last = min(self.points.shape[0], seg + segments_after + 2)
        return self.points[first:last].copy()

    def resample(self, n: int | None = None, spacing: float | None = None) -> Polyline:
        """Polyline with vertices evenly spaced in arc length (give ``n`` or ``spacing``)."""
        return Polyline(resample_points(self, n=n, spacing=spacing))


def path_length(points: np.ndarray) -> float:
    """Arc length of a polyline of shape (N, D); rows with non-finite values are skipped."""
    p = np.asarray(points, dtype=float)
    if p.ndim == 1:
        p = p[:, None]
    p = p[np.all(np.isfinite(p), axis=1)]
    if p.shape[0] < 2:
        return 0.0
    return float(np.sum(np.linalg.norm(np.diff(p, axis=0), axis=1)))


def closest_point(points: np.ndarray, x: np.ndarray) -> ClosestPoint:
    """Closest point of the polyline ``points`` (N, D) to ``x`` (D,).

    Builds a :class:`Polyline` each call; keep a Polyline for repeated queries.
    """
    return Polyline(points).closest(x)


def resample_points(path: Polyline | np.ndarray, n: int | None = None,
                    spacing: float | None = None) -> np.ndarray:
    """Points evenly spaced in arc length along ``path``, first and last vertex included.

    Exactly one of ``n`` (number of points, >= 2) or ``spacing`` (m, > 0; the
    last interval may be shorter) must be given.

    Returns
    -------
    ndarray, shape (n, D)
    """
    poly = path if isinstance(path, Polyline) else Polyline(path)
    if (n is None) == (spacing is None):
        raise ValueError("give exactly one of n or spacing")
    if n is not None:
        if n < 2:
            raise ValueError(f"n must be >= 2 (got {n})")
        s = np.linspace(0.0, poly.length, int(n))
    else:
        if not (spacing > 0 and np.isfinite(spacing)):
            raise ValueError(f"spacing must be > 0 (got {spacing})")
        s = np.arange(0.0, poly.length, float(spacing))
        if s.size == 0 or s[-1] < poly.length:
            s = np.append(s, poly.length)
    return poly.point_at(s)
