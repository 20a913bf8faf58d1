"""`lbg-net param` on a secured rig: behind a real router with the rig's ACL (mutual TLS, and
user/password), the CLI joins as the experimenter (``--pki DIR --identity experimenter.rig1``,
or ``--user experimenter-rig1 --password-file FILE``) and gets and sets the live parameters
of the operator station's wheel service and the compute host's guidance; as another member
its queries go unanswered and nothing changes; what cannot work is a clear error."""

from __future__ import annotations

import json
import threading

import pytest
import zenoh

from lbg_net.bus.params import ParamClient, ParamTimeout
from lbg_net.bus.transport import Bus, zenoh_config
from lbg_net.cli import main
from lbg_net.devices.wheel.sim import SimWheelPedal
from lbg_net.guidance.wheel import WheelGuidanceConfig
from lbg_net.ops.launch import free_port
from lbg_net.security.profiles import DEV_USERS, client_session, router_session, write_users
from lbg_net.services.wheel import WheelPedalParams, WheelPedalService
from lbg_net.services.wheel_guidance import WheelGuidanceParams, WheelGuidanceService
from lbg_net.testing import wait_for

RIG = "rig1"


class SecuredRig:
    """A ``profile`` router on loopback, the wheel service (operator station) and the guidance
    (compute host) joined to it with their own identities."""

    def __init__(self, profile: str, pki, tmp_path):
        self.profile, self.pki = profile, pki
        self.endpoint = f"tls/127.0.0.1:{free_port()}"
        users = write_users(tmp_path / "users.txt") if profile == "usrpwd_acl" else None
        self.router = zenoh.open(zenoh_config(router_session(profile, pki, self.endpoint, users_file=users)))
        self.services = [
            WheelPedalService("wheel", RIG, WheelPedalParams(), Bus.open(self.session("operator"), RIG),
                              SimWheelPedal()),
            WheelGuidanceService("guidance", RIG, WheelGuidanceParams(wheel=WheelGuidanceConfig()),
                                 Bus.open(self.session("compute"), RIG)),
        ]
        self.threads = [threading.Thread(target=s.run, daemon=True) for s in self.services]
        for t in self.threads:
            t.start()
        self.wheel, self.guidance = self.services
        # running: set up (its start-up e-stop query answered) and cycling, so a set is applied
        assert wait_for(lambda: all(s.state == "running" and s.loop.stats.report().cycles > 10
                                    for s in self.services), timeout=30), [s.state for s in self.services]
        probe = Bus.open(self.session("experimenter"), RIG)
        try:
            client = ParamClient(probe, RIG, timeout_s=1.0)
            for name in ("wheel", "guidance"):
                assert wait_for(lambda n=name: _answers(client, n), timeout=20), f"{name} never answers"
        finally:
            probe.close()

    def session(self, who: str):
        if self.profile == "mtls_acl":
            return client_session(self.profile, self.pki, self.endpoint, who)
        user = f"{who}-rig1"
        return client_session(self.profile, self.pki, self.endpoint, user=user, password=DEV_USERS[user])

    def close(self) -> None:
        for s in self.services:
            s.request_stop()
        for t in self.threads:
            t.join(10)
        self.router.close()


def _answers(client: ParamClient, service: str) -> bool:
    try:
        return client.get(service) is not None
    except ParamTimeout:
        return False


@pytest.fixture
def mtls_rig(pki, tmp_path):
    r = SecuredRig("mtls_acl", pki["dir"], tmp_path)
    yield r
    r.close()


