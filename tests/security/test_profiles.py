"""Security profiles on real Zenoh sessions (loopback TLS): who can reach the robot."""

import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
import yaml
import zenoh

from lbg_net.bus.config import load_yaml
from lbg_net.errors import ConfigError
from lbg_net.ops.launch import free_port
from lbg_net.security.acl import build_acl, dev_spec
from lbg_net.security.profiles import (
    DEV_USERS,
    DeliveryCounter,
    client_session,
    router_session,
    try_drive_commands,
    write_users,
)
from lbg_net.security.router import load_router_config, open_router
from lbg_net.bus.transport import zenoh_config

REPO = Path(__file__).resolve().parents[2]
N = 50


@pytest.fixture
def endpoint():
    return f"tls/127.0.0.1:{free_port()}"


def _router(profile, pki, ep, users=None):
    return zenoh.open(zenoh_config(router_session(profile, pki["dir"], ep, users_file=users)))


@pytest.mark.parametrize("profile", ["tls", "mtls"])
def test_tls_profiles_carry_commands(pki, endpoint, profile):
    router = _router(profile, pki, endpoint)
    robot = DeliveryCounter(client_session(profile, pki["dir"], endpoint, "robot"))
    try:
        got, connected = try_drive_commands(robot, client_session(profile, pki["dir"], endpoint, "operator"), N)
        assert connected and got == N
        if profile == "mtls":
            got, connected = try_drive_commands(
                robot, client_session(profile, pki["dir"], endpoint, None, wait_for_router=False), N)
            assert not connected and got == 0
    finally:
        robot.close()
        router.close()


def test_mtls_acl_only_the_operator_drives(pki, endpoint):
    router = _router("mtls_acl", pki, endpoint)
    robot = DeliveryCounter(client_session("mtls_acl", pki["dir"], endpoint, "robot"))
    try:
        cases = {
            "operator": (client_session("mtls_acl", pki["dir"], endpoint, "operator"), N),
            "compute": (client_session("mtls_acl", pki["dir"], endpoint, "compute"), 0),   # wrong role
            "outsider": (client_session("mtls_acl", pki["dir"], endpoint, "outsider", wait_for_router=False), 0),
            "other CA": (client_session("mtls_acl", pki["other"]["operator"].cert.parent, endpoint, "operator",
                                        wait_for_router=False), 0),
        }
        for name, (cfg, expected) in cases.items():
            got, _ = try_drive_commands(robot, cfg, N, settle_s=0.2, drain_s=0.2)
            assert got == expected, name
    finally:
        robot.close()
        router.close()


def test_mtls_acl_robot_state_only_from_robot(pki, endpoint):
    """Only the robot host may publish robot state; liveliness tokens only for one's own services."""
    router = _router("mtls_acl", pki, endpoint)
    watcher = zenoh.open(zenoh_config(client_session("mtls_acl", pki["dir"], endpoint, "monitor")))
    states, tokens = [], []
    watcher.declare_subscriber("lbg/rig1/robot/state", lambda s: states.append(1))
    watcher.liveliness().declare_subscriber("lbg/rig1/@alive/*", lambda s: tokens.append(str(s.key_expr)),
                                            history=True)
    try:
        for name in ("operator", "robot"):
            s = zenoh.open(zenoh_config(client_session("mtls_acl", pki["dir"], endpoint, name)))
            s.liveliness().declare_token("lbg/rig1/@alive/robot")
            time.sleep(0.2)
            for _ in range(20):
                s.put("lbg/rig1/robot/state", b"x")
            time.sleep(0.2)
            s.close()
            if name == "operator":
                assert states == [] and tokens == []
        assert len(states) == 20 and tokens == ["lbg/rig1/@alive/robot"] * len(tokens) and tokens
    finally:
        watcher.close()
        router.close()


