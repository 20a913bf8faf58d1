"""Random model factories shared by the model tests (fixtures only, no imports across tests)."""

import numpy as np
import pytest

from lbg_net.models.hmm import GMMHMM
from lbg_net.models.topology import start_mask, transition_mask


def _random_model(rng, n_states, n_mix, n_dims, topology="ergodic", max_jump=1, spread=2.0):
    model = GMMHMM(n_states, n_mix, topology=topology, max_jump=max_jump)
    smask = start_mask(n_states, topology)
    model.startprob_ = rng.dirichlet(np.ones(n_states)) * smask
    model.startprob_ /= model.startprob_.sum()
    mask = transition_mask(n_states, topology, max_jump)
    trans = rng.dirichlet(np.ones(n_states), size=n_states) * mask
    model.transmat_ = trans / trans.sum(axis=1, keepdims=True)
    model.weights_ = rng.dirichlet(np.ones(n_mix), size=n_states)
    model.means_ = rng.normal(size=(n_states, n_mix, n_dims)) * spread
    a = rng.normal(size=(n_states, n_mix, n_dims, n_dims)) * 0.5
    model.covars_ = a @ np.swapaxes(a, -1, -2) + 0.3 * np.eye(n_dims)
    return model


@pytest.fixture
def random_model():
    return _random_model
