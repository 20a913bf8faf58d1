"""Reading the stylus sample a compiled servo loop publishes (simulated or OpenHaptics)."""

from __future__ import annotations

import numpy as np

from lbg_net.control.servo import kernels as k
from lbg_net.control.servo.block import read_latest
from lbg_net.devices.phantom.base import StylusSample


def read_stylus_sample(block: np.ndarray, out: np.ndarray) -> tuple[StylusSample | None, np.ndarray, str]:
    """The latest sample of a stylus servo block: (sample or None before the first
    one, force N (3,), rejection reason of the latest command)."""
    if read_latest(block, out) <= 0.0:
        return None, np.zeros(3), ""
    s = StylusSample(out[k.SS_X:k.SS_X + 3].copy(), out[k.SS_V:k.SS_V + 3].copy(), int(out[k.SS_BUTTONS]),
                     int(out[k.SS_FAULT]), float(out[k.SS_STAMP]))
    return s, out[k.SS_FORCE:k.SS_FORCE + 3].copy(), k.REASON_NAMES.get(int(out[k.SS_REASON]), "")