def test_usrpwd_acl(pki, endpoint, tmp_path):
    users = write_users(tmp_path / "users.txt", {**DEV_USERS, "guest": "guest-pw"})
    router = _router("usrpwd_acl", pki, endpoint, users)
    robot = DeliveryCounter(client_session("usrpwd_acl", pki["dir"], endpoint, user="robot-rig1",
                                           password=DEV_USERS["robot-rig1"]))
    try:
        ok = client_session("usrpwd_acl", pki["dir"], endpoint, user="operator-rig1",
                            password=DEV_USERS["operator-rig1"])
        assert try_drive_commands(robot, ok, N)[0] == N
        for user, password in (("operator-rig1", "wrong"), ("guest", "guest-pw"), (None, None)):
            cfg = client_session("usrpwd_acl", pki["dir"], endpoint, user=user, password=password,
                                 wait_for_router=False)
            assert try_drive_commands(robot, cfg, N, settle_s=0.2, drain_s=0.2)[0] == 0, user
    finally:
        robot.close()
        router.close()


def test_shipped_acl_is_the_generated_one():
    shipped = load_yaml(REPO / "configs" / "security" / "acl_rig1.yaml")
    assert shipped == build_acl(dev_spec("rig1"))
    assert shipped["default_permission"] == "deny"


@pytest.mark.parametrize("name", ["router_tls", "router_mtls", "router_usrpwd", "router_mtls_acl",
                                  "router_usrpwd_acl"])
def test_shipped_router_profiles_open(pki, tmp_path, name):
    """Each shipped profile opens as a router once `lbg-net certs init` has made pki/."""
    shutil.copytree(REPO / "configs" / "security", tmp_path / "security")
    shutil.copytree(pki["dir"], tmp_path / "security" / "pki")
    path = tmp_path / "security" / f"{name}.yaml"
    data = yaml.safe_load(path.read_text())
    data["session"]["listen"] = [f"tls/127.0.0.1:{free_port()}"]
    path.write_text(yaml.safe_dump(data))
    cfg = load_router_config(path)
    assert cfg.mode == "router"
    open_router(cfg, source=str(path)).close()


def test_router_with_wrong_key_says_which_file(pki, tmp_path):
    shutil.copytree(REPO / "configs" / "security", tmp_path / "security")
    shutil.copytree(pki["dir"], tmp_path / "security" / "pki")
    (tmp_path / "security" / "pki" / "operator.key").replace(tmp_path / "security" / "pki" / "router.key")
    path = tmp_path / "security" / "router_mtls.yaml"
    with pytest.raises(ConfigError) as err:
        open_router(load_router_config(path), source=str(path))
    assert err.value.file.endswith("pki/router.key") and "does not match" in str(err.value)
    (tmp_path / "security" / "pki" / "ca.crt").unlink()
    proc = subprocess.run([sys.executable, "-m", "lbg_net.cli", "router", str(path)], capture_output=True,
                          text=True, timeout=30, check=False)
    assert proc.returncode == 2 and "ca.crt" in proc.stderr and "not found" in proc.stderr


def test_router_command_runs_until_sigterm(pki, tmp_path):
    ep = f"tls/127.0.0.1:{free_port()}"
    shutil.copytree(pki["dir"], tmp_path / "pki")
    path = tmp_path / "router.yaml"
    path.write_text(yaml.safe_dump({"session": {"listen": [ep], "multicast": False, "tls": {
        "root_ca": "pki/ca.crt", "cert": "pki/router.crt", "key": "pki/router.key", "mutual": True}}}))
    proc = subprocess.Popen([sys.executable, "-m", "lbg_net.cli", "router", str(path)], stdout=subprocess.PIPE,
                            stderr=subprocess.STDOUT, text=True)
    try:
        assert "listening on " + ep in proc.stdout.readline()
        robot = DeliveryCounter(client_session("mtls", pki["dir"], ep, "robot"))
        try:
            assert try_drive_commands(robot, client_session("mtls", pki["dir"], ep, "operator"), N)[0] == N
        finally:
            robot.close()
        proc.send_signal(signal.SIGTERM)
        assert proc.wait(10) == 0
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
