"""`lbg-net study run` takes the identity options every tool has (--pki, --identity,
--user, --password-file) and the live executor joins the setup's hub with them: on a
tls/ hub with the experimenter's leaf (mutual TLS), with user/password on a user router."""

from __future__ import annotations

import pytest

from lbg_net.cli import build_parser
from lbg_net.commands.introspect import tool_security
from lbg_net.errors import ConfigError
from lbg_net.ops.study_live import LiveExecutor
from lbg_net.study.protocol.schema import load_protocol

from .test_protocol_live import protocol_file


@pytest.fixture(scope="module")
def pki(tmp_path_factory):
    from lbg_net.security.certs import init_dev_pki

    root = tmp_path_factory.mktemp("pki")
    init_dev_pki(root)
    return {"dir": root}


def executor_for(tmp_path, *options):
    path = protocol_file(tmp_path)
    args = build_parser().parse_args(["study", "run", str(path), "--subject", "S01", *options])
    return LiveExecutor(load_protocol(path), str(path), tmp_path / "store", "S01",
                        security=lambda endpoints: tool_security(args, endpoints)), args


def test_study_run_joins_a_tls_hub_as_the_experimenter(tmp_path, pki):
    executor, args = executor_for(tmp_path, "--pki", str(pki["dir"]))
    assert args.identity == "experimenter"
    cfg = executor.session_config("tls/127.0.0.1:7447")
    assert cfg.connect == ("tls/127.0.0.1:7447",) and cfg.mode == "client"
    assert cfg.tls.mutual and cfg.tls.cert == pki["dir"] / "experimenter.crt"
    assert cfg.tls.root_ca == pki["dir"] / "ca.crt"
    assert executor.session_config("tcp/127.0.0.1:7447").tls is None   # an open hub: no TLS


def test_study_run_user_and_password(tmp_path, monkeypatch):
    pw = tmp_path / "pw"
    pw.write_text("secret\n")
    executor, _ = executor_for(tmp_path, "--user", "experimenter-rig1", "--password-file", str(pw))
    auth = executor.session_config("tcp/127.0.0.1:7447").auth
    assert (auth.user, auth.password) == ("experimenter-rig1", "secret")


def test_a_tls_hub_without_pki_is_a_clear_error(tmp_path):
    executor, _ = executor_for(tmp_path)
    with pytest.raises(ConfigError, match="a TLS endpoint needs --pki DIR"):
        executor.session_config("tls/127.0.0.1:7447")
