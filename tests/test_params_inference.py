"""The inference service's model set changed live over real Zenoh: after a set of ``spec``
it publishes what an offline engine of the new models computes (windows restarted);
a spec that does not load is refused and the old models keep serving."""

from __future__ import annotations

import threading
import time
from pathlib import Path

import numpy as np
import pytest
import yaml

from lbg_net.bus import messages as m
from lbg_net.bus.params import ParamClient, ParamRefused
from lbg_net.bus.transport import Bus
from lbg_net.guidance.inference import InferenceEngine
from lbg_net.services.inference import InferenceParams, InferenceService
from lbg_net.testing import delivered, connector_config, wait_for
from lbg_net.training.drive import DriveTrainingConfig, load_inference_spec, train_drive_models
from lbg_net.study.ch4 import preregistered_training
from lbg_net.trials.drive import DriveSetup

ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="module")
def two_model_sets(tmp_path_factory, tiny_drive_models):
    """Set A: the session's tiny models (conftest); set B: another K and seed on the same slalom."""
    a, novice = tiny_drive_models
    setup = DriveSetup.from_world_file(ROOT / "configs" / "worlds" / "slalom.yaml", max_time_s=30)
    b = train_drive_models(setup, tmp_path_factory.mktemp("b"), preregistered_training(DriveTrainingConfig(
        demonstrations=2, calibration_runs=1, n_states=3, n_mix=1, n_iter=3, seed=2000, setpoint_check_starts=0)))
    return a, b, novice


def test_a_new_model_set_serves_after_a_set_and_a_bad_one_is_refused(bus_pair, two_model_sets, tmp_path):
    spec_a, spec_b, trial = two_model_sets
    pub_bus, obs_bus, endpoint = bus_pair
    got: list[m.Similarity] = []
    obs_bus.subscriber(m.SIMILARITY, got.append)
    svc = InferenceService("inference", "test", InferenceParams(spec=spec_a, trigger="wheel", stale_s=5.0),
                           Bus.open(connector_config(endpoint), "test"))
    thread = threading.Thread(target=svc.run)
    thread.start()
    pubs = {src: pub_bus.publisher(t) for src, t in (("wheel", m.WHEEL_STATE), ("robot", m.ROBOT_STATE),
                                                      ("echo", m.ULTRASONIC))}
    client = ParamClient(obs_bus, "test", timeout_s=30.0)

    def feed(ks, engine):
        """Publish samples ks; returns (what the service published, what ``engine`` computes)."""
        live, ref = [], []
        for k in ks:
            msgs = trial.messages_at(k)
            pubs["robot"].put(msgs["robot"])
            pubs["echo"].put(msgs["echo"])
            # robot and echo have landed before the triggering wheel sample (seen by identity)
            assert wait_for(lambda msgs=msgs: all(delivered(svc.subs["test"][src], msgs[src])
                                                  for src in ("robot", "echo")), timeout=30)
            before = len(got)
            pubs["wheel"].put(msgs["wheel"])
            assert wait_for(lambda before=before: len(got) > before, timeout=3), f"no similarity for sample {k}"
            live.append(got[-1])
            ref.append(engine.step("test", {"wheel": msgs["wheel"], "robot": msgs["robot"], "echo": msgs["echo"]}))
        return live, ref

    def assert_same(live, ref):
        for out, want in zip(live, ref, strict=True):
            np.testing.assert_allclose(out.scores, want.scores, rtol=1e-9)
            assert out.stiffness == pytest.approx(want.stiffness, rel=1e-9, abs=1e-12)

    broken = tmp_path / "broken.yaml"
    spec = yaml.safe_load(Path(spec_b).read_text())
    try:
        assert wait_for(lambda: svc.state == "running", timeout=10)
        time.sleep(0.5)
        assert_same(*feed(range(200, 215), InferenceEngine(load_inference_spec(spec_a))))
        assert client.set("inference", "spec", str(spec_b)) == str(spec_b)
        engine_b = InferenceEngine(load_inference_spec(spec_b))
        live, ref = feed(range(215, 230), engine_b)
        assert_same(live, ref)
        # the two model sets disagree on these samples: the check above tells them apart
        other = InferenceEngine(load_inference_spec(spec_a))
        assert not np.allclose([r.scores for r in ref], [other.step("test", trial.messages_at(k)).scores
                                                         for k in range(215, 230)])

        # a spec whose model file is missing is refused by the loader; B keeps serving, window unbroken
        spec["stiffness"]["models"] = [str(tmp_path / "missing.npz")]
        broken.write_text(yaml.safe_dump(spec))
        with pytest.raises(ParamRefused, match=rf"{broken}: .*model file not found: .*missing.npz"):
            client.set("inference", "spec", str(broken))
        with pytest.raises(ParamRefused, match=r"services\.inference\.params: inference spec file not found"):
            client.set("inference", "spec", str(tmp_path / "nowhere.yaml"))
        assert svc.params.spec == Path(spec_b)
        assert_same(*feed(range(230, 240), engine_b))
        with pytest.raises(ParamRefused, match=r"services\.inference\.params\.rigs: not live-changeable"):
            client.set("inference", "rigs", ["other"])
    finally:
        svc.request_stop()
        thread.join(10)
    assert not thread.is_alive()
