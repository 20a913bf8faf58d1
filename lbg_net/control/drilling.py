"""Learning-based guidance force on the drill (eq. 16), added to the rendering force (eq. 12).

    f_LbG = -K_LbG(MS) (x - x_d)                                   (16)

``x_d`` is the point of the planned drill path closest to the tip
(:class:`lbg_net.control.paths.Polyline`), ``K_LbG`` comes from the motion
similarity through the chapter 3 linear modulation (eq. 17, MS in
[-2500, 0] -> K in [0, 250] N/m, :data:`lbg_net.control.modulation.CH3_DRILLING`)
-- or from any gain schedule the caller runs.  Eq. 12 sums the forces acting
on the device, ``f_H + f_LbG + f_HR = M x'' + D x'``; the simulator outputs
``f_HR + f_LbG`` (plus vibration) as the force to display, clamped to the
device limit.
"""

from __future__ import annotations

import numpy as np

from lbg_net.control.modulation import CH3_DRILLING


def guidance_force(position: np.ndarray, gain: float, closest_point: np.ndarray) -> np.ndarray:
    """Eq. 16: spring of stiffness ``gain`` (N/m) pulling ``position`` to ``closest_point``.

    Shapes (3,) -> (3,).  A non-finite or negative gain gives no force.
    """
    gain = float(gain)
    if not np.isfinite(gain) or gain <= 0.0:
        return np.zeros(3)
    return -gain * (np.asarray(position, dtype=float) - np.asarray(closest_point, dtype=float))


def gain_from_similarity(motion_similarity: float) -> float:
    """Eq. 17 with the chapter 3 ranges: MS in [-2500, 0] -> K in [250, 0] N/m (clamped).

    Least similar (MS = -2500) gives the strongest guidance (250 N/m).
    """
    return float(CH3_DRILLING(motion_similarity))
