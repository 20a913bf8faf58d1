"""Obstacle worlds for the DaNI robot: circles and wall segments, a start pose, a goal
line and a route (the centreline a simulated operator aims along), loaded from YAML.

The ultrasonic model casts a fan of rays across the beam (vectorised over rays and
obstacles) and reports the nearest hit: distance d and bearing φ (eq. 35-38 inputs).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from lbg_net.bus.config import build, load_yaml, positive
from lbg_net.errors import ConfigError


@dataclass(frozen=True)
class WorldSpec:
    """World file schema (m, rad)."""

    start: tuple[float, float, float] = (0.0, 0.0, 0.0)
    goal_x_m: float = 10.0
    robot_radius_m: float = 0.18
    circles: tuple[tuple[float, float, float], ...] = ()
    segments: tuple[tuple[float, float, float, float], ...] = ()
    route: tuple[tuple[float, float], ...] = ()
    name: str = "world"
    notes: str = ""
    extra: dict[str, str] = field(default_factory=dict)

    def __post_init__(self) -> None:
        positive("robot_radius_m", self.robot_radius_m)
        for i, (_, _, r) in enumerate(self.circles):
            if r <= 0:
                raise ValueError(f"circles[{i}] radius must be > 0 (got {r})")


class World:
    def __init__(self, spec: WorldSpec):
        self.spec = spec
        c = np.asarray(spec.circles, float).reshape(-1, 3)
        s = np.asarray(spec.segments, float).reshape(-1, 4)
        self.centres, self.radii = c[:, :2], c[:, 2]
        self.seg_a, self.seg_b = s[:, :2], s[:, 2:]
        self.route = np.asarray(spec.route, float).reshape(-1, 2)

    @classmethod
    def load(cls, path: str | Path) -> World:
        data = load_yaml(path)
        return cls(build(WorldSpec, data, file=str(path)))

    def clearance(self, xy: np.ndarray) -> float:
        """Distance (m) from point ``xy`` to the nearest obstacle surface (inf if none)."""
        best = math.inf
        if self.radii.size:
            best = float(np.min(np.hypot(*(self.centres - xy).T) - self.radii))
        if self.seg_a.size:
            ab = self.seg_b - self.seg_a
            t = np.clip(np.einsum("ij,ij->i", xy - self.seg_a, ab) / np.maximum(np.einsum("ij,ij->i", ab, ab), 1e-12), 0, 1)
            d = np.hypot(*(self.seg_a + t[:, None] * ab - xy).T)
            best = min(best, float(d.min()))
        return best

    def collides(self, xy: np.ndarray) -> bool:
        return self.clearance(xy) < self.spec.robot_radius_m

    def raycast(self, origin: np.ndarray, angles: np.ndarray, max_range: float) -> np.ndarray:
        """Hit distance along each world-frame ray angle (max_range where nothing is hit)."""
        d = np.stack([np.cos(angles), np.sin(angles)], axis=1)  # (R, 2)
        best = np.full(angles.shape, max_range)
        if self.radii.size:
            oc = origin - self.centres  # (C, 2)
            b = d @ oc.T  # (R, C)
            cc = np.einsum("ij,ij->i", oc, oc) - self.radii**2  # (C,)
            disc = b**2 - cc
            t = -b - np.sqrt(np.where(disc >= 0, disc, np.inf))
            t = np.where((disc >= 0) & (t >= 0), t, np.inf)
            best = np.minimum(best, t.min(axis=1))
        if self.seg_a.size:
            e = self.seg_b - self.seg_a  # (S, 2)
            ao = self.seg_a - origin  # (S, 2)
            den = d[:, None, 0] * e[None, :, 1] - d[:, None, 1] * e[None, :, 0]  # (R, S)
            with np.errstate(divide="ignore", invalid="ignore"):
                t = (ao[None, :, 0] * e[None, :, 1] - ao[None, :, 1] * e[None, :, 0]) / den
                u = (ao[None, :, 0] * d[:, None, 1] - ao[None, :, 1] * d[:, None, 0]) / den
            ok = (np.abs(den) > 1e-12) & (t >= 0) & (u >= 0) & (u <= 1)
            best = np.minimum(best, np.where(ok, t, np.inf).min(axis=1))
        return best


@dataclass(frozen=True)
class UltrasonicParams:
    """Sensor model: max range (m), full beam width (rad), rays across the beam,
    Gaussian range noise (m, 1σ), dropout probability per reading."""

    range_m: float = 3.0
    beam_width_rad: float = 1.0
    rays: int = 15
    noise_m: float = 0.005
    dropout: float = 0.0
    min_range_m: float = 0.02

    def __post_init__(self) -> None:
        positive("range_m", self.range_m)
        positive("beam_width_rad", self.beam_width_rad)
        if self.rays < 1:
            raise ValueError("rays must be >= 1")
        if not 0.0 <= self.dropout <= 1.0:
            raise ValueError(f"dropout must be in [0, 1] (got {self.dropout})")


@dataclass(frozen=True)
class Echo:
    distance_m: float
    angle_rad: float  # relative to the robot heading, + left
    valid: bool


class Ultrasonic:
    def __init__(self, params: UltrasonicParams, rng: np.random.Generator):
        self.p = params
        self.rng = rng
        half = params.beam_width_rad / 2
        self.rel_angles = np.linspace(-half, half, params.rays) if params.rays > 1 else np.zeros(1)

    def read(self, world: World, x: float, y: float, heading: float) -> Echo:
        p = self.p
        if p.dropout and self.rng.random() < p.dropout:
            return Echo(p.range_m, 0.0, False)
        hits = world.raycast(np.array([x, y]), heading + self.rel_angles, p.range_m)
        i = int(np.argmin(hits))
        d = float(hits[i])
        if d >= p.range_m:
            return Echo(p.range_m, 0.0, False)
        d = min(max(d + p.noise_m * float(self.rng.standard_normal()), p.min_range_m), p.range_m)
        return Echo(d, float(self.rel_angles[i]), True)


def load_world(path: str | Path | None) -> World:
    if path is None:
        raise ConfigError("no world file given")
    return World.load(path)
