"""Development PKI and the pre-flight checks of certificate/key files."""

import ipaddress
import shutil

import pytest
from cryptography import x509

from lbg_net.cli import main as cli
from lbg_net.bus.config import SessionConfig, TlsConfig
from lbg_net.errors import ConfigError
from lbg_net.security.certs import check_ca, check_leaf, common_name, load_cert
from lbg_net.bus.transport import zenoh_config


def _ext(cert, cls):
    return cert.extensions.get_extension_for_class(cls).value


def test_leaves_are_not_cas_and_carry_sans(pki):
    ca = load_cert(pki["ca"])
    assert _ext(ca, x509.BasicConstraints).ca is True
    for ident in pki["ids"].values():
        cert = check_leaf(ident.cert, ident.key, pki["ca"])
        assert _ext(cert, x509.BasicConstraints).ca is False
        san = _ext(cert, x509.SubjectAlternativeName)
        ips = {str(ip) for ip in san.get_values_for_type(x509.IPAddress)}
        assert {"127.0.0.1", "10.77.0.1", "10.77.0.2"} <= ips
        assert "localhost" in san.get_values_for_type(x509.DNSName)
        assert ident.common_name in san.get_values_for_type(x509.DNSName)
        eku = _ext(cert, x509.ExtendedKeyUsage)
        assert x509.oid.ExtendedKeyUsageOID.CLIENT_AUTH in eku  # needed for mutual TLS
        assert common_name(ident.cert) == ident.common_name


def test_wrong_key_names_the_key_file(pki):
    op, robot = pki["ids"]["operator"], pki["ids"]["robot"]
    with pytest.raises(ConfigError) as err:
        check_leaf(op.cert, robot.key, pki["ca"])
    assert err.value.file == str(robot.key)
    assert "does not match" in str(err.value) and str(op.cert) in str(err.value)


def test_missing_and_garbage_files_are_named(pki, tmp_path):
    op = pki["ids"]["operator"]
    with pytest.raises(ConfigError, match="certificate file not found") as err:
        check_leaf(tmp_path / "nope.crt", op.key)
    assert err.value.file == str(tmp_path / "nope.crt")
    junk = tmp_path / "junk.crt"
    junk.write_text("hello")
    with pytest.raises(ConfigError, match="not a PEM certificate"):
        check_leaf(junk, op.key)
    with pytest.raises(ConfigError, match="not a PEM private key"):
        check_leaf(op.cert, junk)


def test_ca_as_leaf_and_foreign_ca_are_rejected(pki):
    with pytest.raises(ConfigError, match="CA:TRUE"):
        check_leaf(pki["ca"], pki["dir"] / "ca.key")
    foreign = pki["other"]["operator"]
    with pytest.raises(ConfigError, match="not signed by the CA") as err:
        check_leaf(foreign.cert, foreign.key, pki["ca"])
    assert err.value.file == str(foreign.cert)
    with pytest.raises(ConfigError, match="not a CA certificate"):
        check_ca(pki["ids"]["router"].cert)


def test_session_config_is_checked_before_zenoh(pki):
    op, robot = pki["ids"]["operator"], pki["ids"]["robot"]
    bad = SessionConfig(mode="client", connect=("tls/127.0.0.1:1",),
                        tls=TlsConfig(root_ca=pki["ca"], cert=op.cert, key=robot.key, mutual=True))
    with pytest.raises(ConfigError) as err:
        zenoh_config(bad)
    assert err.value.file == str(robot.key)
    good = SessionConfig(mode="client", connect=("tls/127.0.0.1:1",),
                         tls=TlsConfig(root_ca=pki["ca"], cert=op.cert, key=op.key, mutual=True))
    zenoh_config(good)


def test_certs_init_command(tmp_path, capsys):
    out = tmp_path / "pki"
    assert cli(["certs", "init", str(out), "--leaf", "router=router", "--leaf", "op=operator.rig9",
                "--ip", "127.0.0.1", "--ip", "10.77.0.9"]) == 0
    cert = check_leaf(out / "op.crt", out / "op.key", out / "ca.crt")
    ips = _ext(cert, x509.SubjectAlternativeName).get_values_for_type(x509.IPAddress)
    assert ipaddress.ip_address("10.77.0.9") in ips
    assert common_name(out / "op.crt") == "operator.rig9"
    assert cli(["certs", "init", str(out)]) == 2          # refuses to replace a CA
    assert cli(["certs", "check", str(out / "op.crt"), str(out / "op.key"), "--ca", str(out / "ca.crt")]) == 0
    shutil.copy(out / "router.key", tmp_path / "wrong.key")
    assert cli(["certs", "check", str(out / "op.crt"), str(tmp_path / "wrong.key")]) == 1
    assert "does not match" in capsys.readouterr().err


def test_user_dictionary_is_checked(tmp_path):
    from lbg_net.security.preflight import check_dictionary

    good = tmp_path / "users.txt"
    good.write_text("a:1\nb:2\n")
    assert check_dictionary(good) == {"a": "1", "b": "2"}
    for text, reason in (("# users\na:1\n", "comments"), ("a1\n", "user:password"), ("", "empty")):
        bad = tmp_path / "bad.txt"
        bad.write_text(text)
        with pytest.raises(ConfigError, match=reason) as err:
            check_dictionary(bad)
        assert err.value.file == str(bad)
