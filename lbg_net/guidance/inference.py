"""Inference engine: skill models -> similarity, gains and HMM-GMR set-points,
one step per rig every 20 ms on a 0.10 s window (n = 5 samples), past data only.

Zenoh-free, so the inference service, the lock-step simulations of the studies
and the tests all run the same code.

Gains: each gain (``stiffness``, optionally ``damping``) has its own models. For
a set of GMM-HMMs (one per gesture or one skill model) the similarity is
S = max_j log P(O_n | λ_j) (eq. 7/23); for an HCRF it is max_y log P(y | O_n)
(eq. 8/15). S goes through the linear modulation (eq. 10/17/25/26) and a moving
average (3 or 5 points). A non-finite score yields the least-similar gain
(never NaN): see :mod:`lbg_net.control.modulation`.

Set-points: an HMM-GMR per axis (eq. 19-22) returns θ̂, θ̂̇ for steering and
pedal. Its model names its θ and θ̇ features in the file's ``extra`` (the
first θ/θ̇ pair is the axis; further pairs are context that drives the forward
variable — see :mod:`lbg_net.training.drive`).
"""

from __future__ import annotations

import math
from collections.abc import Hashable, Mapping, Sequence
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Literal

import numpy as np

from lbg_net.bus.config import existing_file
from lbg_net.control.filters import MovingAverage
from lbg_net.control.modulation import LinearModulation
from lbg_net.errors import ConfigError, ModelFileError
from lbg_net.guidance.features import FeatureSampler, check_features
from lbg_net.models.hcrf import HCRF, HCRFWindowScorer
from lbg_net.models.hmm import GMMHMM
from lbg_net.models.modelfile import load_model
from lbg_net.models.streaming import StreamingScorer
from lbg_net.models.hmm_gmr import HMMGMR
from lbg_net.models.seds import SEDS


@dataclass(frozen=True)
class ModulationSpec:
    s_min: float
    s_max: float
    k_min: float
    k_max: float

    def build(self) -> LinearModulation:
        return LinearModulation(self.s_min, self.s_max, self.k_min, self.k_max)


@dataclass(frozen=True)
class GainSpec:
    """Models scored on the window (HMM files, or one HCRF file) and their modulation."""

    models: tuple[Path, ...]
    modulation: ModulationSpec
    filter_window: int = 5

    def __post_init__(self) -> None:
        if not self.models:
            raise ValueError("at least one model file is needed")
        for p in self.models:
            existing_file("model", p)
        if self.filter_window < 1:
            raise ValueError("filter_window must be >= 1")


@dataclass(frozen=True)
class SetpointSpec:
    """Per-axis set-point files (``steer``, ``pedal``: θ̂, θ̂̇ of that axis) — HMM-GMR
    (the default) or SEDS (an option: a stable dynamical system per axis, see
    docs/seds.md) — or one HMM-GMR ``policy`` file whose outputs are (θ_s, θ̇_s, θ_p,
    θ̇_p) given its context inputs."""

    steer: Path | None = None
    pedal: Path | None = None
    policy: Path | None = None

    def __post_init__(self) -> None:
        existing_file("steer model", self.steer)
        existing_file("pedal model", self.pedal)
        existing_file("policy model", self.policy)
        if self.policy is not None and (self.steer or self.pedal):
            raise ValueError("give either a policy model or per-axis steer/pedal models")


@dataclass(frozen=True)
class InferenceSpec:
    stiffness: GainSpec
    damping: GainSpec | None = None
    setpoints: SetpointSpec | None = None
    window: int = 5
    rate_hz: float = 50.0
    start_prior: Literal["occupancy", "forward", "model"] = "occupancy"


def zero_gain(spec: InferenceSpec) -> InferenceSpec:
    """The same models and set-points with both gain ranges [0, 0]: guidance that renders nothing."""
    def zero(g):
        return None if g is None else replace(
            g, modulation=replace(g.modulation, k_min=0.0, k_max=0.0))
    return replace(spec, stiffness=zero(spec.stiffness), damping=zero(spec.damping))


@dataclass(frozen=True)
class InferenceOutput:
    model_names: tuple[str, ...]
    scores: tuple[float, ...]
    stiffness: float
    damping: float
    setpoints: dict[str, tuple[float, float]] = field(default_factory=dict)  # axis -> (θ̂, θ̂̇)


