"""StylusGuidance commands against hand-computed values: K per mode, zero gain without
inference output, the path piece holding the closest point, device limits."""

import math

import numpy as np
import pytest

from lbg_net.bus.config import build
from lbg_net.control.limits import StylusLimits
from lbg_net.control.paths import Polyline
from lbg_net.control.stylus_render import StylusRenderer
from lbg_net.errors import ConfigError
from lbg_net.guidance.inference import InferenceOutput
from lbg_net.bus.messages import StylusImpedanceCommand, StylusState, decode, encode
from lbg_net.guidance.stylus import ReferencePathConfig, StylusGuidance, StylusGuidanceConfig

# a 10-vertex zig-zag: long enough that the piece is a strict part of it
ZIGZAG = np.array([[0.01 * i, 0.01 * (i % 2), 0.0] for i in range(10)])


def state(x, v=(0.0, 0.0, 0.0)):
    return StylusState(
        seq=0,
        stamp_s=0.0,
        position_m=tuple(x),
        velocity_m_s=tuple(v),
        force_n=(0.0, 0.0, 0.0),
        buttons=0,
        fault=0,
    )


def output(k):
    return InferenceOutput(
        model_names=("stiffness:hmm_right",), scores=(-12.0,), stiffness=k, damping=0.0
    )


def guidance(mode, path=ZIGZAG, **kw):
    return StylusGuidance(StylusGuidanceConfig(mode=mode, **kw), path)


@pytest.mark.parametrize(
    "mode, out, expected",
    [
        ("none", output(150.0), 0.0),
        ("constant", None, 118.0),  # CS-HG ignores the models
        ("constant", output(5.0), 118.0),
        ("hmm", output(150.0), 150.0),  # the engine's modulated, filtered gain as is
        ("hcrf", output(37.5), 37.5),
        ("hmm", None, 0.0),  # stale/missing inference output: no guidance
        ("hcrf", None, 0.0),
    ],
)
def test_stiffness_per_mode(mode, out, expected):
    cmd = guidance(mode).command(1.0, 7, out, state((0.02, 0.0, 0.0)))
    assert cmd.stiffness == expected
    assert cmd.seq == 7 and cmd.stamp_s == 1.0
    assert cmd.valid_until_s == pytest.approx(1.1)
    assert (cmd.force_limit > 0) == (expected > 0)


def test_learned_gain_is_clamped_to_the_device_and_never_nan():
    g = guidance("hmm", limits=StylusLimits(k_max=200.0))
    assert g.command(0.0, 0, output(1e4), state((0, 0, 0))).stiffness == 200.0
    assert g.command(0.0, 0, output(-5.0), state((0, 0, 0))).stiffness == 0.0
    assert g.command(0.0, 0, output(math.nan), state((0, 0, 0))).stiffness == 0.0


def test_constant_gain_damping_and_force_limit_clamped():
    g = guidance(
        "constant",
        constant_stiffness=500.0,
        damping=9.0,
        force_limit=50.0,
        limits=StylusLimits(k_max=222.0, b_max=2.0, force_peak=3.3),
    )
    cmd = g.command(0.0, 0, None, state((0, 0, 0)))
    assert (cmd.stiffness, cmd.damping, cmd.force_limit) == (222.0, 2.0, 3.3)


def test_zero_gain_command_carries_no_damping_or_force():
    cmd = guidance("hmm", damping=1.0).command(0.0, 0, None, state((0, 0, 0)))
    assert (cmd.stiffness, cmd.damping, cmd.force_limit) == (0.0, 0.0, 0.0)


@pytest.mark.parametrize(
    "x", [(0.0, 0.0, 0.0), (0.043, 0.004, 0.002), (0.085, 0.012, -0.01), (0.2, 0.0, 0.0)]
)
def test_piece_holds_the_closest_point_and_is_small(x):
    g = guidance("constant")
    cmd = g.command(0.0, 0, None, state(x))
    piece = np.array(cmd.path_m).reshape(-1, 3)
    assert len(piece) <= 1 + 3 + 2
    assert len(piece) < len(ZIGZAG)
    full = Polyline(ZIGZAG).closest(np.array(x))
    local = Polyline(piece).closest(np.array(x))
    np.testing.assert_allclose(local.point, full.point, atol=1e-12)


def test_device_renders_the_hand_computed_force_from_the_command():
    # tool 4 mm above the first (x-axis) segment of a square: f = -K (x - x_d)
    square = np.array([[0, 0, 0], [0.1, 0, 0], [0.1, 0.1, 0], [0, 0.1, 0], [0, 0, 0]], float)
    cmd = guidance("constant", path=square).command(0.0, 0, None, state((0.05, -0.004, 0.0)))
    cmd = decode(encode(cmd), StylusImpedanceCommand)  # survives the bus codec
    r = StylusRenderer()
    r.set_command(cmd, 0.0)
    f = r.force(np.array([0.05, -0.004, 0.0]), np.zeros(3), 0.01)
    np.testing.assert_allclose(f, [0.0, 118.0 * 0.004, 0.0], atol=1e-9)


def test_no_tool_position_no_command():
    g = guidance("constant")
    assert g.command(0.0, 0, None, None) is None
    assert g.command(0.0, 0, None, state((math.nan, 0.0, 0.0))) is None


def test_reference_path_from_task_and_files(tmp_path):
    square = ReferencePathConfig(task="square", side_m=0.04).points()
    assert square.shape == (5, 3) and np.ptp(square[:, 0]) == pytest.approx(0.04)
    np.save(tmp_path / "p.npy", ZIGZAG)
    (tmp_path / "p.csv").write_text("x,y,z\n" + "\n".join(",".join(map(str, r)) for r in ZIGZAG))
    for name in ("p.npy", "p.csv"):
        cfg = build(
            StylusGuidanceConfig,
            {"mode": "hmm", "path": {"task": None, "file": name}},
            file=str(tmp_path / "setup.yaml"),
        )
        np.testing.assert_allclose(StylusGuidance(cfg).path.points, ZIGZAG)
    (tmp_path / "bad.csv").write_text("1,2\n3,4\n")
    with pytest.raises(ConfigError, match="bad.csv"):
        StylusGuidance(
            StylusGuidanceConfig(path=ReferencePathConfig(task=None, file=tmp_path / "bad.csv"))
        )


def test_config_errors_name_the_key():
    with pytest.raises(ConfigError, match="mode"):
        build(StylusGuidanceConfig, {"mode": "sometimes"}, file="g.yaml")
    with pytest.raises(ConfigError, match="exactly one"):
        build(StylusGuidanceConfig, {"path": {"task": "square", "file": "x.npy"}}, file="g.yaml")
    with pytest.raises(ConfigError, match="damping"):
        build(StylusGuidanceConfig, {"damping": -1.0}, file="g.yaml")
