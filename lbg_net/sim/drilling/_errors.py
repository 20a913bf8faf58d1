"""The drilling package's input error: a ConfigError that is also a ValueError.

Callers that only know the standard library can catch ``ValueError``; callers
inside lbg_net catch ``ConfigError`` and read ``.key`` (the offending field).
"""

from __future__ import annotations

from lbg_net.errors import ConfigError


class DrillingInputError(ConfigError, ValueError):
    """Bad volume, slices, segmentation, path or step input; ``key`` names the field."""
