import pytest

from lbg_net.training.stylus import StylusTrainingConfig

#: tiny models: the square and the default peg route, two demonstrations each, few states
TINY = StylusTrainingConfig(
    demonstrations=2,
    peg_routes=0,
    square_side_m=0.05,
    heldout=1,
    calibration_runs=1,
    n_states=4,
    n_mix=1,
    n_iter=5,
    hcrf_hidden=4,
    hcrf_max_iter=25,
)


@pytest.fixture(scope="session")
def tiny_models(tmp_path_factory):
    """A folder trained by train_stylus_models with TINY (about 10 s)."""
    from lbg_net.training.stylus import train_stylus_models

    return train_stylus_models(tmp_path_factory.mktemp("ch2_models"), TINY)
