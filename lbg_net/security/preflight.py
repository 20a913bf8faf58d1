"""Checks of a session's security files before Zenoh sees them, so that a
misconfiguration names the file and the reason instead of showing up as a connect
timeout (Zenoh itself reports most of these only in its log, if at all)."""

from __future__ import annotations

from pathlib import Path

from lbg_net.errors import ConfigError
from lbg_net.security.certs import check_tls_files


def check_dictionary(path: Path, key: str = "session.auth.dictionary_file") -> dict[str, str]:
    """A user/password dictionary: one ``user:password`` per line; returns it."""
    try:
        text = Path(path).read_text()
    except FileNotFoundError:
        raise ConfigError("user dictionary file not found", file=str(path), key=key) from None
    except (OSError, UnicodeDecodeError) as exc:
        raise ConfigError(f"cannot read user dictionary: {exc}", file=str(path), key=key) from None
    users: dict[str, str] = {}
    for n, line in enumerate(text.splitlines(), 1):
        if not line.strip() or line.lstrip().startswith("#"):
            # Zenoh's parser takes every line as user:password ("invalid format" otherwise)
            raise ConfigError(f"line {n}: blank lines and comments are not allowed, only user:password",
                              file=str(path), key=key)
        user, sep, password = line.partition(":")
        if not sep or not user or not password:
            raise ConfigError(f"line {n}: expected user:password", file=str(path), key=key)
        users[user] = password
    if not users:
        raise ConfigError("user dictionary is empty", file=str(path), key=key)
    return users


def check_session_security(cfg) -> None:
    """TLS files (parse, key matches cert, leaf is CA:FALSE, signed by root_ca) and
    auth settings of a :class:`lbg_net.bus.config.SessionConfig`."""
    if cfg.tls is not None:
        check_tls_files(cfg.tls)
        if cfg.mode == "router" and (cfg.tls.cert is None or cfg.tls.key is None):
            raise ConfigError("a TLS router needs its own cert and key", key="session.tls")
        if cfg.tls.mutual and (cfg.tls.cert is None or cfg.tls.key is None):
            raise ConfigError("mutual TLS needs this node's cert and key", key="session.tls")
    if cfg.auth is not None:
        auth = cfg.auth
        if (auth.user is None) != (auth.password is None):
            raise ConfigError("user and password go together", key="session.auth")
        if auth.dictionary_file is not None:
            check_dictionary(auth.dictionary_file)
