"""SEDS as the set-point model of an axis (thesis ch. 4.3.1), an option beside HMM-GMR in
the inference spec: the desired rate is the dynamical system at the operator's angle and
the set-point is where it moves in one inference period."""

from __future__ import annotations

import numpy as np
import pytest

from lbg_net.errors import ModelFileError
from lbg_net.guidance.inference import setpoint_channel
from lbg_net.models.modelfile import save_model
from lbg_net.models.seds import SEDS


def steering_moves(rng, n=6):
    """Demonstrations of one steering move to rest at 0.4 rad from different starts."""
    X, V, lengths = [], [], []
    t = np.linspace(0.0, 2.0, 101)
    for start in rng.uniform(-0.6, 0.1, n):
        theta = 0.4 + (start - 0.4) * np.exp(-2.5 * t)
        X.append(theta[:, None])
        V.append(np.gradient(theta, t)[:, None])
        lengths.append(t.size)
    return np.vstack(X), np.vstack(V), lengths


@pytest.fixture(scope="module")
def seds_file(tmp_path_factory):
    X, V, lengths = steering_moves(np.random.default_rng(0))
    model = SEDS(n_components=2, random_state=0).fit(X, V, lengths)
    path = tmp_path_factory.mktemp("m") / "steer_seds.npz"
    save_model(path, model, ["steer", "steer_rate"], ["rad", "rad/s"])
    return path, model


def test_setpoints_are_the_dynamical_system_one_period_ahead(seds_file):
    path, model = seds_file
    ch = setpoint_channel(path, "steer", 0.02)
    thetas = np.array([[-0.5, 0.0], [0.0, 0.1], [0.39, 0.0], [2.0, -1.0]])  # (steer, steer_rate) rows
    out = ch.step_many(["a", "b", "c", "d"], thetas)
    rate = model.predict(thetas[:, :1])[:, 0]
    for row, (theta, r) in zip(out, zip(thetas[:, 0], rate)):
        assert row["steer"] == pytest.approx((theta + 0.02 * r, r), rel=1e-12, abs=1e-15)
    # the system pulls towards the demonstrations' end point from either side
    assert rate[0] > 0 and rate[3] < 0
    assert ch.step("a", thetas[0]) == out[0]


def test_a_seds_file_is_one_axis_not_a_policy(seds_file, tmp_path):
    path, _ = seds_file
    with pytest.raises(ModelFileError, match="not a policy"):
        setpoint_channel(path, "policy", 0.02)
    rng = np.random.default_rng(1)
    X = rng.normal(size=(200, 2))
    two = SEDS(n_components=1, random_state=0).fit(X, -X, [100, 100])
    p2 = tmp_path / "two.npz"
    save_model(p2, two, ["steer", "pedal", "steer_rate", "pedal_rate"], ["rad", "rad", "rad/s", "rad/s"])
    with pytest.raises(ModelFileError, match="one axis"):
        setpoint_channel(p2, "steer", 0.02)
