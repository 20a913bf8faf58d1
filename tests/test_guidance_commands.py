"""WheelGuidance.commands reuses the laws' result while inference output and obstacle stay
the same; the commands must equal a fresh evaluation for any device state."""

import numpy as np
import pytest

from lbg_net.control.laws import AxisReading, ObstacleView, WheelPedalObservation
from lbg_net.guidance.wheel import WheelGuidance, WheelGuidanceConfig
from lbg_net.guidance.inference import InferenceOutput


@pytest.mark.parametrize("mode", ["none", "constant", "sg_vic", "mg_vic"])
def test_commands_equal_a_fresh_evaluation(mode):
    rng = np.random.default_rng(3)
    cfg = WheelGuidanceConfig(mode=mode)
    cached = WheelGuidance(cfg)
    outs = [InferenceOutput(("e", "n"), (-30.0, -35.0), float(k), float(b),
                            {"steer": (float(s), 0.1), "pedal": (0.2, 0.0)})
            for k, b, s in rng.uniform(0, 5, size=(3, 3))]
    obstacles = [(1.0, 0.2, True, 0.3), (0.4, -0.5, True, 0.5), (float("nan"), 0.0, False, 0.2)]
    for i in range(60):
        out = outs[(i // 7) % 3]
        d, phi, valid, speed = obstacles[(i // 5) % 3]
        steer, pedal = tuple(rng.normal(size=2)), tuple(rng.normal(size=2))
        obs = WheelPedalObservation(AxisReading(*steer), AxisReading(*pedal), ObstacleView(d, phi, valid), speed)
        got = cached.commands(1.0 + i, i, out, obs)
        want = WheelGuidance(cfg).commands(1.0 + i, i, out, obs)
        assert got == want  # frozen dataclasses: every field equal
    if mode in ("sg_vic", "mg_vic"):
        # the laws really depend on the inputs that are cached on (else this test proves nothing)
        still = AxisReading(0.0)
        a, b = (WheelGuidance(cfg).commands(0.0, 0, outs[0], WheelPedalObservation(still, still, ObstacleView(d, phi, v), sp))
                for d, phi, v, sp in obstacles[:2])
        assert a[0].stiffness != b[0].stiffness
