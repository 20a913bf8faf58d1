"""Drill the synthetic femur along a planned path and save the X-ray panel.

    python -m lbg_net.ops.drill_demo [--out DIR] [--feed-mm-s 2.0] [--rpm 1000]

A scripted "operator" pushes the tip along the planned path (from outside the
lateral head into the necrosis) at a constant feed rate with a small lateral
wobble; the chapter 3 guidance (eq. 16/17 with a fixed similarity, -1000 by
default: 100 N/m) pulls it back.  A fixed MS shows the force law only: eq. 15
itself lies in [-ln 5, 0] and gives K <= 0.16 N/m through the thesis range
(docs/chapter3.md).  Prints the layer timeline, forces, temperature and necrosis
events; writes front/side/top DRRs with the drill and path drawn on them.
"""

from __future__ import annotations

import argparse
import math
from pathlib import Path

import numpy as np

from lbg_net.control.drilling import gain_from_similarity
from lbg_net.sim.drilling.phantom import make_femur_phantom
from lbg_net.sim.drilling.sim import DrillingSim
from lbg_net.sim.drilling.volume import Layer
from lbg_net.sim.drilling.xray import standard_views

RATE_HZ = 1000.0


def run(out: Path | None, feed_mm_s: float, rpm: float, similarity: float) -> dict:
    volume, geom = make_femur_phantom(noise_std=20.0, random_state=0)
    start = np.array([0.039, 0.020, 0.066])
    target = np.asarray(geom.necrosis_centre)
    sim = DrillingSim(volume, planned_path=[start, target])
    length = float(np.linalg.norm(target - start))
    direction = (target - start) / length
    lateral = np.cross(direction, [0.0, 0.0, 1.0])
    steps = int(length / (feed_mm_s * 1e-3) * RATE_HZ)
    speed = rpm * math.pi / 30.0
    gain = gain_from_similarity(similarity)
    timeline: list[tuple[float, Layer]] = []
    peak_force = 0.0
    temperatures = []
    result = None
    for i in range(steps):
        t = i / RATE_HZ
        wobble = 0.4e-3 * math.sin(2 * math.pi * 0.7 * t) * lateral
        tip = start + direction * (feed_mm_s * 1e-3 * t) + wobble
        result = sim.step(tip, 1.0 / RATE_HZ, speed, guidance_gain=gain, drill_axis=direction)
        if not timeline or timeline[-1][1] is not result.layer_in_contact:
            timeline.append((result.time_s, result.layer_in_contact))
        peak_force = max(peak_force, float(np.linalg.norm(result.force)))
        temperatures.append(result.temperature)
    summary = {
        "steps": steps,
        "timeline": [(round(t, 3), layer.name) for t, layer in timeline],
        "peak_force_n": peak_force,
        "mean_temperature_c": float(np.mean(temperatures)),
        "final_temperature_c": result.temperature,
        "removed_mass_g": sim.removed_mass_total * 1e3,
        "necrosis_events": [(e.threshold.temperature_c, round(e.time_s, 3))
                            for e in sim.necrosis.events],
    }
    if out is not None:
        _save_xrays(out, volume, result.position, direction, np.array([start, target]))
    return summary


def _save_xrays(out: Path, volume, tip, direction, path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    out.mkdir(parents=True, exist_ok=True)
    for name, drr in standard_views(volume).items():
        fig, ax = plt.subplots(figsize=(4, 6))
        ax.imshow(drr.intensity.T, cmap="gray", origin="lower")  # rows -> x axis of the plot
        path_px = drr.project(path)
        drill_px = drr.project(np.array([tip - 0.02 * direction, tip]))
        ax.plot(path_px[:, 0], path_px[:, 1], "g--", label="planned path")
        ax.plot(drill_px[:, 0], drill_px[:, 1], "r-", lw=2, label="drill")
        ax.set_title(f"{name} view")
        ax.legend(loc="upper right", fontsize=7)
        fig.savefig(out / f"xray_{name}.png", dpi=100)
        plt.close(fig)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description="Drill the synthetic femur phantom.")
    parser.add_argument("--out", type=Path, default=None, help="directory for X-ray PNGs")
    parser.add_argument("--feed-mm-s", type=float, default=2.0)
    parser.add_argument("--rpm", type=float, default=1000.0)
    parser.add_argument("--similarity", type=float, default=-1000.0,
                        help="fixed motion similarity MS fed to eq. 17 (thesis range -2500..0)")
    args = parser.parse_args(argv)
    summary = run(args.out, args.feed_mm_s, args.rpm, args.similarity)
    for key, value in summary.items():
        print(f"{key}: {value}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
