"""One logging format for every lbg process: local time to the millisecond,
level, logger, message. The level comes from ``--log-level`` (``lbg-net`` sets
``LBG_LOG``, which the services it launches inherit) or ``LBG_LOG``, default INFO."""

from __future__ import annotations

import logging
import os

LEVELS = ("DEBUG", "INFO", "WARNING", "ERROR")
LOG_ENV = "LBG_LOG"
FORMAT = "%(asctime)s.%(msecs)03d %(levelname)s %(name)s: %(message)s"
DATE_FORMAT = "%Y-%m-%d %H:%M:%S"


def setup_logging(level: str | None = None) -> None:
    logging.basicConfig(
        level=(level or os.environ.get(LOG_ENV, "INFO")).upper(),
        format=FORMAT,
        datefmt=DATE_FORMAT,
    )
