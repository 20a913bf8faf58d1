"""Seeded random slalom tracks (thesis ch. 4.3.2: "maneuver the robot in a random track").

A track is a straight corridor (two walls at ±``corridor_half_width_m``) with
``cones`` round obstacles placed one after another along x at random spacings,
each at a random lateral offset and radius, on alternating sides (a slalom; the
first cone's side is fixed or random). The robot starts at the origin heading +x
and finishes at the goal line ``goal_after_m`` past the last cone.

Guaranteed passable: every cone leaves a free gap of at least ``min_gap_m`` on
its passing side (> the robot's diameter), and the polyline start -> the middle
of every gap -> the goal keeps at least ``robot_radius_m + clearance_margin_m``
from every obstacle, so a collision-free path exists (the skid-steer robot can
also turn on the spot). A draw that violates either is redrawn; when
``max_attempts`` draws all fail, :func:`generate_track` raises a ConfigError
naming the config key that kept failing.

Training and test tracks must come from disjoint seed sets
(:func:`check_disjoint`): a model is never tested on a track it was trained on.
The world's ``route`` is the gap polyline, for viewers only; the simulated
operator plans its own path from the obstacles it sees
(:mod:`lbg_net.sim.operators.driver`).
"""

from __future__ import annotations

from collections import Counter
from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Literal

import numpy as np
import yaml

from lbg_net.bus.config import positive
from lbg_net.errors import ConfigError
from lbg_net.sim.world.obstacles import World, WorldSpec


@dataclass(frozen=True)
class TrackConfig:
    """Random slalom generator (m). Ranges are (low, high), drawn uniformly."""

    cones: int = 4
    first_cone_m: float = 2.0                      # x of the first cone
    spacing_m: tuple[float, float] = (1.7, 2.3)    # x distance between consecutive cones
    lateral_m: tuple[float, float] = (0.15, 0.35)  # |y| of a cone centre
    radius_m: tuple[float, float] = (0.22, 0.3)
    first_side: Literal["left", "right", "random"] = "left"  # side (+y = left) of the first cone
    corridor_half_width_m: float = 1.2
    goal_after_m: float = 1.2                      # goal line past the last cone
    robot_radius_m: float = 0.18
    min_gap_m: float = 0.6                         # free width on each cone's passing side
    clearance_margin_m: float = 0.04               # extra clearance of the certificate path
    max_attempts: int = 200

    def __post_init__(self) -> None:
        if self.cones < 1:
            raise ValueError(f"cones must be >= 1 (got {self.cones})")
        for name in ("spacing_m", "lateral_m", "radius_m"):
            lo, hi = getattr(self, name)
            if not 0 <= lo <= hi:
                raise ConfigError(f"must be a range 0 <= low <= high (got [{lo}, {hi}])", key=name)
        positive("radius_m low", self.radius_m[0])
        positive("spacing_m low", self.spacing_m[0])
        for name in ("first_cone_m", "corridor_half_width_m", "goal_after_m", "robot_radius_m", "min_gap_m"):
            positive(name, getattr(self, name))
        if self.min_gap_m <= 2 * self.robot_radius_m:
            raise ConfigError(f"must exceed the robot's diameter {2 * self.robot_radius_m:g} m "
                              f"(got {self.min_gap_m})", key="min_gap_m")
        widest = self.corridor_half_width_m + self.lateral_m[1] - self.radius_m[0]
        if widest < self.min_gap_m:
            raise ConfigError(f"no cone can leave a {self.min_gap_m} m gap in a corridor of half-width "
                              f"{self.corridor_half_width_m} m (widest possible gap {widest:.2f} m)",
                              key="min_gap_m")
        if self.max_attempts < 1:
            raise ValueError(f"max_attempts must be >= 1 (got {self.max_attempts})")


#: which config key to blame for each way a draw can fail
_BLAME = {"gap": "min_gap_m", "wall": "lateral_m", "path": "spacing_m"}


def _draw(cfg: TrackConfig, rng: np.random.Generator) -> tuple[list[tuple[float, float, float]], str | None]:
    """One random layout: cones and the first constraint it violates (None: none)."""
    h = cfg.corridor_half_width_m
    side = {"left": 1.0, "right": -1.0}.get(cfg.first_side) or float(rng.choice([-1.0, 1.0]))
    x, cones = cfg.first_cone_m, []
    for i in range(cfg.cones):
        if i:
            x += rng.uniform(*cfg.spacing_m)
        a, r = rng.uniform(*cfg.lateral_m), rng.uniform(*cfg.radius_m)
        cones.append((x, side * a, r))
        if a + r > h:
            return cones, "wall"          # the cone pokes through its own wall
        if h + a - r < cfg.min_gap_m:
            return cones, "gap"           # the passing side is too narrow
        side = -side
    return cones, None