class _GainSmoother:
    """The n-point moving average of :class:`lbg_net.control.filters.MovingAverage` (mean of
    the last ``window`` gains; during warm-up of those seen so far; non-finite gains are
    skipped) for many rigs at once: one ring row per rig, so a batch of rigs costs a few
    array operations instead of one filter object call per rig."""

    def __init__(self, window: int):
        MovingAverage(window)  # same validation of the window
        self.window = int(window)
        self._slots: dict[Hashable, int] = {}
        self._free: list[int] = []
        self._ring = np.zeros((0, self.window))
        self._count = np.zeros(0, dtype=np.int64)

    def _slot(self, rig: Hashable) -> int:
        i = self._slots.get(rig)
        if i is None:
            if not self._free:  # grow by doubling
                used = len(self._count)
                self._ring = np.vstack([self._ring, np.zeros((max(used, 4), self.window))])
                self._count = np.concatenate([self._count, np.zeros(max(used, 4), dtype=np.int64)])
                self._free = list(range(len(self._count) - 1, used - 1, -1))
            i = self._slots[rig] = self._free.pop()
            self._ring[i] = 0.0
            self._count[i] = 0
        return i

    def push(self, rigs: Sequence[Hashable], gains: np.ndarray) -> np.ndarray:
        """Add one gain per rig (distinct rigs); return each rig's smoothed gain, (B,)."""
        idx = np.fromiter((self._slot(r) for r in rigs), dtype=np.intp, count=len(rigs))
        ok = np.isfinite(gains)
        upd, new = (idx, gains) if np.all(ok) else (idx[ok], gains[ok])
        self._ring[upd, self._count[upd] % self.window] = new
        self._count[upd] += 1
        seen = np.minimum(self._count[idx], self.window)
        return self._ring[idx].sum(axis=1) / np.maximum(seen, 1)  # 0.0 before any gain

    def push_one(self, rig: Hashable, gain: float) -> float:
        """``push`` for one rig, with scalars (the per-sample path)."""
        i = self._slot(rig)
        count = int(self._count[i])
        if math.isfinite(gain):
            self._ring[i, count % self.window] = gain
            count += 1
            self._count[i] = count
        return float(self._ring[i].sum()) / min(count, self.window) if count else 0.0

    def reset(self, rig: Hashable) -> None:
        i = self._slots.pop(rig, None)
        if i is not None:
            self._free.append(i)


class _GainChannel:
    def __init__(self, spec: GainSpec, window: int, start_prior: str):
        files = [load_model(p) for p in spec.models]
        names = files[0].feature_names
        for f in files[1:]:
            if f.feature_names != names:
                raise ModelFileError(f"{f.path}: feature_names {f.feature_names} differ from {files[0].path}'s {names}")
        check_features(names, where=f"{files[0].path}: feature_names")
        self.feature_names = tuple(names)
        self.names = tuple(Path(f.path).stem for f in files)
        kinds = {type(f.model) for f in files}
        if kinds == {HCRF}:
            if len(files) != 1:
                raise ConfigError("give one HCRF file per gain (its labels are the classes)")
            self._hcrf = HCRFWindowScorer(files[0].model, window)
            self._hmm = None
            self.names = tuple(str(c) for c in files[0].model.classes_)
        elif kinds == {GMMHMM}:
            self._hmm = StreamingScorer([f.model for f in files], window=window, start_prior=start_prior)
            self._hcrf = None
        else:
            raise ModelFileError(f"{files[0].path}: a gain needs GMM-HMM files or one HCRF file, got "
                                 f"{sorted(k.__name__ for k in kinds)}")
        self.modulation = spec.modulation.build()
        self._smoother = _GainSmoother(spec.filter_window)

    def step(self, rig: Hashable, x: np.ndarray) -> tuple[np.ndarray, float]:
        scores = self._hmm.push(rig, x) if self._hmm is not None else self._hcrf.push(rig, x)
        finite = scores[np.isfinite(scores)]
        s = float(finite.max()) if finite.size else -np.inf  # -inf -> least-similar gain
        return scores, self._smoother.push_one(rig, self.modulation(s))

    def step_many(self, rigs: Sequence[Hashable], X: np.ndarray) -> tuple[np.ndarray, list[float]]:
        """``step`` for several rigs at once: X (B, n_features) -> scores (B, n_models), gains."""
        if self._hmm is not None:
            scores = self._hmm.push_many(rigs, X)
        else:
            scores = np.array([self._hcrf.push(rig, x) for rig, x in zip(rigs, X)])
        best = np.where(np.isfinite(scores), scores, -np.inf).max(axis=1)  # -inf -> least similar
        return scores, self._smoother.push(rigs, self.modulation(best)).tolist()

    def reset(self, rig: Hashable) -> None:
        (self._hmm or self._hcrf).reset(rig)
        self._smoother.reset(rig)


