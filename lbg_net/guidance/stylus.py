"""Stylus path guidance (chapter 2): inference output + tool position -> one
:class:`~lbg_net.bus.messages.StylusImpedanceCommand`, shared by the guidance service
and the lock-step simulation (:mod:`lbg_net.trials.stylus`).

Modes (ch. 2.4.3, 2.5.2):

* ``none`` (NHG): a zero-gain command (the device renders no force);
* ``constant`` (CS-HG): K = ``constant_stiffness`` (118 N/m, the best of the
  thesis's pretest gains);
* ``hmm`` / ``hcrf`` (HMM-HG, HCRF-HG): K = ``out.stiffness``, the gain the
  inference engine already modulated (eq. 10) and filtered (3-point moving
  average) from GS = max_j log P(O | λ_j) (eq. 7) or max_y log P(y | O) (eq. 8).
  Which of the two is decided by the inference spec the engine loaded; the mode
  here only says "learned gain". Missing inference output (the caller passes
  ``None`` when it is stale) means zero gain: no evidence, no force.

The command carries the *local piece* of the reference path around the tool
(:meth:`Polyline.local_piece`): the device finds the closest point x_d on it at
its 1 kHz servo rate and renders f = -K (x - x_d) - B ẋ (eq. 9 plus damping).
The piece spans ``segments_before`` segments behind and ``segments_after``
ahead of the closest segment, so it still holds x_d while the command is valid
(``valid_for_s`` = 0.1 s: a few mm of travel).

Every gain and the force limit end in the device limits (:class:`StylusLimits`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Literal

import numpy as np

from lbg_net.control.limits import StylusLimits
from lbg_net.control.modulation import CS_HG_STIFFNESS_N_PER_M
from lbg_net.control.paths import Polyline
from lbg_net.errors import ConfigError
from lbg_net.guidance.inference import InferenceOutput
from lbg_net.bus.messages import MAX_PATH_POINTS, StylusImpedanceCommand, StylusState

Mode = Literal["none", "constant", "hmm", "hcrf"]
LEARNED_MODES = ("hmm", "hcrf")


@dataclass(frozen=True)
class ReferencePathConfig:
    """Where the reference path comes from: a task of :mod:`lbg_net.sim.operators.stylus`
    (``task``) or a file (``file``: ``.npy`` array (n, 3) or ``.csv`` of x,y,z rows, m).

    ``side_m``/``center_m``: the square task; ``task_seed``: the peg route
    (None = the default route). ``reverse``: trace it backwards."""

    task: Literal["square", "peg"] | None = "square"
    file: Path | None = None
    side_m: float = 0.10
    center_m: tuple[float, float, float] = (0.0, 0.0, 0.0)
    task_seed: int | None = None
    reverse: bool = False

    def __post_init__(self) -> None:
        if (self.task is None) == (self.file is None):
            raise ValueError("give exactly one of task or file for the reference path")
        if self.file is not None:
            if self.file.suffix not in (".npy", ".csv"):
                raise ValueError(f"path file must be .npy or .csv (got {self.file.name})")
            if not self.file.is_file():
                raise ValueError(f"path file not found: {self.file}")
        if not self.side_m > 0:
            raise ValueError(f"side_m must be > 0 (got {self.side_m})")

    def points(self) -> np.ndarray:
        """(n, 3) vertices of the path, m."""
        if self.file is not None:
            pts = load_path_file(self.file)
        else:
            from lbg_net.sim.operators.stylus import peg_task, square_task

            task = (
                square_task(self.side_m, self.center_m)
                if self.task == "square"
                else peg_task(self.task_seed)
            )
            pts = task.points
        return pts[::-1].copy() if self.reverse else pts


def load_path_file(path: Path) -> np.ndarray:
    """A polyline (n, 3) from ``.npy`` or ``.csv`` (comma separated x, y, z per row; a
    non-numeric first row is a header). ConfigError naming the file if it is not one."""
    try:
        if path.suffix == ".npy":
            pts = np.load(path, allow_pickle=False)
        else:
            text = path.read_text().strip().splitlines()
            rows = [r for r in text if r.strip()]
            try:
                float(rows[0].split(",")[0])
            except (ValueError, IndexError):
                rows = rows[1:]
            pts = np.array([[float(v) for v in r.split(",")] for r in rows])
    except (OSError, ValueError) as exc:
        raise ConfigError(f"unreadable path file ({exc})", file=str(path)) from None
    pts = np.asarray(pts, dtype=float)
    if pts.ndim != 2 or pts.shape[1] != 3 or pts.shape[0] < 1 or not np.all(np.isfinite(pts)):
        raise ConfigError(
            f"expected finite (n, 3) points in m, got shape {pts.shape}", file=str(path)
        )
    return pts


@dataclass(frozen=True)
class StylusGuidanceConfig:
    mode: Mode = "none"
    constant_stiffness: float = CS_HG_STIFFNESS_N_PER_M  # N/m (CS-HG)
    damping: float = 0.0  # N·s/m, in every guided mode
    force_limit: float = 3.3  # N (Phantom Omni peak)
    valid_for_s: float = 0.1
    path: ReferencePathConfig = ReferencePathConfig()
    segments_before: int = 1
    segments_after: int = 3
    limits: StylusLimits = field(default_factory=StylusLimits)

    def __post_init__(self) -> None:
        for name in ("constant_stiffness", "damping", "force_limit"):
            v = getattr(self, name)
            if not (math.isfinite(v) and v >= 0):
                raise ValueError(f"{name} must be a finite number >= 0 (got {v})")
        if not self.valid_for_s > 0:
            raise ValueError(f"valid_for_s must be > 0 (got {self.valid_for_s})")
        if self.segments_before < 0 or self.segments_after < 0:
            raise ValueError("segments_before and segments_after must be >= 0")
        if self.segments_before + self.segments_after + 2 > MAX_PATH_POINTS:
            raise ValueError(f"a path piece holds at most {MAX_PATH_POINTS} points")


class StylusGuidance:
    """One command per control cycle (50 Hz); see the module docstring."""

    def __init__(self, cfg: StylusGuidanceConfig, path_points: np.ndarray | None = None):
        """``path_points`` (n, 3) overrides ``cfg.path`` (the simulation passes its task's path)."""
        self.cfg = cfg
        self.path = Polyline(cfg.path.points() if path_points is None else path_points)
        if self.path.dim != 3:
            raise ConfigError(f"the reference path must be 3-D (got {self.path.dim}-D)", key="path")
        lim = cfg.limits
        self._damping = lim.clamp_damping(cfg.damping)
        self._force_limit = min(cfg.force_limit, lim.force_peak)
        self._constant = lim.clamp_stiffness(cfg.constant_stiffness)

    def stiffness(self, out: InferenceOutput | None) -> float:
        """K (N/m) for this cycle, within the device limits; never NaN."""
        mode = self.cfg.mode
        if mode == "none":
            return 0.0
        if mode == "constant":
            return self._constant
        return 0.0 if out is None else self.cfg.limits.clamp_stiffness(out.stiffness)

    def piece(self, position_m: np.ndarray) -> np.ndarray:
        """Vertices (k, 3) of the path around the tool at ``position_m``."""
        c = self.cfg
        return self.path.local_piece(position_m, c.segments_before, c.segments_after)

    def command(
        self, now: float, seq: int, out: InferenceOutput | None, stylus: StylusState | None
    ) -> StylusImpedanceCommand | None:
        """The command for this cycle; None without a (finite) tool position, since the
        path piece cannot be placed (the device's last command then expires)."""
        if stylus is None:
            return None
        x = np.asarray(stylus.position_m, dtype=float)
        if x.shape != (3,) or not np.all(np.isfinite(x)):
            return None
        k = self.stiffness(out)
        guided = k > 0.0
        return StylusImpedanceCommand(
            seq=seq,
            stamp_s=now,
            stiffness=k,
            damping=self._damping if guided else 0.0,
            force_limit=self._force_limit if guided else 0.0,
            valid_until_s=now + self.cfg.valid_for_s,
            path_m=tuple(self.piece(x).reshape(-1).tolist()),
        )
