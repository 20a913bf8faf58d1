"""Named features of a rig's state, sampled from the latest bus messages.

Skill models name their features in their model files; the inference service
builds each model's observation vector from these names, so a model trained on
``[steer, steer_rate, pedal, pedal_rate, distance, angle, x, y]`` is fed exactly
that, and a mismatch is an error at start, not a silent misuse.

Sources (SI units):

=========================  ============================================  ==========
wheel  (WheelPedalState)   steer, steer_rate, pedal, pedal_rate           rad, rad/s
robot  (RobotState)        x, y, heading, speed, vx, vy, angular          m, m/s, rad/s
echo   (UltrasonicReading) distance (range when invalid), angle (0 then)  m, rad
stylus (StylusState)       px, py, pz, vx_s, vy_s, vz_s, ax_s, ay_s, az_s m, m/s, m/s²
=========================  ============================================  ==========

Stylus acceleration is the difference of consecutive velocity samples over the
sampling period (past data only, as every feature here).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from lbg_net.errors import ConfigError
from lbg_net.bus.messages import ROBOT_STATE, STYLUS_STATE, ULTRASONIC, WHEEL_STATE, Topic

SOURCE_TOPICS: dict[str, Topic] = {"wheel": WHEEL_STATE, "robot": ROBOT_STATE, "echo": ULTRASONIC, "stylus": STYLUS_STATE}

FEATURES: dict[str, tuple[str, str]] = {
    # name: (source, unit)
    "steer": ("wheel", "rad"), "steer_rate": ("wheel", "rad/s"),
    "pedal": ("wheel", "rad"), "pedal_rate": ("wheel", "rad/s"),
    "x": ("robot", "m"), "y": ("robot", "m"), "heading": ("robot", "rad"),
    "speed": ("robot", "m/s"), "vx": ("robot", "m/s"), "vy": ("robot", "m/s"),
    "angular": ("robot", "rad/s"),
    "distance": ("echo", "m"), "angle": ("echo", "rad"),
    "px": ("stylus", "m"), "py": ("stylus", "m"), "pz": ("stylus", "m"),
    "vx_s": ("stylus", "m/s"), "vy_s": ("stylus", "m/s"), "vz_s": ("stylus", "m/s"),
    "ax_s": ("stylus", "m/s^2"), "ay_s": ("stylus", "m/s^2"), "az_s": ("stylus", "m/s^2"),
}


def _wheel(msg) -> tuple[float, ...]:
    return msg.steer_rad, msg.steer_rate_rad_s, msg.pedal_rad, msg.pedal_rate_rad_s


def _robot(msg) -> tuple[float, ...]:
    c, s = math.cos(msg.heading_rad), math.sin(msg.heading_rad)
    v = msg.linear_m_s
    return msg.x_m, msg.y_m, msg.heading_rad, abs(v), v * c, v * s, msg.angular_rad_s


def _echo(msg) -> tuple[float, ...]:
    return (msg.distance_m, msg.angle_rad) if msg.valid else (msg.range_m, 0.0)


def _stylus(msg) -> tuple[float, ...]:
    return (*msg.position_m, *msg.velocity_m_s)


# each reader returns its source's features in FEATURES' order (the accelerations, derived
# from consecutive samples, excepted)
_READERS = {"wheel": _wheel, "robot": _robot, "echo": _echo, "stylus": _stylus}
_ACCEL = {"ax_s": "vx_s", "ay_s": "vy_s", "az_s": "vz_s"}
_FIELDS = {src: tuple(n for n, (s, _) in FEATURES.items() if s == src and n not in _ACCEL) for src in _READERS}


def check_features(names: Sequence[str], where: str = "") -> None:
    unknown = [n for n in names if n not in FEATURES]
    if unknown:
        raise ConfigError(f"unknown feature {unknown[0]!r} (known: {', '.join(FEATURES)})", key=where or None)


def sources_of(names: Sequence[str]) -> list[str]:
    check_features(names)
    return sorted({FEATURES[n][0] for n in names})


@dataclass
class FeatureSampler:
    """Builds the vector ``names`` from the latest message of each source.

    One sampler per rig (it keeps the last stylus velocity for the acceleration)."""

    names: tuple[str, ...]
    period_s: float = 0.02

    def __post_init__(self) -> None:
        check_features(self.names)
        self.sources = sources_of(self.names)
        # the readouts of the needed sources, concatenated, then the stylus accelerations
        self._plan = [(src, _READERS[src]) for src in self.sources]
        columns = [n for src in self.sources for n in _FIELDS[src]]
        self._velocity = [columns.index(v) for v in _ACCEL.values()] if "stylus" in self.sources else None
        if self._velocity is not None:
            columns += list(_ACCEL)
        self._take = [columns.index(n) for n in self.names]
        self._last_v: list[float] | None = None

    def sample(self, latest: dict[str, object]) -> np.ndarray | None:
        """``latest``: source name -> message. None if a needed source is missing."""
        values: list[float] = []
        for src, read in self._plan:
            msg = latest.get(src)
            if msg is None:
                return None
            values += read(msg)
        if self._velocity is not None:
            v = [values[i] for i in self._velocity]
            last = self._last_v
            values += [0.0, 0.0, 0.0] if last is None else [(a - b) / self.period_s for a, b in zip(v, last)]
            self._last_v = v
        return np.array([values[i] for i in self._take])

    def reset(self) -> None:
        self._last_v = None