def setpoint_channel(path: Path, axis: str, period_s: float):
    """The set-point channel of a model file: HMM-GMR (the default), or SEDS."""
    mf = load_model(path)
    if isinstance(mf.model, SEDS):
        if axis == "policy":
            raise ModelFileError(f"{path}: a SEDS model gives one axis' set-point, not a policy")
        return _SedsChannel(path, mf, axis, period_s)
    if not isinstance(mf.model, HMMGMR):
        raise ModelFileError(f"{path}: kind {mf.kind!r}, a set-point model must be hmm_gmr or seds")
    return _SetpointChannel(path, mf, axis)


class _SedsChannel:
    """SEDS set-points (thesis ch. 4.3.1: a stable dynamical system that converges to the
    desired angle from any start): the desired rate at the operator's angle,
    θ̂̇ = f(θ), and the point the system moves to in one inference period,
    θ̂ = θ + Δt f(θ). Stateless, so rigs batch into one predict."""

    def __init__(self, path: Path, mf, axis: str, period_s: float):
        if mf.model.attractor_.shape != (1,):
            raise ModelFileError(f"{path}: a SEDS set-point model is one axis (d = 1), "
                                 f"got d = {mf.model.attractor_.shape[0]}")
        check_features(mf.feature_names, where=f"{path}: feature_names")
        self.axis, self.seds, self.period_s = axis, mf.model, period_s
        self.feature_names = tuple(mf.feature_names)
        self.theta_dims = [0]  # features: the position, then the velocity (not needed here)

    def step(self, rig: Hashable, x: np.ndarray) -> dict[str, tuple[float, float]]:
        return self.step_many([rig], x[None, :])[0]

    def step_many(self, rigs: Sequence[Hashable], X: np.ndarray) -> list[dict[str, tuple[float, float]]]:
        theta = X[:, self.theta_dims]
        rate = self.seds.predict(theta)
        ahead = theta + self.period_s * rate
        return [{self.axis: (float(a[0]), float(r[0]))} for a, r in zip(ahead, rate)]

    def reset(self, rig: Hashable) -> None:
        """Nothing to reset: the set-point depends on the current angle only."""


class _SetpointChannel:
    def __init__(self, path: Path, mf, axis: str):
        self.axis = axis
        check_features(mf.feature_names, where=f"{path}: feature_names")
        self.gmr = mf.model
        self.feature_names = tuple(mf.feature_names)

    def step(self, rig: Hashable, x: np.ndarray) -> dict[str, tuple[float, float]]:
        g = self.gmr
        theta_hat, theta_dot_hat = g.step(rig, x[g.theta_dims], x[g.theta_dot_dims])
        return self._named(theta_hat.tolist(), theta_dot_hat.tolist())

    def step_many(self, rigs: Sequence[Hashable], X: np.ndarray) -> list[dict[str, tuple[float, float]]]:
        """``step`` for several rigs at once: X (B, n_features) -> one set-point dict per rig."""
        g = self.gmr
        theta_hat, theta_dot_hat = g.step_many(rigs, X[:, g.theta_dims], X[:, g.theta_dot_dims])
        return [self._named(a, b) for a, b in zip(theta_hat.tolist(), theta_dot_hat.tolist())]

    def _named(self, theta_hat: list[float], theta_dot_hat: list[float]) -> dict[str, tuple[float, float]]:
        if self.axis == "policy":  # outputs (θ_s, θ̇_s, θ_p, θ̇_p) conditioned on the context
            return {"steer": (theta_hat[0], theta_hat[1]), "pedal": (theta_hat[2], theta_hat[3])}
        return {self.axis: (theta_hat[0], theta_dot_hat[0])}

    def reset(self, rig: Hashable) -> None:
        self.gmr.reset(rig)


