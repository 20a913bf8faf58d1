"""One logging format for every lbg process."""

from __future__ import annotations

import logging
import os


def setup_logging(level: str | None = None) -> None:
    logging.basicConfig(
        level=(level or os.environ.get("LBG_LOG", "INFO")).upper(),
        format="%(levelname)s %(name)s: %(message)s",
    )
