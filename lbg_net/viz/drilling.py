"""Drilling trials in Rerun: the three virtual X-rays with the drill and the planned path
projected on them (thesis Fig. 10), and the 3-D drilled vs planned path.

Entities (``rerun`` is imported only when logging):

* ``xray/<view>/image`` -- DRR transmission as an 8-bit image, femur upright: the
  image's x is the radiograph's row axis, its y the column axis flipped so model
  +z (or +y for the top view) points up on screen;
* ``xray/<view>/planned`` -- planned path (2-D line);
* ``xray/<view>/<trial>/drilled`` -- the trial's drilled path (2-D line);
* ``xray/<view>/<trial>/tip`` -- the drill tip over time (2-D point);
* ``world/planned``, ``world/<trial>/drilled`` (3-D lines, mm), ``world/<trial>/tip`` (3-D point over time);
* ``series/<trial>/temperature``, ``series/<trial>/gain`` -- scalars over time.

Time is the ``time`` timeline (s from the trial start).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence

import numpy as np

from lbg_net.sim.operators.drilling import DrillTrial
from lbg_net.sim.drilling.volume import BoneVolume
from lbg_net.sim.drilling.xray import Radiograph, standard_views

TIMELINE = "time"
VIEWS = ("front", "side", "top")
_COLOURS = ([230, 60, 60], [60, 120, 230], [240, 170, 30], [160, 60, 200])
_PLANNED = [40, 200, 80]


def _display(drr: Radiograph) -> np.ndarray:
    """Transmission (H, W) in [0, 1] -> uint8 (W, H) with the column axis flipped (up on screen)."""
    img = np.clip(drr.intensity, 0.0, 1.0).T[::-1]
    return (255.0 * img).astype(np.uint8)


def to_display_pixels(drr: Radiograph, points: np.ndarray) -> np.ndarray:
    """Model points (N, 3) -> Rerun image coordinates (N, 2) of :func:`_display`'s image.

    Rerun puts the centre of pixel (i, j) at (i + 0.5, j + 0.5)."""
    rc = drr.project(np.atleast_2d(points))
    width = drr.intensity.shape[1]
    return np.column_stack([rc[:, 0] + 0.5, (width - 1 - rc[:, 1]) + 0.5])


def log_drilling(rec, volume: BoneVolume, planned: np.ndarray, trials: Mapping[str, DrillTrial], *,
                 views: Sequence[str] = VIEWS, every: int = 5) -> list[str]:
    """Log X-rays, paths and per-trial time series to the recording stream ``rec``.

    Parameters
    ----------
    volume : the volume to X-ray (e.g. the last trial's ``drilled_volume``, holes visible).
    planned : (2, 3) planned path (m).
    trials : name -> trial (names become entity path parts).
    every : log one 50 Hz sample in ``every`` for the moving tip.

    Returns the entity paths logged.
    """
    import rerun as rr

    logged: list[str] = []

    def log(path: str, item, static: bool = False) -> None:
        rec.log(path, item, static=static)
        if path not in logged:
            logged.append(path)

    planned = np.asarray(planned, dtype=float)
    drrs = standard_views(volume)
    for view in views:
        drr = drrs[view]
        log(f"xray/{view}/image", rr.Image(_display(drr)), static=True)
        log(f"xray/{view}/planned",
            rr.LineStrips2D([to_display_pixels(drr, planned)], colors=[_PLANNED], labels=["planned"]),
            static=True)
    log("world/planned", rr.LineStrips3D([1e3 * planned], colors=[_PLANNED], labels=["planned"]), static=True)
    for i, (name, trial) in enumerate(trials.items()):
        colour = _COLOURS[i % len(_COLOURS)]
        pos = trial.position
        for view in views:
            px = to_display_pixels(drrs[view], pos) if len(pos) else np.zeros((0, 2))
            log(f"xray/{view}/{name}/drilled", rr.LineStrips2D([px], colors=[colour], labels=[name]), static=True)
        log(f"world/{name}/drilled", rr.LineStrips3D([1e3 * pos], colors=[colour], labels=[name]), static=True)
        for k in range(0, len(trial.t), max(1, int(every))):
            rec.set_time(TIMELINE, duration=float(trial.t[k]))
            for view in views:
                log(f"xray/{view}/{name}/tip",
                    rr.Points2D(to_display_pixels(drrs[view], pos[k]), colors=[colour], radii=2.0))
            log(f"world/{name}/tip", rr.Points3D([1e3 * pos[k]], colors=[colour], radii=0.75))
            log(f"series/{name}/temperature", rr.Scalars(float(trial.temperature[k])))
            log(f"series/{name}/gain", rr.Scalars(float(trial.gain[k])))
    return logged


def save_rrd(path, volume: BoneVolume, planned: np.ndarray, trials: Mapping[str, DrillTrial],
             application_id: str = "lbg_net_drilling") -> list[str]:
    """Write the trials to an .rrd file; returns the entity paths."""
    from pathlib import Path

    import rerun as rr

    Path(path).parent.mkdir(parents=True, exist_ok=True)
    rec = rr.RecordingStream(application_id)
    rec.set_log_time_enabled(False)
    rec.set_log_tick_enabled(False)
    rec.save(str(path))
    try:
        return log_drilling(rec, volume, planned, trials)
    finally:
        rec.flush(timeout_sec=10.0)
        rec.disconnect()


def rrd_entities(path) -> dict[str, int]:
    """Entity path -> number of rows, read back from an .rrd with Rerun's own reader."""
    import rerun.chunk as rc

    out: dict[str, int] = {}
    for chunk in rc.RrdReader(str(path)).stream().to_chunks():
        out[chunk.entity_path] = out.get(chunk.entity_path, 0) + chunk.to_record_batch().num_rows
    return out


def save_xray_pngs(out_dir, volume: BoneVolume, planned: np.ndarray, trials: Mapping[str, DrillTrial],
                   views: Sequence[str] = VIEWS) -> list:
    """One PNG per view: DRR, planned path and every trial's drilled path (matplotlib Agg)."""
    from pathlib import Path

    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    drrs = standard_views(volume)
    written = []
    for view in views:
        drr = drrs[view]
        img = _display(drr)
        fig = Figure(figsize=(4, 6), dpi=100)
        FigureCanvasAgg(fig)
        ax = fig.add_subplot(1, 1, 1)
        ax.imshow(img, cmap="gray", extent=(0, img.shape[1], img.shape[0], 0))
        p = to_display_pixels(drr, np.asarray(planned))
        ax.plot(p[:, 0], p[:, 1], "--", color=np.array(_PLANNED) / 255, label="planned")
        for i, (name, trial) in enumerate(trials.items()):
            if len(trial.position):
                q = to_display_pixels(drr, trial.position)
                ax.plot(q[:, 0], q[:, 1], "-", color=np.array(_COLOURS[i % len(_COLOURS)]) / 255, label=name)
        ax.set_title(f"{view} view")
        ax.legend(loc="upper right", fontsize=7)
        path = out / f"xray_{view}.png"
        fig.savefig(path)
        written.append(path)
    return written