class InferenceEngine:
    """All models of one setup; ``step(rig, latest)`` once per period per rig."""

    def __init__(self, spec: InferenceSpec):
        self.spec = spec
        self.gains = {"stiffness": _GainChannel(spec.stiffness, spec.window, spec.start_prior)}
        if spec.damping is not None:
            self.gains["damping"] = _GainChannel(spec.damping, spec.window, spec.start_prior)
        self.setpoints: dict[str, _SetpointChannel] = {}
        if spec.setpoints is not None:
            for axis in ("steer", "pedal", "policy"):
                path = getattr(spec.setpoints, axis)
                if path is not None:
                    self.setpoints[axis] = setpoint_channel(path, axis, 1.0 / spec.rate_hz)
        channels = list(self.gains.values()) + list(self.setpoints.values())
        self.feature_names = tuple(dict.fromkeys(n for c in channels for n in c.feature_names))
        self._index = {id(c): np.array([self.feature_names.index(n) for n in c.feature_names]) for c in channels}
        self._score_names = {g: [f"{g}:{n}" for n in ch.names] for g, ch in self.gains.items()}
        self._samplers: dict[Hashable, FeatureSampler] = {}
        self.period_s = 1.0 / spec.rate_hz

    @property
    def sources(self) -> list[str]:
        return FeatureSampler(self.feature_names).sources

    def step(self, rig: Hashable, latest: dict[str, object]) -> InferenceOutput | None:
        sampler = self._samplers.get(rig)
        if sampler is None:
            sampler = self._samplers[rig] = FeatureSampler(self.feature_names, self.period_s)
        x = sampler.sample(latest)
        if x is None:
            return None
        per_gain = {g: ch.step(rig, x[self._index[id(ch)]]) for g, ch in self.gains.items()}
        return self._output(rig, x, {g: (s.tolist(), k) for g, (s, k) in per_gain.items()})

    def step_many(self, latest: Mapping[Hashable, dict[str, object]]) -> dict[Hashable, InferenceOutput | None]:
        """``step`` for every rig in ``latest`` (rig -> its latest messages), with the HMM
        similarity and the HMM-GMR set-points of all rigs computed in one vectorised step
        per model. Equal to calling ``step`` for each rig in turn (up to rounding)."""
        out: dict[Hashable, InferenceOutput | None] = {}
        rigs, xs = [], []
        for rig, msgs in latest.items():
            sampler = self._samplers.get(rig)
            if sampler is None:
                sampler = self._samplers[rig] = FeatureSampler(self.feature_names, self.period_s)
            x = sampler.sample(msgs)
            out[rig] = None
            if x is not None:
                rigs.append(rig)
                xs.append(x)
        if not rigs:
            return out
        X = np.array(xs)
        per_gain = {}
        for g, ch in self.gains.items():
            scores, gains = ch.step_many(rigs, X[:, self._index[id(ch)]])
            per_gain[g] = (scores.tolist(), gains)
        per_axis = [ch.step_many(rigs, X[:, self._index[id(ch)]]) for ch in self.setpoints.values()]
        for b, (rig, x) in enumerate(zip(rigs, xs)):
            sp: dict[str, tuple[float, float]] = {}
            for axis_sp in per_axis:
                sp.update(axis_sp[b])
            out[rig] = self._output(rig, x, {g: (s[b], k[b]) for g, (s, k) in per_gain.items()}, sp)
        return out

    def _output(self, rig: Hashable, x: np.ndarray, per_gain: dict[str, tuple[list[float], float]],
                setpoints: dict[str, tuple[float, float]] | None = None) -> InferenceOutput:
        """One rig's output from its gain channels' (scores, gain); runs the set-point models
        unless their ``setpoints`` are given (the batched path)."""
        names: list[str] = []
        scores: list[float] = []
        gains = {"stiffness": 0.0, "damping": 0.0}
        for gname, (s, g) in per_gain.items():
            names += self._score_names[gname]
            scores += s
            gains[gname] = g
        sp = setpoints
        if sp is None:
            sp = {}
            for ch in self.setpoints.values():
                sp.update(ch.step(rig, x[self._index[id(ch)]]))
        return InferenceOutput(tuple(names), tuple(scores), gains["stiffness"], gains["damping"], sp)

    def reset(self, rig: Hashable) -> None:
        """Forget a rig's window (its inputs went stale): the next window starts afresh."""
        for ch in list(self.gains.values()) + list(self.setpoints.values()):
            ch.reset(rig)
        self._samplers.pop(rig, None)
