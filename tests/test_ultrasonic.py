"""The ultrasonic models: the DaNI's range-only PING))) on a pan servo (default) and the
oracle fan (nearest hit's distance and ray bearing, kept bit-identical as an option)."""

import json
import math
import re
import shutil
from pathlib import Path

import numpy as np
import pytest

from lbg_net.errors import ConfigError
from lbg_net.services import load_setup
from lbg_net.sim.world.obstacles import (PAN_HALF_RANGE_RAD, PAN_RATE_RAD_S, PING_BEAM_WIDTH_RAD, PING_HZ,
                                         Ultrasonic, UltrasonicParams, World, WorldSpec)
from lbg_net.sim.world.robot import OdometryParams, SimRobotBody, SimRobotParams

HERE = Path(__file__).resolve().parent
CONFIGS = HERE.parent / "configs"


def test_defaults_are_the_device_figures():
    p = UltrasonicParams()
    assert p.model == "pan_sweep"
    assert p.range_m == 3.0 and p.min_range_m == 0.02            # PING))) 2 cm .. 3 m
    assert p.ping_hz == PING_HZ == 50.0 and 1 / p.ping_hz >= 0.01945  # one echo cycle fits
    assert p.beam_width_rad == PING_BEAM_WIDTH_RAD == pytest.approx(math.radians(40))
    assert p.pan_half_range_rad == PAN_HALF_RANGE_RAD == pytest.approx(math.radians(65))
    assert p.pan_rate_rad_s == PAN_RATE_RAD_S == pytest.approx(math.radians(60) / 0.23)
    assert UltrasonicParams(model="oracle_fan").beam_width_rad == 1.0  # as before


def _world_with(target_xy, r=0.1):
    return World(WorldSpec(circles=((*target_xy, r),), goal_x_m=100.0))


def test_pan_sweep_reports_range_only_with_the_pan_angle_as_bearing():
    # a target 0.25 rad off the beam axis but inside the 0.70 rad cone: the oracle reports its
    # bearing, the PING))) reports the servo's angle (0 at t = 0)
    x, y = 1.5 * math.cos(0.25), 1.5 * math.sin(0.25)
    world = _world_with((x, y))
    ping = Ultrasonic(UltrasonicParams(noise_m=0.0), np.random.default_rng(0)).read(world, 0, 0, 0, t=0.0)
    fan = Ultrasonic(UltrasonicParams(model="oracle_fan", noise_m=0.0), np.random.default_rng(0)).read(world, 0, 0, 0, t=0.0)
    assert ping.valid and fan.valid
    assert ping.angle_rad == 0.0
    assert fan.angle_rad == pytest.approx(0.25, abs=0.05)
    assert ping.distance_m == pytest.approx(1.4, abs=0.01)  # nearest surface in the cone
    # the same target outside the cone (beam 0.3 rad): no echo
    narrow = Ultrasonic(UltrasonicParams(noise_m=0.0, beam_width_rad=0.3), np.random.default_rng(0))
    assert not narrow.read(world, 0, 0, 0, t=0.0).valid


def test_bearing_follows_the_triangle_sweep_at_the_stated_rate():
    p = UltrasonicParams()
    a, w = p.pan_half_range_rad, p.pan_rate_rad_s
    period = 4 * a / w
    ts = np.arange(0, 3 * period, 1 / p.ping_hz)
    angles = np.array([p.pan_angle(t) for t in ts])
    assert angles.max() <= a + 1e-12 and angles.min() >= -a - 1e-12
    assert angles.max() > a - w / p.ping_hz and angles.min() < -a + w / p.ping_hz  # reaches both ends
    steps = np.abs(np.diff(angles))
    assert np.all(steps <= w / p.ping_hz + 1e-9)  # never faster than the servo
    assert np.median(steps) == pytest.approx(w / p.ping_hz)
    assert p.pan_angle(0.0) == 0.0 and p.pan_angle(0.1) == pytest.approx(0.1 * w)  # centre, moving left
    assert p.pan_angle(period / 4) == pytest.approx(a) and p.pan_angle(3 * period / 4) == pytest.approx(-a)
    assert p.pan_angle(period + 0.1) == pytest.approx(p.pan_angle(0.1))
    # the body's echoes carry that sweep: a wall ahead echoes at every pan angle
    world = World(WorldSpec(segments=((1.0, -5.0, 1.0, 5.0),), goal_x_m=100.0))
    body = SimRobotBody(world, SimRobotParams("", ultrasonic=UltrasonicParams(noise_m=0.0)))
    got = []
    for k in range(100):
        body.step(0.02)
        got.append(body.sense().angle_rad)
    assert got == pytest.approx([p.pan_angle(0.02 * (k + 1)) for k in range(100)])
    body.reset()  # the sweep restarts deterministically
    body.step(0.02)
    assert body.sense().angle_rad == pytest.approx(got[0])


