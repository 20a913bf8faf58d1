"""Benchmark: the 1 kHz drilling step on a 256^3 volume, against a naive full-volume step.

The fast step reads and writes only the sub-block of voxels around the bit
(O(r^3)); the baseline evaluates the same contact and removal formulas on all
256^3 voxels (O(N^3)) for the same tip positions.  Both run in this process,
on the same volume, so the ratio is meaningful on a noisy machine.

    python bench/bench_drilling.py [--steps 5000] [--baseline-steps 5] [--xray]

Target: median step < 200 us.
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from lbg_net.sim.drilling import (
    BoneVolume,
    DrillingConfig,
    DrillingSim,
    make_femur_phantom,
    radiograph,
)

N = 256
SPACING = 0.5e-3


def build_volume() -> tuple[BoneVolume, np.ndarray, np.ndarray]:
    """The femur phantom embedded in a 256^3 box at 0.5 mm (128 mm cube), and a drill line."""
    femur, geom = make_femur_phantom(spacing=SPACING)
    density = np.zeros((N, N, N), np.float32)
    labels = np.zeros((N, N, N), np.uint8)
    offset = (np.array([N, N, N]) - np.array(femur.shape)) // 2
    box = tuple(slice(o, o + s) for o, s in zip(offset, femur.shape))
    density[box] = femur.density
    labels[box] = femur.labels
    volume = BoneVolume(density, labels, SPACING)
    shift = offset * SPACING
    start = np.array([0.039, 0.020, 0.066]) + shift  # outside the head, lateral
    end = np.asarray(geom.necrosis_centre) + shift
    return volume, start, end


def percentiles(samples_ns: list[int]) -> tuple[float, float]:
    us = np.asarray(samples_ns) / 1e3
    return float(np.median(us)), float(np.percentile(us, 99))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=5000, help="fast steps (1 ms each)")
    parser.add_argument("--baseline-steps", type=int, default=5)
    parser.add_argument("--radius", type=float, default=1.5e-3, help="bit radius (m)")
    parser.add_argument("--xray", action="store_true", help="also time the DRR views")
    args = parser.parse_args()

    volume, start, end = build_volume()
    config = DrillingConfig(bit_radius_m=args.radius)
    path = np.array([start, end])
    print(
        f"volume {volume.shape} float32, spacing {SPACING * 1e3:.2f} mm, "
        f"bit radius {args.radius * 1e3:.2f} mm"
    )

    # The drill moves from outside through cortex, cancellous bone, into the necrosis.
    line = start + np.linspace(0.0, 1.0, args.steps)[:, None] * (end - start)
    sim = DrillingSim(volume.copy(), planned_path=path, config=config)
    for p in line[:200]:  # warm-up (allocations, caches)
        sim.step(p, 1e-3, 105.0, guidance_gain=120.0)
    sim = DrillingSim(volume.copy(), planned_path=path, config=config)
    fast_ns, probe_ns, contacts = [], [], 0
    for p in line:
        t0 = time.perf_counter_ns()
        r = sim.step(p, 1e-3, 105.0, guidance_gain=120.0)
        fast_ns.append(time.perf_counter_ns() - t0)
        contacts += r.layer_in_contact != 0
    for p in line[:: max(1, args.steps // 2000)]:
        t0 = time.perf_counter_ns()
        sim.contact_model.probe(p)
        probe_ns.append(time.perf_counter_ns() - t0)
    fast_med, fast_p99 = percentiles(fast_ns)
    probe_med, probe_p99 = percentiles(probe_ns)

    # Naive baseline: the same step maths over the whole volume, at positions in the bone.
    naive = DrillingSim(volume.copy(), planned_path=path, config=config).contact_model
    check = DrillingSim(volume.copy(), planned_path=path, config=config).contact_model
    picks = line[np.linspace(args.steps // 3, args.steps - 1, args.baseline_steps).astype(int)]
    naive_ns, max_diff = [], 0.0
    for p in picks:
        t0 = time.perf_counter_ns()
        c = naive.probe_full_volume(p)
        naive.erode(c, 105.0, 1e-3)
        naive_ns.append(time.perf_counter_ns() - t0)
        c_fast = check.probe(p)
        check.erode(c_fast, 105.0, 1e-3)
        max_diff = max(max_diff, float(np.max(np.abs(c.force - c_fast.force))))
    naive_med, naive_p99 = percentiles(naive_ns)

    print(
        f"fast step (DrillingSim.step, {args.steps} steps, {contacts} in contact): "
        f"median {fast_med:8.1f} us   p99 {fast_p99:8.1f} us"
    )
    print(
        f"  of which contact probe:                            "
        f"median {probe_med:8.1f} us   p99 {probe_p99:8.1f} us"
    )
    print(
        f"naive full-volume probe+erode ({len(picks)} steps):          "
        f"median {naive_med:8.1f} us   p99 {naive_p99:8.1f} us"
    )
    print(
        f"ratio naive/fast (median): {naive_med / fast_med:,.0f}x   "
        f"max |force difference| {max_diff:.2e} N"
    )
    print(f"target median < 200 us: {'PASS' if fast_med < 200 else 'FAIL'}")

    if args.xray:
        for view in ("front", "side", "top"):
            t0 = time.perf_counter()
            radiograph(volume, view)
            print(f"DRR {view:5s}: {(time.perf_counter() - t0) * 1e3:8.1f} ms")
        for pixel in (1e-3, 0.5e-3):
            t0 = time.perf_counter()
            drr = radiograph(volume, euler=(0.3, 0.6, -0.2), pixel_size=pixel)
            print(
                f"DRR euler, {pixel * 1e3:.1f} mm pixels {drr.line_integral.shape}: "
                f"{(time.perf_counter() - t0) * 1e3:8.1f} ms"
            )


if __name__ == "__main__":
    main()
