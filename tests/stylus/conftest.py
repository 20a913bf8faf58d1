import pytest

from lbg_net.training.stylus import StylusTrainingConfig

#: tiny models: two users, three strokes of each basic gesture, few states
TINY = StylusTrainingConfig(
    users=2,
    repetitions=3,
    heldout_users=1,
    pretest_novices=1,
    n_states=4,
    n_mix=1,
    n_iter=5,
    hcrf_hidden=4,
    hcrf_max_iter=25,
)


@pytest.fixture(scope="session")
def tiny_config():
    return TINY


@pytest.fixture(scope="session")
def tiny_models(tmp_path_factory):
    """A folder trained by train_stylus_models with TINY (about 10-20 s)."""
    from lbg_net.training.stylus import train_stylus_models

    return train_stylus_models(tmp_path_factory.mktemp("ch2_models"), TINY)