def test_pings_at_ping_hz_and_hold_between():
    world = World(WorldSpec(segments=((1.0, -5.0, 1.0, 5.0),), goal_x_m=100.0))
    body = SimRobotBody(world, SimRobotParams("", ultrasonic=UltrasonicParams(noise_m=0.01)))
    echoes = []
    for _ in range(499):  # t in (0, 0.998] at 500 Hz: pings at 0.02 k, k = 0..49
        body.step(0.002)
        echoes.append(body.sense())
    assert body.sensor.pings == 50  # 50 Hz
    changes = sum(a != b for a, b in zip(echoes, echoes[1:]))
    assert changes == 49  # the reading only changes at a ping (noise makes every ping differ)
    slow = SimRobotBody(world, SimRobotParams("", ultrasonic=UltrasonicParams(ping_hz=10.0)))
    for _ in range(499):
        slow.step(0.002)
        slow.sense()
    assert slow.sensor.pings == 10


def test_dropouts_counted_per_ping():
    world = World(WorldSpec(segments=((1.0, -5.0, 1.0, 5.0),), goal_x_m=100.0))
    body = SimRobotBody(world, SimRobotParams("", ultrasonic=UltrasonicParams(dropout=0.3), seed=4))
    invalid = 0
    for _ in range(2000):
        body.step(0.02)
        invalid += not body.sense().valid
    s = body.sensor
    assert s.pings == 2000 and invalid == s.dropouts  # the wall is always in range: only dropouts
    assert 0.3 * 2000 - 4 * math.sqrt(2000 * 0.21) < s.dropouts < 0.3 * 2000 + 4 * math.sqrt(2000 * 0.21)


def test_oracle_fan_unchanged():
    """Echoes of the oracle fan on a fixed world and seed, computed with the code before the
    pan_sweep model (tests/fixtures/oracle_fan_echoes.json)."""
    ref = json.loads((HERE / "fixtures" / "oracle_fan_echoes.json").read_text())
    world = World(WorldSpec(start=(0.0, 0.0, 0.0), goal_x_m=4.0, circles=tuple(map(tuple, ref["world"]["circles"])),
                            segments=tuple(map(tuple, ref["world"]["segments"]))))
    for case in ref["cases"]:
        p = UltrasonicParams(model="oracle_fan", **case["params"])
        # the body of the code before: it moves as its encoders say (odometry oracle)
        body = SimRobotBody(world, SimRobotParams("", ultrasonic=p, seed=3, odometry=OdometryParams(model="oracle")))
        body.command(3.0, 4.0)
        got = []
        for _ in range(150):
            body.step(0.02)
            e = body.sense()
            got.append([e.distance_m, e.angle_rad, bool(e.valid)])
        assert got == case["echoes"]  # bit-identical
    assert len({r[1] for r in ref["cases"][0]["echoes"]}) > 3  # the fixture moves across rays


@pytest.mark.parametrize("key, value", [("beam_width_rad", 0), ("pan_rate_rad_s", 0), ("ping_hz", 0),
                                        ("pan_half_range_rad", 0), ("pan_half_range_rad", 2.0),
                                        ("model", "lidar")])
def test_impossible_sensor_names_file_and_key(tmp_path, key, value):
    shutil.copytree(CONFIGS / "worlds", tmp_path / "worlds")
    text = (CONFIGS / "sim_teleop.yaml").read_text()
    text, n = re.subn(r"ultrasonic: \{[^}]*\}", f"ultrasonic: {{range_m: 3.0, {key}: {value!r}}}", text)
    assert n == 1
    bad = tmp_path / "bad.yaml"
    bad.write_text(text)
    with pytest.raises(ConfigError) as info:
        load_setup(bad)
    msg = str(info.value)
    assert str(bad) in msg and f"services.robot.device.ultrasonic.{key}:" in msg
