"""Synthetic demonstrations for tests, benchmarks and examples (no real data needed).

``gestures``: the six chapter-2 gestures right/up/left/down/in/out as 3-D
tool-tip strokes at 50 Hz with a minimum-jerk speed profile, random start,
length, duration and noise; features x, ẋ, ẍ (9 values) by finite differences.
"""

from __future__ import annotations

import numpy as np

GESTURES = {
    "right": (1.0, 0.0, 0.0),
    "up": (0.0, 1.0, 0.0),
    "left": (-1.0, 0.0, 0.0),
    "down": (0.0, -1.0, 0.0),
    "in": (0.0, 0.0, -1.0),
    "out": (0.0, 0.0, 1.0),
}
GESTURE_FEATURES = ["x", "y", "z", "vx", "vy", "vz", "ax", "ay", "az"]
GESTURE_UNITS = ["m"] * 3 + ["m/s"] * 3 + ["m/s^2"] * 3


def minimum_jerk(n: int) -> np.ndarray:
    s = np.linspace(0.0, 1.0, n)
    return 10 * s**3 - 15 * s**4 + 6 * s**5


def gesture(
    direction,
    rng: np.random.Generator,
    rate_hz: float = 50.0,
    noise_m: float = 5e-4,
    wobble_m: float = 0.0,
) -> np.ndarray:
    """One stroke (T, 9): position, velocity, acceleration.

    ``wobble_m``: amplitude of a sideways oscillation (a novice's corrections).
    """
    steps = int(rng.integers(30, 60))
    length = rng.uniform(0.05, 0.12)
    d = np.asarray(direction, dtype=float) + rng.normal(
        scale=0.15, size=3
    )  # imperfect human stroke
    d /= np.linalg.norm(d)
    start = rng.uniform(-0.05, 0.05, size=3)
    pos = start + length * minimum_jerk(steps)[:, None] * d
    if wobble_m:
        side = np.cross(d, rng.normal(size=3))
        side /= np.linalg.norm(side)
        cycles = rng.uniform(1.5, 3.0)
        pos += wobble_m * np.sin(2 * np.pi * cycles * np.linspace(0, 1, steps))[:, None] * side
    pos += rng.normal(scale=noise_m, size=pos.shape)
    dt = 1.0 / rate_hz
    vel = np.gradient(pos, dt, axis=0)
    acc = np.gradient(vel, dt, axis=0)
    return np.hstack([pos, vel, acc])


SKILL_LEVELS = {"expert": (5e-4, 0.0), "novice": (1.5e-3, 0.008)}  # (noise, wobble) in m


def gestures(
    n_per_class: int, seed: int = 0, level: str = "expert"
) -> tuple[list[np.ndarray], list[str]]:
    """``n_per_class`` strokes of each of the six gestures, shuffled; ``level`` from SKILL_LEVELS."""
    rng = np.random.default_rng(seed)
    noise, wobble = SKILL_LEVELS[level]
    seqs, labels = [], []
    for name, direction in GESTURES.items():
        for _ in range(n_per_class):
            seqs.append(gesture(direction, rng, noise_m=noise, wobble_m=wobble))
            labels.append(name)
    order = rng.permutation(len(seqs))
    return [seqs[i] for i in order], [labels[i] for i in order]


def windows(sequences, labels, length: int, per_sequence: int, seed: int = 0):
    """Random fixed-length windows cut from labelled sequences."""
    rng = np.random.default_rng(seed)
    out, out_labels = [], []
    for seq, lab in zip(sequences, labels):
        for _ in range(per_sequence):
            start = int(rng.integers(0, len(seq) - length + 1))
            out.append(seq[start : start + length])
            out_labels.append(lab)
    return out, out_labels


def steering_demos(n: int, seed: int = 0, rate_hz: float = 50.0) -> list[np.ndarray]:
    """Time-warped steering manoeuvres θ_s(s) = 0.5 sin(2πs) + 0.15 s (rad), with θ̇_s; (T, 2) each."""
    rng = np.random.default_rng(seed)
    demos = []
    for _ in range(n):
        steps = int(rng.integers(80, 121))
        s = np.linspace(0, 1, steps) ** rng.uniform(0.85, 1.15)
        theta = 0.5 * np.sin(2 * np.pi * s) + 0.15 * s + rng.normal(scale=0.002, size=steps)
        demos.append(np.column_stack([theta, np.gradient(theta, 1.0 / rate_hz)]))
    return demos


def main(argv: list[str] | None = None) -> int:
    """Write example data: ``python -m lbg_net.models.synthetic {gestures,steering} --out FILE``."""
    import argparse

    from lbg_net.models.data import SequenceSet, save_csv, save_npz

    parser = argparse.ArgumentParser(prog="python -m lbg_net.models.synthetic")
    parser.add_argument("kind", choices=["gestures", "steering"])
    parser.add_argument("--out", required=True, help=".csv or .npz")
    parser.add_argument(
        "--per-class", type=int, default=20, help="gestures per class / steering demos"
    )
    parser.add_argument("--level", choices=sorted(SKILL_LEVELS), default="expert")
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args(argv)
    if args.kind == "gestures":
        seqs, labels = gestures(args.per_class, seed=args.seed, level=args.level)
        data = SequenceSet(seqs, labels, GESTURE_FEATURES, GESTURE_UNITS)
    else:
        seqs = steering_demos(args.per_class, seed=args.seed)
        data = SequenceSet(
            seqs, ["steer"] * len(seqs), ["theta_s", "theta_s_dot"], ["rad", "rad/s"]
        )
    (save_npz if args.out.endswith(".npz") else save_csv)(args.out, data)
    print(f"wrote {args.out}: {len(seqs)} sequences")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
