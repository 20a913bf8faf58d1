"""Closed loop over real Zenoh: a simulated novice drives the tight slalom, every
service its own process; MG-VIC guidance (learned models) gives fewer collisions
than no guidance, on the same seeded novice."""

from pathlib import Path

import pytest

from lbg_net.demo import DEMO_WORLD, drive_once, guided_setup
from lbg_net.sim.drive import DriveSetup
from lbg_net.training.drive import DriveTrainingConfig, train_drive_models

pytestmark = pytest.mark.slow
ROOT = Path(__file__).resolve().parents[1]
WORLD = ROOT / "configs" / DEMO_WORLD
NOVICE_SEED = 2  # collides twice without guidance in the lock-step simulation, never with MG-VIC


def test_mg_vic_reduces_novice_collisions_over_zenoh(tmp_path):
    spec = train_drive_models(DriveSetup.from_world_file(WORLD), tmp_path / "models",
                              DriveTrainingConfig(demonstrations=4, n_iter=8))
    runs = {}
    for mode in ("none", "mg_vic"):
        obs, launcher = drive_once(guided_setup(tmp_path, spec, mode, seed=NOVICE_SEED, world=WORLD), timeout_s=120)
        assert not launcher.failed
        assert obs.finished_s is not None, f"{mode}: the robot did not finish"
        assert set(obs.health) >= {"wheel", "teleop", "robot", "inference", "guidance"}
        runs[mode] = obs
    assert runs["none"].collisions >= 1
    assert runs["mg_vic"].collisions < runs["none"].collisions
    assert runs["mg_vic"].completion_time_s < runs["none"].completion_time_s
