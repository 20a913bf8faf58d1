"""What the simulated robot reports as pose and velocity: dead-reckoned wheel odometry with
skid-steer slip (default) or the true body (oracle); the study measures on the body."""

import dataclasses
import math

import numpy as np
import pytest

from lbg_net.bus.config import build
from lbg_net.errors import ConfigError
from lbg_net.sim.world.obstacles import World, WorldSpec
from lbg_net.sim.world.robot import OdometryParams, SimRobotBody, SimRobotParams

OPEN = World(WorldSpec(goal_x_m=1000.0))


def drive(params: SimRobotParams, seconds: float, left=8.0, right=8.0, dt=0.02):
    body = SimRobotBody(OPEN, params)
    body.command(left, right)
    errors, dist = [], []
    for _ in range(int(seconds / dt)):
        body.step(dt)
        x, y, *_ = body.odometry
        errors.append(math.hypot(x - body.x, y - body.y))
        dist.append(math.hypot(body.x, body.y))
    return body, np.array(errors), np.array(dist)


def test_oracle_reports_the_body():
    body, err, _ = drive(SimRobotParams(odometry=OdometryParams(model="oracle")), 10.0, 6.0, 9.0)
    x, y, h, v, w = body.odometry
    assert (x, y, h) == (body.x, body.y, body.heading) and (v, w) == body.velocity
    assert err.max() == 0.0


def test_dead_reckoning_drifts_with_distance():
    at = {2.0: [], 8.0: []}
    for seed in range(12):
        body, err, dist = drive(SimRobotParams(seed=seed), 25.0)
        for d in at:
            at[d].append(err[np.searchsorted(dist, d)])
        assert body.odometry[:2] != (body.x, body.y)
    early, late = np.mean(at[2.0]), np.mean(at[8.0])
    assert 0 < early < late and late > 2 * early  # the error grows with the distance driven
    assert late < 0.15 * 8.0  # a few % of the distance, not nonsense


def test_drift_does_not_depend_on_the_step():
    def heading_error_sd(dt):
        hs = []
        for seed in range(30):
            p = SimRobotParams(seed=seed, odometry=OdometryParams(wheel_radius_error=0.0))
            body, _, _ = drive(p, 10.0, 6.0, 9.0, dt=dt)
            hs.append(body.odometry[2] - body.heading)
        return np.std(hs)
    a, b = heading_error_sd(0.02), heading_error_sd(0.005)
    assert a > 0 and 0.6 < b / a < 1.6


def test_reset_zeroes_odometry_at_the_start():
    body, _, _ = drive(SimRobotParams(seed=1), 5.0)
    body.reset()
    assert body.odometry == (*OPEN.spec.start, 0.0, 0.0)


def test_bad_odometry_names_the_key():
    with pytest.raises(ConfigError, match=r"x\.yaml: robot\.odometry\.model: must be one of dead_reckoning, oracle"):
        build(SimRobotParams, {"odometry": {"model": "gps"}}, file="x.yaml", key="robot")
    with pytest.raises(ConfigError, match=r"robot\.odometry\.slip_noise"):
        build(SimRobotParams, {"odometry": {"slip_noise": -0.1}}, file="x.yaml", key="robot")


def test_run_drive_reports_odometry_and_measures_the_body(tmp_path):
    from lbg_net.sim.operators.driver import preset
    from lbg_net.trials.drive import DriveSetup, obstacles_hit, run_drive
    from tests.conftest import short_slalom

    setup = DriveSetup.from_world_file(short_slalom(tmp_path, 3.0), max_time_s=20.0)
    dead = run_drive(setup, preset("novice", 3), seed=3)
    oracle = run_drive(dataclasses.replace(setup, odometry=OdometryParams(model="oracle")), preset("novice", 3), seed=3)
    for tr in (dead, oracle):
        assert tr.obstacles_hit == obstacles_hit(setup.world, tr.data["x_true"], tr.data["y_true"])
    assert np.array_equal(oracle.data["x"], oracle.data["x_true"]) and np.array_equal(oracle.data["y"], oracle.data["y_true"])
    drift = np.hypot(dead.data["x"] - dead.data["x_true"], dead.data["y"] - dead.data["y_true"])
    assert drift[-1] > 0.005 and drift[-1] > drift[len(drift) // 4]
    # the messages the models are fed carry the odometry
    k = len(dead.data["t"]) - 1
    assert dead.messages_at(k)["robot"].x_m == dead.data["x"][k] != dead.data["x_true"][k]
