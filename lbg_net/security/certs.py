"""Development PKI for Zenoh TLS: a CA and leaf certificates, and checks of
certificate/key files that name the file and the reason.

Zenoh's TLS (rustls + webpki) rejects a CA certificate used as a leaf, ignores the
common name when it checks a host (only subjectAltName counts) and needs the
clientAuth usage for mutual TLS. So every leaf made here has ``CA:FALSE``, DNS and
IP SANs, and both serverAuth and clientAuth usages; its common name is the identity
the access-control policy matches (``cert_common_names``).

:func:`check_tls_files` is what a session runs before handing the files to Zenoh, so
a wrong key or a missing CA is an error such as
``tls/operator.key: private key does not match certificate tls/operator.crt``
instead of a connect timeout.
"""

from __future__ import annotations

import datetime as dt
import ipaddress
from dataclasses import dataclass
from pathlib import Path

from cryptography import x509
from cryptography.exceptions import InvalidSignature
from cryptography.hazmat.primitives import hashes, serialization
from cryptography.hazmat.primitives.asymmetric import ec, rsa
from cryptography.x509.oid import ExtendedKeyUsageOID, NameOID

from lbg_net.errors import ConfigError

#: leaves made by ``lbg-net certs init``: file stem -> common name (the ACL identity)
DEFAULT_LEAVES: dict[str, str] = {
    "router": "router",
    "operator": "operator.rig1",
    "compute": "compute.rig1",
    "robot": "robot.rig1",
    "monitor": "monitor.rig1",
    # gets and sets live parameters (docs/parameters.md), may release an e-stop (lbg_net.bus.estop)
    "experimenter": "experimenter.rig1",
    "outsider": "outsider",  # a valid certificate that no access-control policy names
}
#: addresses every leaf is valid for: loopback and the multi-host test's namespaces
DEFAULT_IPS: tuple[str, ...] = ("127.0.0.1", "10.77.0.1", "10.77.0.2", "10.77.0.3", "10.77.0.4")
DEFAULT_DNS: tuple[str, ...] = ("localhost",)


@dataclass(frozen=True)
class Identity:
    """One leaf on disk: its common name, certificate and private key files."""

    name: str
    common_name: str
    cert: Path
    key: Path


def _now() -> dt.datetime:
    return dt.datetime.now(dt.UTC)


def _write_key(key: ec.EllipticCurvePrivateKey, path: Path) -> None:
    path.write_bytes(key.private_bytes(serialization.Encoding.PEM, serialization.PrivateFormat.PKCS8,
                                       serialization.NoEncryption()))
    path.chmod(0o600)


def make_ca(directory: Path, common_name: str = "lbg-net development CA", days: int = 365,
            stem: str = "ca") -> tuple[Path, Path]:
    """A self-signed CA (``CA:TRUE``, keyCertSign); returns (cert file, key file)."""
    directory.mkdir(parents=True, exist_ok=True)
    key = ec.generate_private_key(ec.SECP256R1())
    name = x509.Name([x509.NameAttribute(NameOID.COMMON_NAME, common_name)])
    cert = (
        x509.CertificateBuilder()
        .subject_name(name).issuer_name(name)
        .public_key(key.public_key())
        .serial_number(x509.random_serial_number())
        .not_valid_before(_now() - dt.timedelta(minutes=5))
        .not_valid_after(_now() + dt.timedelta(days=days))
        .add_extension(x509.BasicConstraints(ca=True, path_length=0), critical=True)
        .add_extension(x509.KeyUsage(digital_signature=True, key_cert_sign=True, crl_sign=True,
                                     content_commitment=False, key_encipherment=False,
                                     data_encipherment=False, key_agreement=False,
                                     encipher_only=False, decipher_only=False), critical=True)
        .add_extension(x509.SubjectKeyIdentifier.from_public_key(key.public_key()), critical=False)
        .sign(key, hashes.SHA256())
    )
    cert_path, key_path = directory / f"{stem}.crt", directory / f"{stem}.key"
    cert_path.write_bytes(cert.public_bytes(serialization.Encoding.PEM))
    _write_key(key, key_path)
    return cert_path, key_path


