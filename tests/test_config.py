from pathlib import Path

import pytest

from lbg_net.bus.config import SessionConfig, build, service_params
from lbg_net.services import load_setup
from lbg_net.errors import ConfigError
from lbg_net.ops.launch import Launcher

CONFIGS = Path(__file__).resolve().parents[1] / "configs"


def write(tmp_path, text, name="setup.yaml"):
    p = tmp_path / name
    p.write_text(text)
    return p


def test_shipped_sim_config_loads():
    setup = load_setup(CONFIGS / "sim_teleop.yaml")
    assert setup.rig == "rig1"
    assert set(setup.services) >= {"wheel", "teleop", "robot", "guidance"}
    assert setup.session.multicast is False


def test_bad_yaml_names_file_and_line(tmp_path):
    p = write(tmp_path, "rig: a\nservices: [\n")
    with pytest.raises(ConfigError) as info:
        load_setup(p)
    assert str(p) in str(info.value) and "line" in str(info.value)


def test_missing_file():
    with pytest.raises(ConfigError, match="file not found"):
        load_setup("/nonexistent/x.yaml")


def test_unknown_service_kind_names_key(tmp_path):
    p = write(tmp_path, "rig: a\nservices:\n  foo: {kind: warp_drive}\n")
    with pytest.raises(ConfigError) as info:
        load_setup(p)
    msg = str(info.value)
    assert "services.foo.kind" in msg and "warp_drive" in msg and "teleop" in msg


def test_unknown_driver_names_key(tmp_path):
    p = write(tmp_path, "rig: a\nservices:\n  w: {kind: wheel, driver: magic}\n")
    with pytest.raises(ConfigError, match=r"services\.w\.driver.*magic"):
        load_setup(p)


def test_bad_param_type_and_unknown_key(tmp_path):
    p = write(tmp_path, "rig: a\nservices:\n  r: {kind: teleop, params: {rate_hz: fast}}\n")
    with pytest.raises(ConfigError, match=r"services\.r\.params\.rate_hz: expected a number"):
        load_setup(p)
    p = write(tmp_path, "rig: a\nservices:\n  r: {kind: teleop, params: {rate: 5}}\n")
    with pytest.raises(ConfigError, match=r"services\.r\.params\.rate: unknown key"):
        load_setup(p)


def test_service_params_of_a_kind_name_the_service_key(tmp_path):
    from lbg_net.services.recorder import RecorderParams

    p = write(tmp_path, "rig: a\nservices:\n  rec: {kind: recorder, params: {keys: [lbg/a/**], max_queue: 77}}\n")
    params = service_params(p, "recorder", RecorderParams)
    assert params.keys == ("lbg/a/**",) and params.max_queue == 77
    assert service_params(p, "viewer", RecorderParams) == RecorderParams()  # none of that kind: defaults
    p = write(tmp_path, "rig: a\nservices:\n  rec: {kind: recorder, params: {max_queue: lots}}\n")
    with pytest.raises(ConfigError, match=r"services\.rec\.params\.max_queue: expected"):
        service_params(p, "recorder", RecorderParams)


def test_a_client_without_a_router_is_a_config_error(monkeypatch):
    from lbg_net.bus.transport import HUB_ENV, zenoh_config

    monkeypatch.delenv(HUB_ENV, raising=False)
    with pytest.raises(ConfigError, match=r"session\.connect: a client needs a router"):
        zenoh_config(SessionConfig(mode="client", listen=(), connect=()))
    zenoh_config(SessionConfig(mode="client", listen=(), connect=()), extra_connect=("tcp/127.0.0.1:9",))
    p = Path(__file__).resolve().parents[1] / "configs" / "sim_teleop.yaml"
    assert load_setup(p).session.mode == "client"  # the shipped single-host setups: clients of the hub


def test_missing_world_file_stops_launch(tmp_path):
    p = write(tmp_path, "rig: a\nservices:\n  r: {kind: robot, driver: sim, device: {world: nope.yaml}}\n")
    with pytest.raises(ConfigError) as info:
        Launcher(p)
    assert "world file not found" in str(info.value) and "nope.yaml" in str(info.value)


def test_relative_paths_resolve_against_config(tmp_path):
    (tmp_path / "w.yaml").write_text("goal_x_m: 3.0\n")
    p = write(tmp_path, "rig: a\nservices:\n  r: {kind: robot, driver: sim, device: {world: w.yaml}}\n")
    load_setup(p)  # would raise if the world were resolved against the cwd


def test_range_checks_in_post_init():
    with pytest.raises(ConfigError, match="lease_ms must be > 0"):
        build(SessionConfig, {"lease_ms": 0}, file="f.yaml", key="session")
    with pytest.raises(ConfigError, match=r"f\.yaml: session\.mode: must be one of"):
        build(SessionConfig, {"mode": "mesh"}, file="f.yaml", key="session")


def test_launch_only_unknown_service(tmp_path):
    with pytest.raises(ConfigError, match="no service 'ghost'"):
        Launcher(CONFIGS / "sim_teleop.yaml", only=["ghost"])
