"""Random slalom tracks: seeded, passable, slalom-shaped; impossible configs and
overlapping train/test seeds fail naming the config key."""

from __future__ import annotations

import numpy as np
import pytest

from lbg_net.bus.config import build
from lbg_net.errors import ConfigError
from lbg_net.sim.operators.driver import preset
from lbg_net.sim.world.obstacles import World
from lbg_net.sim.world.tracks import (TrackConfig, certificate_clearance, check_disjoint, gap_centres, generate_track,
                                      write_world)
from lbg_net.study.ch4 import Ch4Config
from lbg_net.trials.drive import DriveSetup, run_drive

CFG = TrackConfig()


def test_a_seed_is_always_the_same_track_and_seeds_differ():
    assert generate_track(CFG, 7) == generate_track(CFG, 7)
    circles = {generate_track(CFG, s).circles for s in range(20)}
    assert len(circles) == 20


@pytest.mark.parametrize("seed", range(0, 40, 3))
def test_generated_tracks_are_passable_slaloms_within_bounds(seed):
    spec = generate_track(CFG, seed)
    world = World(spec)
    xs = [c[0] for c in spec.circles]
    sides = np.sign([c[1] for c in spec.circles])
    assert len(spec.circles) == CFG.cones
    assert sides[0] == 1 and np.all(sides[1:] == -sides[:-1])          # first left, then alternating
    assert np.all(np.diff(xs) >= CFG.spacing_m[0] - 1e-9) and np.all(np.diff(xs) <= CFG.spacing_m[1] + 1e-9)
    for x, y, r in spec.circles:
        assert CFG.radius_m[0] - 1e-9 <= r <= CFG.radius_m[1] + 1e-9
        assert abs(y) + r <= CFG.corridor_half_width_m
        assert CFG.corridor_half_width_m + abs(y) - r >= CFG.min_gap_m  # the passing side is wide enough
    # a path through the gap centres keeps the robot clear of everything: passable by construction
    assert certificate_clearance(world) >= CFG.robot_radius_m + CFG.clearance_margin_m
    assert spec.goal_x_m == pytest.approx(xs[-1] + CFG.goal_after_m, abs=1e-3)


def test_an_expert_drives_generated_tracks_to_the_goal():
    base = DriveSetup(World(generate_track(CFG, 0)), max_time_s=60)
    for seed in (1, 2):
        trial = run_drive(base.on(generate_track(CFG, seed)), preset("expert", seed), seed=seed)
        assert trial.finished and trial.collisions == 0, (seed, trial.collisions)
        assert trial.meta["world"] == f"track_{seed}"


def test_gap_centres_are_midway_between_cone_and_wall():
    (x, y), = gap_centres([(2.0, 0.3, 0.2)], 1.2)
    assert (x, y) == pytest.approx((2.0, ((0.3 - 0.2) + (-1.2)) / 2))


def test_written_track_loads_back(tmp_path):
    spec = generate_track(CFG, 11)
    again = World.load(write_world(spec, tmp_path / "t.yaml")).spec
    assert again.circles == spec.circles and again.segments == spec.segments and again.goal_x_m == spec.goal_x_m


def test_a_generator_that_cannot_place_cones_names_the_key():
    tight = TrackConfig(lateral_m=(0.0, 0.05), radius_m=(0.5, 0.6), min_gap_m=0.7, max_attempts=20)
    with pytest.raises(ConfigError) as err:
        generate_track(tight, 0, key="tracks")
    assert err.value.key == "tracks.min_gap_m" and "could not place" in str(err.value)
    crowded = TrackConfig(spacing_m=(0.3, 0.4), max_attempts=20)
    with pytest.raises(ConfigError) as err:
        generate_track(crowded, 0, key="training.tracks")
    assert err.value.key == "training.tracks.spacing_m"


def test_impossible_track_configs_fail_at_load_naming_the_key():
    with pytest.raises(ConfigError) as err:
        build(Ch4Config, {"tracks": {"corridor_half_width_m": 0.4, "min_gap_m": 0.9}}, file="x.yaml")
    assert err.value.key == "tracks.min_gap_m" and err.value.file == "x.yaml"
    with pytest.raises(ConfigError) as err:
        build(Ch4Config, {"tracks": {"min_gap_m": 0.3}}, file="x.yaml")  # not wider than the robot
    assert err.value.key == "tracks.min_gap_m"
    with pytest.raises(ConfigError) as err:
        build(Ch4Config, {"tracks": {"spacing_m": [2.0, 1.0]}}, file="x.yaml")
    assert err.value.key == "tracks.spacing_m"


def test_overlapping_training_and_test_track_seeds_are_refused():
    check_disjoint([10_000, 10_001], [0, 1, 2])
    with pytest.raises(ConfigError) as err:
        check_disjoint([3, 4], [0, 1, 2, 3], key="track_seed")
    assert err.value.key == "track_seed" and "[3]" in str(err.value)