def test_the_experimenter_sets_parameters_with_mutual_tls(mtls_rig, pki, capsys):
    join = ["--connect", mtls_rig.endpoint, "--rig", RIG, "--pki", str(pki["dir"]), "--timeout", "3"]
    # by the certificate's common name, as docs/parameters.md shows, and by its file stem
    assert main(["param", "set", "wheel", "steer_torque_limit_nm", "0.8", *join, "--identity",
                 "experimenter.rig1"]) == 0
    assert "wheel: steer_torque_limit_nm = 0.8 (applied)" in capsys.readouterr().out
    assert mtls_rig.wheel.device.live_torque_max_nm[0] == 0.8
    assert main(["param", "set", "guidance", "mode", "constant", *join, "--identity", "experimenter"]) == 0
    capsys.readouterr()
    assert mtls_rig.guidance.params.mode == "constant"
    assert main(["param", "get", "wheel", "steer_torque_limit_nm", *join, "--identity", "experimenter.rig1"]) == 0
    assert json.loads(capsys.readouterr().out) == 0.8

    # a value above the device's maximum: refused over the secured link too, nothing changed
    assert main(["param", "set", "wheel", "steer_torque_limit_nm", "9", *join, "--identity",
                 "experimenter.rig1"]) == 2
    assert "steer_torque_limit_nm must be in [0, 3] (got 9.0" in capsys.readouterr().err
    assert mtls_rig.wheel.device.live_torque_max_nm[0] == 0.8


@pytest.mark.parametrize("who", ["operator.rig1", "monitor.rig1", "compute.rig1"])
def test_another_member_gets_no_answer_and_changes_nothing(mtls_rig, pki, capsys, who):
    join = ["--connect", mtls_rig.endpoint, "--rig", RIG, "--pki", str(pki["dir"]), "--identity", who,
            "--timeout", "1"]
    assert main(["param", "set", "wheel", "steer_torque_limit_nm", "0.1", *join]) == 2
    err = capsys.readouterr().err
    assert "no answer to the set of lbg/rig1/@param/wheel/steer_torque_limit_nm within 1 s" in err
    assert mtls_rig.wheel.device.live_torque_max_nm[0] == 3.0 and mtls_rig.wheel.params.steer_torque_limit_nm is None


def test_the_experimenter_sets_parameters_with_user_and_password(pki, tmp_path, capsys, monkeypatch):
    rig = SecuredRig("usrpwd_acl", pki["dir"], tmp_path)
    try:
        join = ["--connect", rig.endpoint, "--rig", RIG, "--pki", str(pki["dir"]), "--timeout", "3"]
        secret = tmp_path / "experimenter.pw"
        secret.write_text(DEV_USERS["experimenter-rig1"] + "\n")
        assert main(["param", "set", "guidance", "mode", "constant", *join, "--user", "experimenter-rig1",
                     "--password-file", str(secret)]) == 0
        assert rig.guidance.params.mode == "constant"
        capsys.readouterr()
        monkeypatch.setenv("LBG_ZENOH_PASSWORD", DEV_USERS["monitor-rig1"])   # a member, not the experimenter
        assert main(["param", "set", "guidance", "mode", "none", *join[:-1], "1", "--user", "monitor-rig1"]) == 2
        assert "no answer to the set" in capsys.readouterr().err
        assert rig.guidance.params.mode == "constant"
    finally:
        rig.close()


@pytest.mark.parametrize("args,message", [
    ([], "a TLS endpoint needs --pki DIR"),
    (["--pki", "{pki}", "--identity", "nobody.rig1"], "--identity 'nobody.rig1': neither"),
    (["--pki", "{pki}", "--user", "experimenter-rig1"], "--user experimenter-rig1 needs a password"),
    (["--pki", "{pki}", "--user", "experimenter-rig1", "--password-file", "{pki}/missing.pw"],
     "--password-file {pki}/missing.pw: No such file or directory"),
])
def test_what_cannot_join_is_a_clear_error(pki, capsys, monkeypatch, args, message):
    monkeypatch.delenv("LBG_ZENOH_PASSWORD", raising=False)
    args = [a.format(pki=pki["dir"]) for a in args]
    endpoint = f"tls/127.0.0.1:{free_port()}"   # nothing listens: the error comes before any connect
    assert main(["param", "get", "wheel", "--connect", endpoint, "--rig", RIG, *args]) == 2
    assert message.format(pki=pki["dir"]) in capsys.readouterr().err
