"""The main job: launch a simulated setup, watch one run to the finish line, report."""

from __future__ import annotations

import sys
import time
from collections.abc import Callable
from importlib import resources
from pathlib import Path

from lbg_net.ops.launch import Launcher
from lbg_net.ops.watch import RunObservation, SetupWatcher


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
    """One run of a given setup file and its results table."""
    path = Path(config)
    print(f"lbg-net demo: {path.name} over Zenoh (loopback)")
    obs, launcher = drive_once(path, timeout_s=timeout_s, verbose=verbose)
    print(format_results(obs))
    if launcher.failed:
        print(f"FAILED: service(s) {', '.join(launcher.failed)} died", file=sys.stderr)
        return 1
    return 0 if obs.finished_s is not None else 1


GUIDED_SETUP = """# written by lbg-net demo
rig: demo
session: {{mode: client, listen: [], multicast: false}}
services:
  wheel:
    kind: wheel
    driver: sim
    params: {{rate_hz: 500, realtime_priority: 20, operator: {{skill: {skill}, seed: {seed}, world: {world}}}}}
  teleop: {{kind: teleop}}
{robot}  inference:
    kind: inference
    params: {{spec: {spec}}}
  guidance:
    kind: wheel_guidance
    params: {{mode: {mode}, wheel: {{pedal_gain_scale: {pedal_gain_scale}}}}}
"""


#: the robot services of a guided setup: the in-process simulated DaNI, or a stand-in ROS 2
#: robot over rmw_zenoh driven through the proxy's ros2 driver (docs/ros2.md)
ROBOTS = {
    "sim": """  robot:
    kind: robot
    driver: sim
    params: {{timeout_s: 0.25}}
    device: {{world: {world}}}
""",
    "ros2": """  robot:
    kind: robot
    driver: ros2
    params: {{timeout_s: 0.25, watch: [teleop]}}
    device: {{course: {world}}}
  ros2_robot:
    kind: sim_ros2_robot
    params: {{world: {world}}}
""",
}


def guided_setup(work: Path, spec: Path, mode: str, *, skill: str = "novice", seed: int = 3,
                 world: Path | None = None, robot: str = "sim", pedal_gain_scale: float | None = None) -> Path:
    """A guided setup file; ``pedal_gain_scale`` None: the default ch. 4 study's pre-registered g_p."""
    from lbg_net.study.ch4 import preregistered_pedal_gain_scale

    world = world or shipped_config("worlds/slalom.yaml")
    path = work / f"setup_{skill}_{mode}_{robot}.yaml"
    scale = preregistered_pedal_gain_scale() if pedal_gain_scale is None else pedal_gain_scale
    path.write_text(GUIDED_SETUP.format(skill=skill, seed=seed, world=world, spec=spec, mode=mode,
                                        robot=ROBOTS[robot].format(world=world), pedal_gain_scale=repr(scale)))
    return path


DEMO_WORLD = "worlds/slalom_tight.yaml"


def run_full_demo(out: str | None, *, timeout_s: float, verbose: bool, quick: bool, seed: int = 28,
                  robot: str = "sim", progress: Callable[[int, int, str], None] | None = None) -> int:
    """The whole story: expert demonstrations -> models -> a novice without and with MG-VIC, over the bus.
    ``progress(done, total, note)`` after each of its four stages: recording, training, the two drives
    (a command's progress bar)."""
    import tempfile

    from lbg_net.study.ch4 import preregistered_training
    from lbg_net.trials.drive import DriveSetup
    from lbg_net.training.drive import DriveTrainingConfig, train_drive_models, training_record

    work = Path(out) if out else Path(tempfile.mkdtemp(prefix="lbg-demo-"))
    work.mkdir(parents=True, exist_ok=True)
    print("lbg-net demo: learning-based guidance on a simulated haptic wheel and pedal (thesis ch. 4)")
    print(f"  working folder: {work}")
    t0 = time.monotonic()
    cfg = preregistered_training(DriveTrainingConfig(demonstrations=4, experts=2, bic_heldout=False) if quick
                                 else DriveTrainingConfig())
    states = f"K = {cfg.n_states}" if cfg.n_states else (
        f"K by BIC with effective sample counts ({cfg.bic_effective} of the features' autocorrelation times), "
        f"grid {', '.join(map(str, cfg.state_candidates))} extended while the minimum is on an edge "
        f"(up to {cfg.bic_max_states})")
    print(f"1. recording {cfg.demonstrations} simulated expert demonstrations on {cfg.training_tracks} random "
          f"training tracks and training lambda_K, lambda_B ({states}, {cfg.n_mix} mixtures, Bakis) and the "
          f"HMM-GMR set-point models ({cfg.setpoints} form) ...", flush=True)
    world = shipped_config(DEMO_WORLD)
    stage = None if progress is None else (lambda done, _total, note: progress(done, 4, note))
    spec = train_drive_models(DriveSetup.from_world_file(world), work / "models", cfg, progress=stage)
    record = training_record(spec)
    chosen = record["n_states"]
    print(f"   trained in {time.monotonic() - t0:.0f} s -> {spec}")
    print("   states: " + ", ".join(f"{k} {v}" for k, v in chosen.items())
          + (f" (BIC curves: {spec.with_name('bic.png')})" if spec.with_name("bic.png").exists() else ""))
    for label, why in record.get("n_states_reason", {}).items():
        print(f"     {label}: {why}")
    results = {}
    for step, (label, mode) in enumerate((("no guidance", "none"), ("MG-VIC", "mg_vic")), start=2):
        print(f"{step}. a simulated novice drives the tight slalom (no demonstration drove it) with {label}: "
              "every service its own process, talking over Zenoh ...", flush=True)
        obs, launcher = drive_once(guided_setup(work, spec, mode, seed=seed, world=world, robot=robot),
                                   timeout_s=timeout_s, verbose=verbose)
        if launcher.failed:
            print(f"FAILED: service(s) {', '.join(launcher.failed)} died", file=sys.stderr)
            return 1
        results[label] = obs
        if progress is not None:
            progress(step + 1, 4, f"drove with {label}")
        print(format_results(obs))
        print()
    print("Comparison (one simulated novice, same seed)")
    print(f"{'':<22}{'no guidance':>14}{'MG-VIC':>14}")
    for name, get, fmt in (
        ("collisions", lambda o: o.collisions, "{:d}"),
        ("completion time s", lambda o: o.completion_time_s, "{:.2f}"),
        ("avg closeness m", lambda o: o.mean_closeness_m, "{:.3f}"),
    ):
        cells = []
        for o in results.values():
            v = get(o)
            cells.append("n/a" if v is None else fmt.format(v))
        print(f"{name:<22}{cells[0]:>14}{cells[1]:>14}")
    print(f"\ndone in {time.monotonic() - t0:.0f} s. Study over many subjects: "
          "lbg-net experiment configs/experiments/ch4.yaml")
    return 0 if all(o.finished_s is not None for o in results.values()) else 1