def make_leaf(directory: Path, stem: str, common_name: str, ca_cert: Path, ca_key: Path, *,
              dns: tuple[str, ...] = DEFAULT_DNS, ips: tuple[str, ...] = DEFAULT_IPS,
              days: int = 365) -> Identity:
    """A leaf signed by the CA: ``CA:FALSE``, SANs (``dns`` + the common name, ``ips``),
    serverAuth + clientAuth. Written as ``<stem>.crt`` / ``<stem>.key``."""
    ca = x509.load_pem_x509_certificate(ca_cert.read_bytes())
    signer = serialization.load_pem_private_key(ca_key.read_bytes(), password=None)
    key = ec.generate_private_key(ec.SECP256R1())
    names = [x509.DNSName(d) for d in dict.fromkeys((*dns, common_name))]
    names += [x509.IPAddress(ipaddress.ip_address(ip)) for ip in ips]
    cert = (
        x509.CertificateBuilder()
        .subject_name(x509.Name([x509.NameAttribute(NameOID.COMMON_NAME, common_name)]))
        .issuer_name(ca.subject)
        .public_key(key.public_key())
        .serial_number(x509.random_serial_number())
        .not_valid_before(_now() - dt.timedelta(minutes=5))
        .not_valid_after(_now() + dt.timedelta(days=days))
        .add_extension(x509.BasicConstraints(ca=False, path_length=None), critical=True)
        .add_extension(x509.KeyUsage(digital_signature=True, key_encipherment=False, key_cert_sign=False,
                                     content_commitment=False, data_encipherment=False,
                                     key_agreement=True, crl_sign=False, encipher_only=False,
                                     decipher_only=False), critical=True)
        .add_extension(x509.ExtendedKeyUsage([ExtendedKeyUsageOID.SERVER_AUTH,
                                              ExtendedKeyUsageOID.CLIENT_AUTH]), critical=False)
        .add_extension(x509.SubjectAlternativeName(names), critical=False)
        .add_extension(x509.AuthorityKeyIdentifier.from_issuer_public_key(ca.public_key()), critical=False)
        .sign(signer, hashes.SHA256())
    )
    directory.mkdir(parents=True, exist_ok=True)
    cert_path, key_path = directory / f"{stem}.crt", directory / f"{stem}.key"
    cert_path.write_bytes(cert.public_bytes(serialization.Encoding.PEM))
    _write_key(key, key_path)
    return Identity(stem, common_name, cert_path, key_path)


def init_dev_pki(directory: Path, *, leaves: dict[str, str] | None = None,
                 dns: tuple[str, ...] = DEFAULT_DNS, ips: tuple[str, ...] = DEFAULT_IPS,
                 days: int = 365) -> dict[str, Identity]:
    """CA + one leaf per entry of ``leaves`` (stem -> common name) in ``directory``."""
    ca_cert, ca_key = make_ca(directory, days=days)
    out = {}
    for stem, cn in (leaves or DEFAULT_LEAVES).items():
        out[stem] = make_leaf(directory, stem, cn, ca_cert, ca_key, dns=dns, ips=ips, days=days)
    return out


# --------------------------------------------------------------------------- checks


def load_cert(path: Path, key: str | None = None) -> x509.Certificate:
    """Parse a PEM certificate; a missing or unparsable file is a ConfigError naming it."""
    try:
        data = Path(path).read_bytes()
    except FileNotFoundError:
        raise ConfigError("certificate file not found", file=str(path), key=key) from None
    except OSError as exc:
        raise ConfigError(f"cannot read certificate: {exc.strerror}", file=str(path), key=key) from None
    try:
        return x509.load_pem_x509_certificate(data)
    except ValueError as exc:
        raise ConfigError(f"not a PEM certificate ({exc})", file=str(path), key=key) from None


def load_key(path: Path, key: str | None = None):
    """Parse an unencrypted PEM private key (PKCS#8, PKCS#1 or SEC1)."""
    try:
        data = Path(path).read_bytes()
    except FileNotFoundError:
        raise ConfigError("private key file not found", file=str(path), key=key) from None
    except OSError as exc:
        raise ConfigError(f"cannot read private key: {exc.strerror}", file=str(path), key=key) from None
    try:
        return serialization.load_pem_private_key(data, password=None)
    except TypeError:
        raise ConfigError("private key is encrypted; Zenoh needs an unencrypted key",
                          file=str(path), key=key) from None
    except ValueError as exc:
        raise ConfigError(f"not a PEM private key ({exc})", file=str(path), key=key) from None


def _public_der(public_key) -> bytes:
    return public_key.public_bytes(serialization.Encoding.DER, serialization.PublicFormat.SubjectPublicKeyInfo)


