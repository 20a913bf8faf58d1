"""Signed e-stop releases: made by ``lbg-net estop --release``, checked by every output
service on its own (no server to ask, so a device decides even when cut off).

A release carries the issuer's leaf certificate of the rig PKI
(:mod:`lbg_net.security.certs`) and an ECDSA-SHA256 signature by its private key over
:func:`signed_bytes` (a context string, the rig, the issuer, the issuer's wall clock
and a random nonce). A device accepts it only if, in this order (cheap checks first):

1. the issuer is one of the device's allowed identities;
2. its wall time is within ``max_age_s`` of the device's wall clock (hosts need
   NTP-synchronised clocks) and not before the latch it would release (minus the same
   tolerance's ``skew_s``);
3. its nonce is well formed and has not been accepted before (kept for the window);
4. the certificate parses, is not a CA, is in date, is signed by the rig CA, and its
   common name is the issuer;
5. the signature verifies with the certificate's key.

Refusals return a short kind (counted as ``estop/release:<kind>`` in health) and a
detail. A release replayed later fails 2 (too old or before the new latch) or 3.
"""

from __future__ import annotations

import os
import re
import threading
import time
from collections import OrderedDict
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import msgpack
from cryptography import x509
from cryptography.exceptions import InvalidSignature
from cryptography.hazmat.primitives import hashes, serialization
from cryptography.hazmat.primitives.asymmetric import ec
from cryptography.x509.oid import NameOID

from lbg_net.bus.messages import EstopRelease
from lbg_net.errors import ConfigError
from lbg_net.security.certs import check_ca, check_leaf, in_date, is_ca, issued_by

CONTEXT = "lbg.EstopRelease.v1"
NONCE_RE = re.compile(r"^[0-9a-f]{32}$")
#: nonces remembered at most (a release flood is rate-limited long before this)
MAX_NONCES = 10_000


def signed_bytes(rig: str, issuer: str, wall_time_s: float, nonce: str) -> bytes:
    """What the issuer signs: canonical msgpack of the context, rig, issuer, time, nonce."""
    return msgpack.packb([CONTEXT, rig, issuer, float(wall_time_s), nonce], use_bin_type=True)


def make_release(rig: str, cert: Path, key: Path, *, seq: int = 0, wall_time_s: float | None = None,
                 nonce: str | None = None) -> EstopRelease:
    """A release signed by the leaf ``cert``/``key`` (checked first: a wrong key is a
    ConfigError naming the file, not a release every device refuses)."""
    leaf = check_leaf(cert, key, key_prefix="estop")
    private = serialization.load_pem_private_key(Path(key).read_bytes(), password=None)
    if not isinstance(private, ec.EllipticCurvePrivateKey):
        raise ConfigError("e-stop releases are signed with an EC key (the rig PKI's)", file=str(key))
    issuer = _common_name(leaf)
    t = time.time() if wall_time_s is None else wall_time_s
    n = os.urandom(16).hex() if nonce is None else nonce
    sig = private.sign(signed_bytes(rig, issuer, t, n), ec.ECDSA(hashes.SHA256()))
    return EstopRelease(seq=seq, stamp_s=time.monotonic(), issuer=issuer, wall_time_s=t, nonce=n,
                        certificate_pem=leaf.public_bytes(serialization.Encoding.PEM).decode(),
                        signature_hex=sig.hex())


def _common_name(cert: x509.Certificate) -> str:
    attrs = cert.subject.get_attributes_for_oid(NameOID.COMMON_NAME)
    return str(attrs[0].value) if attrs else ""


@dataclass(frozen=True)
class Refusal:
    kind: str
    detail: str


class ReleaseVerifier:
    """Checks releases for one rig against ``ca`` and ``identities`` (thread-safe)."""

    def __init__(self, rig: str, ca: Path, identities: tuple[str, ...], *, max_age_s: float = 30.0,
                 skew_s: float = 2.0, wall_clock: Callable[[], float] = time.time):
        self.rig = rig
        self.ca = check_ca(ca, "params.estop.ca")
        self.identities = frozenset(identities)
        self.max_age_s = max_age_s
        self.skew_s = skew_s
        self._clock = wall_clock
        self._lock = threading.Lock()
        self._nonces: OrderedDict[str, float] = OrderedDict()
        self._certs: OrderedDict[str, x509.Certificate] = OrderedDict()   # PEM -> checked leaf

    def check(self, msg: EstopRelease, latched_wall_s: float) -> Refusal | None:
        """None if ``msg`` may release a latch taken at wall time ``latched_wall_s``
        (its nonce is then spent); else why not."""
        if msg.issuer not in self.identities:
            return Refusal("identity", f"{msg.issuer!r} may not release (allowed: {', '.join(sorted(self.identities))})")
        now = self._clock()
        if abs(now - msg.wall_time_s) > self.max_age_s:
            return Refusal("stale", f"issued {now - msg.wall_time_s:+.1f} s from now (window ±{self.max_age_s:g} s)")
        if msg.wall_time_s < latched_wall_s - self.skew_s:
            return Refusal("before_latch", "issued before the latch it would release")
        if not NONCE_RE.match(msg.nonce):
            return Refusal("nonce", "nonce is not 32 lower-case hex digits")
        with self._lock:
            if msg.nonce in self._nonces:
                return Refusal("replay", "this release was already used")
        refusal = self._check_signature(msg)
        if refusal is not None:
            return refusal
        with self._lock:
            if msg.nonce in self._nonces:   # two threads with one release: only the first counts
                return Refusal("replay", "this release was already used")
            self._nonces[msg.nonce] = msg.wall_time_s
            while self._nonces and (len(self._nonces) > MAX_NONCES
                                    or next(iter(self._nonces.values())) < now - 2 * self.max_age_s):
                self._nonces.popitem(last=False)
        return None

    def _check_signature(self, msg: EstopRelease) -> Refusal | None:
        if not msg.signature_hex:
            return Refusal("unsigned", "release carries no signature")
        cert = self._leaf(msg.certificate_pem)
        if isinstance(cert, Refusal):
            return cert
        if _common_name(cert) != msg.issuer:
            return Refusal("certificate", f"certificate is {_common_name(cert)!r}'s, not {msg.issuer!r}'s")
        try:
            sig = bytes.fromhex(msg.signature_hex)
            cert.public_key().verify(sig, signed_bytes(self.rig, msg.issuer, msg.wall_time_s, msg.nonce),
                                     ec.ECDSA(hashes.SHA256()))
        except (ValueError, InvalidSignature, TypeError, AttributeError):
            return Refusal("signature", "signature does not verify with the issuer's certificate")
        return None

    def _leaf(self, pem: str) -> x509.Certificate | Refusal:
        with self._lock:
            cached = self._certs.get(pem)
        if cached is not None and in_date(cached):
            return cached
        try:
            cert = x509.load_pem_x509_certificate(pem.encode())
        except ValueError:
            return Refusal("certificate", "certificate is not PEM")
        if is_ca(cert) or not in_date(cert) or not issued_by(cert, self.ca):
            return Refusal("certificate", "certificate is a CA, out of date or not issued by the rig CA")
        if not isinstance(cert.public_key(), ec.EllipticCurvePublicKey):
            return Refusal("certificate", "certificate key is not an EC key")
        with self._lock:
            self._certs[pem] = cert
            while len(self._certs) > 8:
                self._certs.popitem(last=False)
        return cert