def gap_centres(cones: Sequence[tuple[float, float, float]], half_width: float) -> list[tuple[float, float]]:
    """Middle of the free gap on each cone's passing side (the side away from its centre)."""
    out = []
    for x, y, r in cones:
        s = 1.0 if y >= 0 else -1.0
        out.append((x, s * ((abs(y) - r) - half_width) / 2))
    return out


def _spec(cfg: TrackConfig, cones, seed: int) -> WorldSpec:
    h, goal = cfg.corridor_half_width_m, cones[-1][0] + cfg.goal_after_m
    route = [(0.0, 0.0), *gap_centres(cones, h), (goal + 0.5, 0.0), (goal + 2.0, 0.0)]
    return WorldSpec(
        start=(0.0, 0.0, 0.0), goal_x_m=round(goal, 4), robot_radius_m=cfg.robot_radius_m,
        circles=tuple(tuple(round(v, 4) for v in c) for c in cones),
        segments=((-1.0, h, goal + 2.0, h), (-1.0, -h, goal + 2.0, -h)),
        route=tuple(tuple(round(v, 4) for v in p) for p in route),
        name=f"track_{seed}", notes=f"random slalom, lbg_net.sim.world.tracks seed {seed}",
    )


def certificate_clearance(world: World, step_m: float = 0.02) -> float:
    """Least clearance (m) along the world's route polyline up to its goal line."""
    pts = []
    for a, b in zip(world.route[:-1], world.route[1:]):
        n = max(2, int(np.ceil(np.hypot(*(b - a)) / step_m)))
        pts.append(a + np.linspace(0, 1, n)[:, None] * (b - a))
    pts = np.vstack(pts)
    pts = pts[pts[:, 0] <= world.spec.goal_x_m]
    return min(world.clearance(p) for p in pts)


def generate_track(cfg: TrackConfig, seed: int, *, key: str = "tracks") -> WorldSpec:
    """The passable random track of ``seed`` (the same seed always gives the same track).

    ``key`` is where ``cfg`` sits in the user's config, for the error message."""
    rng = np.random.default_rng([int(seed), 0x7AC])
    need = cfg.robot_radius_m + cfg.clearance_margin_m
    failures: Counter[str] = Counter()
    for _ in range(cfg.max_attempts):
        cones, bad = _draw(cfg, rng)
        if bad is None:
            spec = _spec(cfg, cones, seed)
            if certificate_clearance(World(spec)) >= need:
                return spec
            bad = "path"
        failures[bad] += 1
    worst, count = failures.most_common(1)[0]
    raise ConfigError(
        f"could not place {cfg.cones} passable cones in {cfg.max_attempts} draws for track seed {seed} "
        f"({count} draws failed on '{worst}': {dict(failures)}); relax {key}.{_BLAME[worst]}",
        key=f"{key}.{_BLAME[worst]}")


def track_seeds(first: int, count: int) -> list[int]:
    return list(range(int(first), int(first) + int(count)))


def check_disjoint(train: Iterable[int], test: Iterable[int], *, key: str = "track_seed") -> None:
    """Raise ConfigError if a test track seed is also a training track seed."""
    shared = sorted(set(train) & set(test))
    if shared:
        raise ConfigError(f"test tracks {shared[:5]}{'...' if len(shared) > 5 else ''} are also training tracks; "
                          "move the test seeds away from the training seeds", key=key)


def write_world(spec: WorldSpec, path: str | Path) -> Path:
    """Write ``spec`` as a world YAML (loadable by :meth:`World.load`, e.g. for a bus setup)."""
    path = Path(path)
    data = {"name": spec.name, "notes": spec.notes, "start": list(spec.start), "goal_x_m": spec.goal_x_m,
            "robot_radius_m": spec.robot_radius_m, "circles": [list(c) for c in spec.circles],
            "segments": [list(s) for s in spec.segments], "route": [list(p) for p in spec.route]}
    path.write_text(f"# {spec.notes}\n" + yaml.safe_dump(data, sort_keys=False))
    return path
