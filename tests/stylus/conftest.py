import pytest

from lbg_net.training.stylus import StylusTrainingConfig
from tests.conftest import built_once_a_run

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
    """A folder trained by train_stylus_models with TINY (about 6 s CPU), once a run: its
    readers sit in several xdist groups (the small studies', the stylus modules', the serial
    lane), so each worker would train the same set."""
    from lbg_net.training.stylus import train_stylus_models

    return built_once_a_run(tmp_path_factory, "ch2_models", lambda folder: train_stylus_models(folder, TINY))
