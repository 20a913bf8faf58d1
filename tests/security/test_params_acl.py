"""Live parameters behind a real router with the rig's ACL (mutual TLS, and user/password):
only the experimenter's identity gets and sets them; every other member's query goes
unanswered and changes nothing."""

from __future__ import annotations

import threading

import pytest
import zenoh

from lbg_net.bus.params import ParamClient, ParamTimeout
from lbg_net.bus.transport import Bus, zenoh_config
from lbg_net.guidance.wheel import WheelGuidanceConfig
from lbg_net.ops.launch import free_port
from lbg_net.security.profiles import DEV_USERS, client_session, router_session, write_users
from lbg_net.services.wheel_guidance import WheelGuidanceParams, WheelGuidanceService
from lbg_net.testing import wait_for


def _answers(client: ParamClient) -> bool:
    try:
        return client.get("guidance", "mode") is not None
    except ParamTimeout:
        return False


@pytest.mark.parametrize("profile", ["mtls_acl", "usrpwd_acl"])
def test_only_the_experimenter_gets_and_sets_parameters(pki, tmp_path, profile):
    endpoint = f"tls/127.0.0.1:{free_port()}"
    users = write_users(tmp_path / "users.txt") if profile == "usrpwd_acl" else None
    router = zenoh.open(zenoh_config(router_session(profile, pki["dir"], endpoint, users_file=users)))

    def session(who: str):
        if profile == "mtls_acl":
            return client_session(profile, pki["dir"], endpoint, who)
        user = f"{who}-rig1"
        return client_session(profile, pki["dir"], endpoint, user=user, password=DEV_USERS[user])

    svc = WheelGuidanceService("guidance", "rig1", WheelGuidanceParams(wheel=WheelGuidanceConfig()),
                               Bus.open(session("compute"), "rig1"))
    thread = threading.Thread(target=svc.run, daemon=True)
    thread.start()
    buses = []
    try:
        experimenter = ParamClient(buses.append(Bus.open(session("experimenter"), "rig1")) or buses[-1], "rig1")
        assert wait_for(lambda: _answers(experimenter), timeout=15), "the experimenter gets no answer"
        assert experimenter.set("guidance", "mode", "constant") == "constant"
        assert svc.params.mode == "constant"
        for who in ("monitor", "operator", "compute"):
            other = ParamClient(buses.append(Bus.open(session(who), "rig1")) or buses[-1], "rig1", timeout_s=1.0)
            with pytest.raises(ParamTimeout):
                other.get("guidance", "mode")
            with pytest.raises(ParamTimeout):
                other.set("guidance", "mode", "none")
            assert svc.params.mode == "constant", who
        assert experimenter.get("guidance", "mode") == "constant"
    finally:
        svc.request_stop()
        thread.join(10)
        for b in buses:
            b.close()
        router.close()
