"""Error types shared across lbg_net."""

from __future__ import annotations


class LbgError(Exception):
    """Base class of every error lbg_net raises on purpose."""


class ConfigError(LbgError):
    """A config file is missing, malformed, or has a bad value.

    The message names the file, the key path and the reason, e.g.
    ``configs/sim.yaml: services.dani.params.timeout_s: must be > 0 (got -1)``.
    """

    def __init__(self, reason: str, *, file: str | None = None, key: str | None = None):
        self.file = file
        self.key = key
        self.reason = reason
        where = ": ".join(part for part in (file, key) if part)
        super().__init__(f"{where}: {reason}" if where else reason)


class DecodeError(LbgError):
    """A bus payload could not be decoded into a valid message.

    ``kind`` is a short stable label (``malformed``, ``schema``, ``version``,
    ``type``, ``nonfinite``, ``range``, ``size``) used to count rejections.
    """

    def __init__(self, kind: str, detail: str):
        self.kind = kind
        self.detail = detail
        super().__init__(f"{kind}: {detail}")


class ModelFileError(LbgError):
    """A model file is missing, corrupt, or does not match its consumer; names file and field."""


class DeviceError(LbgError):
    """A device or its library is absent, unplugged, or failed."""
