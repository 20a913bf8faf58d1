"""Simulated surgeons drilling the phantom along a planned path (chapter 3 study).

The operator is a hand coupled to the drill by a compliant arm; the drill is the
haptic device's tool, a mass-damper driven by every force acting on it (eq. 12
with the dynamics of eq. 3):

    f_H + f_LbG + f_HR = M x'' + D x',   f_H = K_a (h - x) + B_a (h' - x') + tremor

``f_HR + f_LbG`` (+ vibration, clamped to the Phantom's 3.3 N) comes from
:meth:`DrillingSim.step`; the tool is :class:`~lbg_net.sim.world.stylus.StylusPlant`
(exact zero-order-hold integration of eq. 3) with its workspace set to the
volume box.  Everything runs at 1 kHz.

The hand target ``h`` is where the surgeon *means* the tip to be:

* it advances along the planned path at a feed rate that varies (an
  Ornstein-Uhlenbeck factor) and stops during hesitations (pauses to look at
  the X-rays);
* it never runs more than ``push_n / K_a`` ahead of the tip along the path, so
  the axial force a surgeon applies against hard bone is at most ``push_n``;
* it is offset sideways by an entry misalignment that grows with depth and by a
  slow lateral wander (OU), both perpendicular to the path;
* the surgeon watches the tip against the reference trajectory on the X-ray
  views and steers the hand back by ``steer_gain`` times the tip's lateral
  deviation -- as it was ``reaction_delay_s`` ago: perception and reaction are
  late, and the lead limit above works on that late tip position too.

The surgeon knows the planned path (the reference trajectory and the X-ray views
are on screen) and its own hand; nothing else.  The operator reads neither the
guidance mode, nor the study condition, nor the layer under the tip: the guidance
force acts on the tool only, and the hand feels it -- and yields to it -- through
the arm impedance ``K_a``, ``B_a``.  The layer in contact is recorded per sample
for training and scoring the skill models (the thesis segmented its recordings
afterwards); it never feeds back into the trial.

Experts feed faster and steadier, push gently, tremble less and stay on the
path; residents are slower and hesitant, push harder (more heat), tremble more,
wander and enter misaligned.  Each subject's skill is drawn once from a
per-level :class:`SkillDistribution` (lognormal spread around the level's
mean), each trial then has its own random noise -- all from one seed.

The trial is recorded at 50 Hz (the skill models' rate): block means of the
1 kHz feature vectors (position, velocity, acceleration, rendering force), so
the downsampled velocity is exactly displacement / 20 ms, plus the dominant
layer in contact per block (the HCRF label) and the mean temperature.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields, replace
from typing import Protocol

import numpy as np
from scipy.signal import lfilter

from lbg_net.sim.world.stylus import SimStylusParams, StylusPlant
from lbg_net.sim.drilling.phantom import FemurGeometry, make_femur_phantom
from lbg_net.sim.drilling.sim import DrillingConfig, DrillingSim
from lbg_net.sim.drilling.thermal import NecrosisEvent
from lbg_net.sim.drilling.volume import BoneVolume, Layer

RATE_HZ = 1000.0
RECORD_HZ = 50.0
DRILL_RPM = 1000.0
FEATURE_NAMES = ("x", "y", "z", "vx", "vy", "vz", "ax", "ay", "az", "fx", "fy", "fz")
FEATURE_UNITS = ("m",) * 3 + ("m/s",) * 3 + ("m/s^2",) * 3 + ("N",) * 3
TREMOR_HZ = 9.0          # physiological tremor band centre
TREMOR_DAMPING = 0.25    # damping ratio of the tremor resonator (bandwidth ~ 4 Hz)
STEER_GAIN_MAX = 0.9     # drawn steering gains stay below 1 (a stable delayed correction)


@dataclass(frozen=True)
class OperatorSkill:
    """One surgeon's drilling style.

    Attributes
    ----------
    feed_mm_s : intended feed rate along the path (mm/s).
    feed_variability : relative std-dev of the feed rate (OU factor, time constant ``feed_tau_s``).
    push_n : largest axial hand force against the bone (N): the hand leads the tip by at most
        ``push_n / arm_stiffness_n_m``.
    tremor_n : std-dev of the hand tremor force per axis (N), band around 9 Hz.
    drift_mm : std-dev of the slow lateral wander of the intended path (mm, OU, ``drift_tau_s``).
    misalign_deg : entry direction error (deg); the lateral offset grows with depth.
    hesitation_per_s : rate of pauses (1/s, Poisson); each lasts ``hesitation_s`` on average.
    arm_stiffness_n_m, arm_damping_ns_m : compliant hand-arm coupling K_a, B_a.
    reaction_delay_s : how late the surgeon perceives where the tip is (s).
    steer_gain : fraction of the perceived lateral deviation the hand steers back, in [0, 1).
    """

    feed_mm_s: float
    feed_variability: float
    feed_tau_s: float
    push_n: float
    tremor_n: float
    drift_mm: float
    drift_tau_s: float
    misalign_deg: float
    hesitation_per_s: float
    hesitation_s: float
    arm_stiffness_n_m: float
    arm_damping_ns_m: float
    reaction_delay_s: float = 0.15
    steer_gain: float = 0.0

    def __post_init__(self) -> None:
        for f in fields(self):
            v = getattr(self, f.name)
            if not (math.isfinite(v) and v >= 0):
                raise ValueError(f"{f.name} must be finite and >= 0 (got {v!r})")
        if not self.steer_gain < 1.0:  # a delayed correction of gain >= 1 would not converge
            raise ValueError(f"steer_gain must be < 1 (got {self.steer_gain!r})")
        for name in ("feed_mm_s", "feed_tau_s", "drift_tau_s", "arm_stiffness_n_m",
                     "arm_damping_ns_m", "hesitation_s"):
            if getattr(self, name) <= 0:
                raise ValueError(f"{name} must be > 0")


EXPERT_SKILL = OperatorSkill(
    feed_mm_s=2.2, feed_variability=0.10, feed_tau_s=1.5, push_n=0.45, tremor_n=0.015,
    drift_mm=0.25, drift_tau_s=2.0, misalign_deg=1.0, hesitation_per_s=0.02, hesitation_s=0.6,
    arm_stiffness_n_m=300.0, arm_damping_ns_m=8.0, reaction_delay_s=0.15, steer_gain=0.5)
RESIDENT_SKILL = OperatorSkill(
    feed_mm_s=1.6, feed_variability=0.45, feed_tau_s=1.0, push_n=0.9, tremor_n=0.05,
    drift_mm=0.9, drift_tau_s=2.0, misalign_deg=4.0, hesitation_per_s=0.12, hesitation_s=1.0,
    arm_stiffness_n_m=200.0, arm_damping_ns_m=5.0, reaction_delay_s=0.2, steer_gain=0.25)


@dataclass(frozen=True)
class SkillDistribution:
    """Skill of a population: every parameter is ``mean * exp(N(0, spread))`` per subject."""

    mean: OperatorSkill
    spread: float = 0.15

    def draw(self, rng: np.random.Generator) -> OperatorSkill:
        values = {f.name: getattr(self.mean, f.name) * math.exp(rng.normal(0.0, self.spread))
                  for f in fields(self.mean)}
        values["steer_gain"] = min(values["steer_gain"], STEER_GAIN_MAX)
        return replace(self.mean, **values)


SKILL_LEVELS: dict[str, SkillDistribution] = {
    "expert": SkillDistribution(EXPERT_SKILL),
    "resident": SkillDistribution(RESIDENT_SKILL),
}


def planned_path(geometry: FemurGeometry, kind: str = "head") -> np.ndarray:
    """Planned drill path (2, 3) in the phantom, entry point first (m).

    * ``"head"``: from 2.6 mm lateral of the head surface straight to the necrosis
      centre (14 mm): none -> cortical -> cancellous -> necrosis; short, for tests.
    * ``"shallow"``: from 2 mm lateral of the head surface to 2 mm inside the necrosis
      (11 mm, same layers as ``"head"``): the quickest, for CI;
    * ``"core"``: a core-decompression-like path from outside the shaft wall up through
      the marrow cavity into the necrosis centre (about 45 mm): every layer.
    """
    target = np.asarray(geometry.necrosis_centre, dtype=float)
    if kind == "head":
        entry = target.copy()
        entry[0] = geometry.head_centre[0] + geometry.head_radius + 0.002  # 2 mm lateral of the head
        return np.array([entry, target])
    if kind == "shallow":
        entry, end = target.copy(), target.copy()
        entry[0] = geometry.head_centre[0] + geometry.head_radius + 0.002
        end[0] = target[0] + geometry.necrosis_radius - 0.002
        return np.array([entry, end])
    if kind == "core":
        ax, ay = geometry.shaft_axis_xy
        # through the marrow 1.5 mm below its top, 4.5 mm from the shaft axis
        via = np.array([ax - 0.0045, ay, geometry.marrow_z[1] - 0.0015])
        direction = (via - target) / np.linalg.norm(via - target)
        # entry 2 mm outside the shaft wall (solve |xy(target + t d) - axis| = R + 2 mm)
        rel = target[:2] - np.array([ax, ay])
        d2 = direction[:2]
        radius = geometry.shaft_radius + 0.002
        a, b, c = d2 @ d2, 2 * rel @ d2, rel @ rel - radius**2
        t = (-b + math.sqrt(b * b - 4 * a * c)) / (2 * a)
        return np.array([target + t * direction, target])
    raise ValueError(f"unknown path kind {kind!r} (head, shallow, core)")


def drilling_world(spacing_m: float = 0.5e-3, cortical_thickness_m: float = 0.003, path: str = "core",
                   noise_std: float = 20.0, seed: int = 0) -> tuple[BoneVolume, np.ndarray]:
    """The femur phantom (voxel size, cortical shell, CT-like noise) and a planned path in it."""
    geometry = replace(FemurGeometry(), cortical_thickness=cortical_thickness_m)
    volume, geometry = make_femur_phantom(spacing_m, geometry=geometry, noise_std=noise_std, random_state=seed)
    return volume, planned_path(geometry, path)


class GainSource(Protocol):
    """Guidance gain schedule, updated at the skill models' rate (50 Hz).

    It sees what a real system sees -- the tool's motion and the rendered force
    (the 12 features) -- and nothing of the simulator's ground truth.
    """

    def reset(self) -> None: ...

    def update(self, features: np.ndarray) -> float:
        """Gain K (N/m) for the next 20 ms from the newest 50 Hz sample (12,)."""
        ...


class TrueLayerGainSource(Protocol):
    """A gain schedule told the true layer under the tip: a simulation-only ablation.

    A real system has no such signal; :func:`run_trial` hands the layer over only
    to an object that declares ``reads_true_layer = True``.
    """

    reads_true_layer: bool

    def reset(self) -> None: ...

    def update_with_true_layer(self, features: np.ndarray, layer: Layer) -> float: ...


@dataclass(frozen=True)
class DrillTrialSetup:
    """How one trial is run (the same for every subject and condition).

    Attributes
    ----------
    max_time_s : the trial stops here if the target is not reached (``completed`` False).
    drill_rpm : drill speed (rev/min).
    config : simulator parameters (None: :class:`DrillingConfig` defaults).
    rate_hz : haptic loop rate (thesis: 1000 Hz).
    record_hz : recording and skill-model rate (50 Hz).
    target_tolerance_m : done when the tip's projection on the path is within this of its end.
    """

    max_time_s: float = 120.0
    drill_rpm: float = DRILL_RPM
    config: DrillingConfig | None = None
    rate_hz: float = RATE_HZ
    record_hz: float = RECORD_HZ
    target_tolerance_m: float = 0.5e-3

    def __post_init__(self) -> None:
        for name in ("max_time_s", "rate_hz", "record_hz"):
            v = getattr(self, name)
            if not (math.isfinite(v) and v > 0):
                raise ValueError(f"DrillTrialSetup.{name} must be finite and > 0 (got {v!r})")
        for name in ("drill_rpm", "target_tolerance_m"):
            v = getattr(self, name)
            if not (math.isfinite(v) and v >= 0):
                raise ValueError(f"DrillTrialSetup.{name} must be finite and >= 0 (got {v!r})")
        ratio = self.rate_hz / self.record_hz
        if ratio < 1 or abs(ratio - round(ratio)) > 1e-9:
            raise ValueError(f"DrillTrialSetup.rate_hz ({self.rate_hz}) must be a whole multiple of "
                             f"record_hz ({self.record_hz})")


@dataclass
class DrillTrial:
    """One recorded trial, sampled at 50 Hz (N samples).

    Attributes
    ----------
    t : (N,) s; features : (N, 12) position, velocity, acceleration, rendering force;
    labels : (N,) int Layer in contact; temperature : (N,) deg C; gain : (N,) N/m;
    guidance_n : (N,) mean |f_LbG| (N); completed : reached the target before the time limit;
    completion_time_s; necrosis_events; planned : (2, 3) path; skill : the operator's skill.
    """

    t: np.ndarray
    features: np.ndarray
    labels: np.ndarray
    temperature: np.ndarray
    gain: np.ndarray
    guidance_n: np.ndarray
    completed: bool
    completion_time_s: float
    necrosis_events: tuple[NecrosisEvent, ...]
    planned: np.ndarray
    skill: OperatorSkill
    removed_mass_kg: float
    drilled_volume: BoneVolume | None = None

    @property
    def position(self) -> np.ndarray:
        return self.features[:, 0:3]

    @property
    def in_bone(self) -> np.ndarray:
        """Samples from the first contact on (the drilled part of the trial)."""
        hit = np.flatnonzero(self.labels != Layer.NONE)
        mask = np.zeros(len(self.labels), dtype=bool)
        if hit.size:
            mask[hit[0]:] = True
        return mask


def _ou(rng: np.random.Generator, n: int, dt: float, tau: float, std: float, dim: int) -> np.ndarray:
    """Stationary Ornstein-Uhlenbeck samples (n, dim), exact discretisation."""
    if std == 0:
        return np.zeros((n, dim))
    a = math.exp(-dt / tau)
    e = rng.standard_normal((n, dim)) * std * math.sqrt(1 - a * a)
    e[0] = rng.standard_normal(dim) * std
    return lfilter([1.0], [1.0, -a], e, axis=0)


def _tremor(rng: np.random.Generator, n: int, dt: float, std: float) -> np.ndarray:
    """Band-limited tremor force (n, 3): white noise through a resonator at TREMOR_HZ."""
    if std == 0:
        return np.zeros((n, 3))
    w = 2 * math.pi * TREMOR_HZ * dt
    r = math.exp(-TREMOR_DAMPING * w)
    a1, a2 = 2 * r * math.cos(w * math.sqrt(1 - TREMOR_DAMPING**2)), -r * r
    y = lfilter([1.0], [1.0, -a1, -a2], rng.standard_normal((n + 500, 3)), axis=0)[500:]
    return y * (std / y.std(axis=0).clip(1e-12))


def _hesitation_gate(rng: np.random.Generator, n: int, dt: float, rate: float, mean_s: float) -> np.ndarray:
    """1 while feeding, 0 during pauses (Poisson starts, exponential durations)."""
    gate = np.ones(n)
    k = 0
    while rate > 0:
        k += int(rng.exponential(1.0 / rate) / dt) + 1
        if k >= n:
            break
        length = int(rng.exponential(mean_s) / dt) + 1
        gate[k:k + length] = 0.0
        k += length
    return gate


def _perpendicular_basis(u: np.ndarray) -> np.ndarray:
    """Two unit vectors (2, 3) perpendicular to unit ``u`` and to each other."""
    helper = np.array([0.0, 0.0, 1.0]) if abs(u[2]) < 0.9 else np.array([1.0, 0.0, 0.0])
    e1 = np.cross(u, helper)
    e1 /= np.linalg.norm(e1)
    return np.stack([e1, np.cross(u, e1)])


def run_trial(
    volume: BoneVolume,
    path: np.ndarray,
    skill: OperatorSkill,
    rng: np.random.Generator,
    *,
    guidance: GainSource | TrueLayerGainSource | None = None,
    setup: DrillTrialSetup = DrillTrialSetup(),
    on_step=None,
    keep_volume: bool = False,
) -> DrillTrial:
    """Drill ``path`` in a copy of ``volume`` with one simulated surgeon.

    Parameters
    ----------
    path : (2, 3) straight planned path, entry first, target last (m).
    rng : every random draw of the trial (its noise) comes from here, in a fixed order,
        so the same generator state replays the same surgeon's same trial.
    guidance : gain source for f_LbG (None: no guidance, NG mode).
    setup : time limit, drill speed, rates, simulator parameters.
    on_step : optional ``callback(DrillStepResult)`` at every 1 kHz step (viewers).
    keep_volume : keep the drilled copy of the volume in ``drilled_volume`` (for X-rays).
    """
    path = np.asarray(path, dtype=float)
    if path.shape != (2, 3):
        raise ValueError(f"the planned path must be one straight segment, shape (2, 3) (got {path.shape})")
    entry, length = path[0], float(np.linalg.norm(path[1] - path[0]))
    axis = (path[1] - path[0]) / length
    basis = _perpendicular_basis(axis)
    sim = DrillingSim(volume.copy(), planned_path=path, config=setup.config)
    dt = 1.0 / setup.rate_hz
    block = round(setup.rate_hz / setup.record_hz)
    n = int(setup.max_time_s * setup.rate_hz)
    lo, hi = volume.origin, volume.origin + volume.extent
    stylus = StylusPlant(SimStylusParams(workspace_lo_m=tuple(lo), workspace_hi_m=tuple(hi),
                                       start_m=tuple(entry)))
    k_a, b_a = skill.arm_stiffness_n_m, skill.arm_damping_ns_m
    speed = setup.drill_rpm * math.pi / 30.0
    lead_max = skill.push_n / k_a
    feed = skill.feed_mm_s * 1e-3 * np.clip(
        1.0 + _ou(rng, n, dt, skill.feed_tau_s, skill.feed_variability, 1)[:, 0], 0.0, None)
    feed *= _hesitation_gate(rng, n, dt, skill.hesitation_per_s, skill.hesitation_s)
    misalign = rng.normal(size=2)
    misalign *= math.tan(math.radians(skill.misalign_deg)) / np.linalg.norm(misalign)
    # lateral intention per step: wander now, misalignment (times depth) added in the loop
    wander = _ou(rng, n, dt, skill.drift_tau_s, skill.drift_mm * 1e-3, 2) @ basis
    misalign = misalign @ basis
    tremor = _tremor(rng, n, dt, skill.tremor_n)
    # where the surgeon perceives the tip: reaction_delay_s late (a ring of past positions)
    delay = int(round(skill.reaction_delay_s * setup.rate_hz))
    seen = np.tile(entry, (delay + 1, 1))
    reads_layer = bool(getattr(guidance, "reads_true_layer", False))

    rows, labels, temps, gains, guide = [], [], [], [], []
    acc = np.zeros(12)
    layer_counts = np.zeros(len(Layer), dtype=int)
    temp_acc = guide_acc = 0.0
    gain = 0.0
    s_hand = 0.0
    h_prev = entry.copy()
    completed = False
    if guidance is not None:
        guidance.reset()
    steps = 0
    for k in range(n):
        x = stylus.x.copy()
        r = sim.step(x, dt, speed, guidance_gain=gain, drill_axis=None)
        if on_step is not None:
            on_step(r)
        s_tip = float((x - entry) @ axis)
        seen[k % (delay + 1)] = x
        x_seen = seen[(k + 1) % (delay + 1)] - entry
        s_seen = float(x_seen @ axis)
        off_path_seen = x_seen - s_seen * axis
        # the hand's intention: advance, but lead the (perceived) tip by at most push_n / K_a
        s_hand = min(s_hand + feed[k] * dt, s_seen + lead_max, length + lead_max)
        h = (entry + s_hand * axis + min(s_hand, length) * misalign + wander[k]
             - skill.steer_gain * off_path_seen)
        h_dot = (h - h_prev) / dt
        h_prev = h
        f_hand = k_a * (h - x) + b_a * (h_dot - stylus.v) + tremor[k]
        stylus.apply_human(f_hand)
        stylus.write_force(r.force)
        stylus.step(dt)

        acc += r.features
        layer_counts[int(r.layer_in_contact)] += 1
        temp_acc += r.temperature
        guide_acc += math.sqrt(float(r.guidance_force @ r.guidance_force))
        steps += 1
        if steps == block:
            row = acc / block
            label = Layer(int(np.argmax(layer_counts)))
            rows.append(row)
            labels.append(int(label))
            temps.append(temp_acc / block)
            gains.append(gain)
            guide.append(guide_acc / block)
            if reads_layer:  # simulation-only ablation: the simulator's segmentation under the tip
                gain = float(guidance.update_with_true_layer(row, label))
            elif guidance is not None:
                gain = float(guidance.update(row))
            acc[:] = 0.0
            layer_counts[:] = 0
            temp_acc = guide_acc = 0.0
            steps = 0
        if s_tip >= length - setup.target_tolerance_m:
            completed = True
            break
    t = (np.arange(len(rows)) + 1) * (block / setup.rate_hz)
    return DrillTrial(
        t=t, features=np.array(rows).reshape(-1, 12), labels=np.array(labels, dtype=int),
        temperature=np.array(temps), gain=np.array(gains), guidance_n=np.array(guide),
        completed=completed, completion_time_s=sim.time_s, necrosis_events=tuple(sim.necrosis.events),
        planned=np.asarray(path, dtype=float), skill=skill, removed_mass_kg=sim.removed_mass_total,
        drilled_volume=sim.volume if keep_volume else None,
    )
