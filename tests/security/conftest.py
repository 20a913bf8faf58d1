import pytest

from lbg_net.security.certs import init_dev_pki


@pytest.fixture(scope="session")
def pki(tmp_path_factory):
    """A development CA with the default leaves, and a second, unrelated CA."""
    root = tmp_path_factory.mktemp("pki")
    ids = init_dev_pki(root / "main")
    other = init_dev_pki(root / "other", leaves={"operator": "operator.rig1"})
    return {"dir": root / "main", "ca": root / "main" / "ca.crt", "ids": ids,
            "other_ca": root / "other" / "ca.crt", "other": other}


@pytest.fixture
def acl_bus(pki):
    """``bus(who)``: a rig1 Bus of identity ``who`` (mutual TLS), a client of a real router
    enforcing the rig's ACL (profile ``mtls_acl``); all closed after the test."""
    import zenoh

    from lbg_net.bus.transport import Bus, zenoh_config
    from lbg_net.ops.launch import free_port
    from lbg_net.security.profiles import client_session, router_session

    endpoint = f"tls/127.0.0.1:{free_port()}"
    router = zenoh.open(zenoh_config(router_session("mtls_acl", pki["dir"], endpoint)))
    buses = []

    def bus(who: str) -> Bus:
        buses.append(Bus.open(client_session("mtls_acl", pki["dir"], endpoint, who), "rig1"))
        return buses[-1]

    try:
        yield bus
    finally:
        for b in reversed(buses):
            b.close()
        router.close()
