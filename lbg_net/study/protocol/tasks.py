"""What each task stores per trial: the chapter's metric columns (the simulated studies'
names, so the same report code reads both) and the metrics derived over the whole study."""

from __future__ import annotations

from collections.abc import Callable

from lbg_net.study import ch2, ch3, ch4

#: per-trial columns after the store's key columns (lbg_net.study.protocol.store.KEY_COLUMNS)
COLUMNS: dict[str, tuple[str, ...]] = {
    "drive": (*ch4.METRICS, "finished", "track_seed", "compliance"),
    "stylus": ("time_s", "path_length_m", "aae_deg", "rmse_mm", "ms_cost", "mean_stiffness_n_m",
               "mean_hand_force_n", "finished", "skill", "complexity"),
    "drill": (*ch3.METRICS, "peak_temperature_c", "completed", "necrosis_events", "mean_gain_n_m",
              "mean_guidance_mn", "removed_mg"),
}
#: metrics computed over all of a study's test trials at report time (in place on the rows)
DERIVED: dict[str, dict[str, Callable[[list[dict]], None]]] = {
    "drive": {}, "stylus": {"n_ms": ch2.add_n_ms}, "drill": {},
}


def known_metrics(task: str) -> tuple[str, ...]:
    return COLUMNS[task] + tuple(DERIVED[task])


def derive(task: str, rows: list[dict]) -> list[dict]:
    for fn in DERIVED[task].values():
        if rows:
            fn(rows)
    return rows
