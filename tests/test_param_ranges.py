"""Every numeric param of the guidance, inference and device services has a range: the
setup loader refuses a value outside it, naming the file, the key and the range (the
same check refuses a live ``lbg-net param set``, tests/test_params.py)."""

from __future__ import annotations

import re
from pathlib import Path

import pytest
import yaml

from lbg_net.errors import ConfigError
from lbg_net.services import load_setup

ROOT = Path(__file__).resolve().parents[1]
WORLD = ROOT / "configs" / "worlds" / "slalom.yaml"

# (kind, driver, params, the key that is wrong, the reason)
CASES = [
    ("wheel_guidance", None, {"stale_s": -1}, "stale_s", "must be in (0, 60] (got -1"),
    ("wheel_guidance", None, {"stale_s": 0}, "stale_s", "must be in (0, 60]"),
    ("wheel_guidance", None, {"rate_hz": 0}, "rate_hz", "must be in (0, 10000]"),
    ("stylus_guidance", None, {"stale_s": 100}, "stale_s", "must be in (0, 60] (got 100"),
    ("wheel_guidance", None, {"wheel": {"obstacle": {"lateral_floor_m": 0}}}, "lateral_floor_m",
     "must be in (0, 100]"),
    ("wheel_guidance", None, {"wheel": {"obstacle": {"range_max_m": 0.05}}}, "range_max_m",
     "must be in (0.1, 100]"),
    ("wheel_guidance", None, {"wheel": {"obstacle": {"pedal_without_obstacle": 2}}}, "pedal_without_obstacle",
     "must be in [0, 1]"),
    ("wheel", "sim", {"rate_hz": -500}, "rate_hz", "must be in (0, 100000]"),
    ("wheel", "sim", {"command_max_rate_hz": 0}, "command_max_rate_hz", "must be in (0, 100000]"),
    ("wheel", "sim", {"late_threshold_s": 0}, "late_threshold_s", "must be in (0, 1]"),
    ("wheel", "sim", {"publish_every": 0}, "publish_every", "must be in [1, 1000]"),
    ("wheel", "sim", {"fade_s": -0.1}, "fade_s", "must be in [0, 10]"),
    ("wheel", "sim", {"robot_stale_s": 0}, "robot_stale_s", "must be in (0, 60]"),
    ("wheel", "sim", {"operator": {"world": str(WORLD), "plan_rate_hz": 0}}, "plan_rate_hz",
     "must be in (0, 10000]"),
    ("phantom", "sim", {"rate_hz": 0}, "rate_hz", "must be in (0, 100000]"),
    ("phantom", "sim", {"fade_s": -1}, "fade_s", "must be in [0, 10]"),
    ("phantom", "sim", {"late_threshold_s": -1}, "late_threshold_s", "must be in (0, 1]"),
    ("robot", "sim", {"timeout_s": -0.25}, "timeout_s", "must be in (0, 60]"),
    ("robot", "sim", {"max_linear_m_s": 0}, "max_linear_m_s", "must be in (0, 10]"),
    ("robot", "sim", {"max_angular_rad_s": -1}, "max_angular_rad_s", "must be in (0, 100]"),
    ("robot", "sim", {"drive_max_rate_hz": 0}, "drive_max_rate_hz", "must be in (0, 10000]"),
    ("robot", "sim", {"episode": -1}, "episode", "must be in [0,"),
    ("teleop", None, {"rate_hz": 0}, "rate_hz", "must be in (0, 10000]"),
    ("teleop", None, {"state_timeout_s": 0}, "state_timeout_s", "must be in (0, 60]"),
]


def write_setup(tmp_path: Path, kind: str, driver: str | None, params: dict) -> Path:
    entry = {"kind": kind, "params": params}
    if driver is not None:
        entry["driver"] = driver
    if kind == "robot":
        entry["device"] = {"world": str(WORLD)}
    path = tmp_path / "setup.yaml"
    path.write_text(yaml.safe_dump({"rig": "rig1", "services": {"svc": entry}}))
    return path


@pytest.mark.parametrize("kind, driver, params, key, reason", CASES, ids=[f"{c[0]}-{c[3]}" for c in CASES])
def test_out_of_range_params_are_refused_by_the_loader(tmp_path, kind, driver, params, key, reason):
    path = write_setup(tmp_path, kind, driver, params)
    with pytest.raises(ConfigError) as err:
        load_setup(path)
    text = str(err.value)
    assert text.startswith(f"{path}: services.svc.params") and f"{key} {reason}" in text


@pytest.mark.parametrize("kind, driver", [("wheel_guidance", None), ("wheel", "sim"), ("phantom", "sim"),
                                          ("robot", "sim"), ("teleop", None)])
def test_the_defaults_are_in_range(tmp_path, kind, driver):
    load_setup(write_setup(tmp_path, kind, driver, {}))


def test_inference_rate_and_staleness_are_checked(tmp_path):
    from lbg_net.bus.config import build
    from services.inference import InferenceParams

    spec = tmp_path / "spec.yaml"
    spec.write_text("{}")
    assert build(InferenceParams, {"spec": str(spec)}).stale_s == 0.1
    for field, bad, reason in (("stale_s", -1, "(0, 60]"), ("rate_hz", 0, "(0, 10000]")):
        with pytest.raises(ConfigError, match=re.escape(f"s.yaml: x: {field} must be in {reason}")):
            build(InferenceParams, {"spec": str(spec), field: bad}, file="s.yaml", key="x")