def _is_ca(cert: x509.Certificate) -> bool:
    try:
        return cert.extensions.get_extension_for_class(x509.BasicConstraints).value.ca
    except x509.ExtensionNotFound:
        return False


def _signed_by(cert: x509.Certificate, issuer: x509.Certificate) -> bool:
    pub = issuer.public_key()
    try:
        if isinstance(pub, rsa.RSAPublicKey):
            from cryptography.hazmat.primitives.asymmetric import padding

            pub.verify(cert.signature, cert.tbs_certificate_bytes, padding.PKCS1v15(),
                       cert.signature_hash_algorithm)
        elif isinstance(pub, ec.EllipticCurvePublicKey):
            pub.verify(cert.signature, cert.tbs_certificate_bytes, ec.ECDSA(cert.signature_hash_algorithm))
        else:
            pub.verify(cert.signature, cert.tbs_certificate_bytes)
    except InvalidSignature:
        return False
    return cert.issuer == issuer.subject


def issued_by(cert: x509.Certificate, issuer: x509.Certificate) -> bool:
    """Whether ``issuer``'s key signed ``cert`` (and ``cert`` names it as its issuer)."""
    return _signed_by(cert, issuer)


def is_ca(cert: x509.Certificate) -> bool:
    """Whether ``cert`` says ``CA:TRUE`` (basicConstraints)."""
    return _is_ca(cert)


def in_date(cert: x509.Certificate) -> bool:
    """Whether now lies within ``cert``'s validity."""
    return cert.not_valid_before_utc <= _now() <= cert.not_valid_after_utc


def check_ca(path: Path, key: str | None = None) -> x509.Certificate:
    cert = load_cert(path, key)
    if not _is_ca(cert):
        raise ConfigError("root_ca is not a CA certificate (basicConstraints CA:FALSE or missing)",
                          file=str(path), key=key)
    _check_dates(cert, path, key)
    return cert


def _check_dates(cert: x509.Certificate, path: Path, key: str | None) -> None:
    now = _now()
    if now < cert.not_valid_before_utc:
        raise ConfigError(f"certificate not valid before {cert.not_valid_before_utc:%Y-%m-%d %H:%M} UTC",
                          file=str(path), key=key)
    if now > cert.not_valid_after_utc:
        raise ConfigError(f"certificate expired on {cert.not_valid_after_utc:%Y-%m-%d} UTC",
                          file=str(path), key=key)


def check_leaf(cert_path: Path, key_path: Path, ca_path: Path | None = None, *,
               key_prefix: str = "session.tls") -> x509.Certificate:
    """Check a leaf certificate and its key: both parse, the key matches, the
    certificate is not a CA, is in date, has a subjectAltName and (given ``ca_path``)
    is signed by that CA. Raises ConfigError naming the file and the reason."""
    cert = load_cert(cert_path, f"{key_prefix}.cert")
    priv = load_key(key_path, f"{key_prefix}.key")
    if _public_der(priv.public_key()) != _public_der(cert.public_key()):
        raise ConfigError(f"private key does not match certificate {cert_path}",
                          file=str(key_path), key=f"{key_prefix}.key")
    if _is_ca(cert):
        raise ConfigError("a CA certificate (CA:TRUE) cannot be a TLS leaf; Zenoh rejects it",
                          file=str(cert_path), key=f"{key_prefix}.cert")
    _check_dates(cert, cert_path, f"{key_prefix}.cert")
    try:
        cert.extensions.get_extension_for_class(x509.SubjectAlternativeName)
    except x509.ExtensionNotFound:
        raise ConfigError("certificate has no subjectAltName; TLS name checks ignore the common name",
                          file=str(cert_path), key=f"{key_prefix}.cert") from None
    if ca_path is not None:
        ca = check_ca(ca_path, f"{key_prefix}.root_ca")
        if not _signed_by(cert, ca):
            raise ConfigError(f"certificate is not signed by the CA in {ca_path}",
                              file=str(cert_path), key=f"{key_prefix}.cert")
    return cert


def check_tls_files(tls) -> None:
    """Pre-flight check of a :class:`lbg_net.bus.config.TlsConfig` before Zenoh sees it."""
    check_ca(tls.root_ca, "session.tls.root_ca")
    if tls.cert is not None and tls.key is not None:
        check_leaf(tls.cert, tls.key, tls.root_ca)


def common_name(cert_path: Path) -> str:
    attrs = load_cert(cert_path).subject.get_attributes_for_oid(NameOID.COMMON_NAME)
    return str(attrs[0].value) if attrs else ""
