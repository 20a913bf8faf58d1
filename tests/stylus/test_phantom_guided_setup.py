"""configs/sim_phantom_guided.yaml over real Zenoh, every service its own process:
the inference service scores the simulated novice's stylus under the gesture HMMs and
the guidance service sends HMM-HG commands with a learned gain and a local path piece,
which the simulated Phantom renders."""

import time
from pathlib import Path

import numpy as np
import pytest

from lbg_net.ops.launch import Launcher
from lbg_net.bus.messages import IMPEDANCE_STYLUS, SIMILARITY, STYLUS_STATE
from lbg_net.testing import connector_config, wait_for
from lbg_net.bus.transport import Bus

pytestmark = pytest.mark.slow
ROOT = Path(__file__).resolve().parents[2]


def test_guided_phantom_setup_renders_learned_guidance(tmp_path, tiny_models):
    text = (ROOT / "configs" / "sim_phantom_guided.yaml").read_text()
    text = text.replace("../models/ch2/inference_hmm.yaml", str(tiny_models / "inference_hmm.yaml"))
    text = text.replace("realtime_priority: 20", "realtime_priority: 0")
    cfg = tmp_path / "guided.yaml"
    cfg.write_text(text)
    launcher = Launcher(cfg, on_line=lambda n, l: None)
    launcher.start()
    bus = Bus.open(connector_config(launcher.hub_endpoint), launcher.setup.rig)
    commands, sims, states = [], [], []
    try:
        bus.subscriber(IMPEDANCE_STYLUS, commands.append)
        bus.subscriber(SIMILARITY, sims.append)
        bus.subscriber(STYLUS_STATE, states.append)
        assert wait_for(lambda: sum(c.stiffness > 0 for c in commands) >= 20, timeout=60), (
            len(commands),
            launcher.events,
        )
        time.sleep(1.0)
        learned = [c for c in commands if c.stiffness > 0]
        assert all(0.0 < c.stiffness <= 222.0 for c in learned)
        assert len({round(c.stiffness, 3) for c in learned}) > 3  # the gain adapts
        assert len(sims) > 10 and all(len(s.scores) == 4 for s in sims)  # one score per gesture HMM (thesis: 4)
        for c in learned[-5:]:
            piece = np.array(c.path_m).reshape(-1, 3)
            assert 2 <= len(piece) <= 5
            assert c.valid_until_s - c.stamp_s == pytest.approx(0.1)
        forces = np.array([s.force_n for s in states[-500:]])
        assert np.linalg.norm(forces, axis=1).max() > 0.0  # the device renders it
    finally:
        bus.close()
        launcher.stop()
    assert not launcher.failed, launcher.events
