"""The main job: launch a simulated setup, watch one run to the finish line, report."""

from __future__ import annotations

import sys
import time
from importlib import resources
from pathlib import Path

from lbg_net.launch import Launcher
from lbg_net.watch import RunObservation, SetupWatcher


def shipped_config(name: str) -> Path:
    return Path(str(resources.files("lbg_net.configs") / name))


def drive_once(config: str | Path, *, timeout_s: float = 90.0, verbose: bool = False,
               settle_s: float = 0.6) -> tuple[RunObservation, Launcher]:
    """Launch ``config``, wait for the robot to finish (or ``timeout_s``), stop, return what was seen."""
    lines: list[str] = []
    launcher = Launcher(config, on_line=(None if verbose else lambda n, l: lines.append(f"[{n}] {l}")))
    launcher.start()
    watcher = SetupWatcher(launcher.setup.rig, launcher.hub_endpoint)
    try:
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline and not watcher.finished.is_set():
            if not launcher.poll() or launcher.failed:
                break
            time.sleep(0.05)
        time.sleep(settle_s)  # one more round of health messages
    finally:
        obs = watcher.obs
        watcher.close()
        launcher.stop()
    if launcher.failed and not verbose:
        sys.stderr.write("\n".join(lines[-40:]) + "\n")
    return obs, launcher


def format_results(obs: RunObservation) -> str:
    rows = [
        ("completion time", f"{obs.completion_time_s:.2f} s" if obs.completion_time_s else "did not finish"),
        ("collisions", str(obs.collisions)),
        ("average closeness", f"{obs.mean_closeness_m:.3f} m" if obs.mean_closeness_m else "n/a"),
    ]
    out = ["Results", "-------"] + [f"{k:<22}{v}" for k, v in rows]
    out += ["", f"{'service':<12}{'state':<10}{'rate Hz':>8}{'cycles':>9}{'late':>7}{'late %':>8}"
            f"{'p99 late ms':>13}{'max late ms':>13}{'rejected':>10}"]
    for name, h in sorted(obs.health.items()):
        late_pct = 100.0 * h.late_cycles / h.cycles if h.cycles else 0.0
        out.append(f"{name:<12}{h.state:<10}{h.rate_hz:>8.0f}{h.cycles:>9}{h.late_cycles:>7}{late_pct:>8.2f}"
                   f"{h.p99_late_s * 1e3:>13.3f}{h.max_late_s * 1e3:>13.3f}{sum(h.rejected.values()):>10}")
    return "\n".join(out)


def run_drive_demo(config: str | None, *, timeout_s: float, verbose: bool) -> int:
    path = Path(config) if config else shipped_config("sim_teleop.yaml")
    print(f"lbg-net demo: {path.name}: simulated operator, wheel/pedal, teleop, DaNI robot over Zenoh (loopback)")
    obs, launcher = drive_once(path, timeout_s=timeout_s, verbose=verbose)
    print(format_results(obs))
    if launcher.failed:
        print(f"FAILED: service(s) {', '.join(launcher.failed)} died", file=sys.stderr)
        return 1
    return 0 if obs.finished_s is not None else 1
