"""The one-stream calls (HMMGMR.step, StreamingScorer.push) take a shorter path than the
batched ones once a stream is known (kept buffers, one kernel call): they must give
exactly the batched calls' answers, for every input form, and never hand out a buffer
the next call overwrites."""

import numpy as np
import pytest

from lbg_net.models.hmm_gmr import WEIGHTS, HMMGMR
from lbg_net.models.streaming import StreamingScorer
from tests.models.test_hmm_gmr_batch import bakis_skill


@pytest.mark.parametrize("weights", WEIGHTS)
@pytest.mark.parametrize("form", ["flat", "row", "scalar"])
def test_hmm_gmr_step_equals_step_many_bit_for_bit(weights, form):
    rng = np.random.default_rng(3)
    model = bakis_skill(rng)
    dims = ([0], [2]) if form == "scalar" else ([0, 1], [2, 3])
    one, batch = (HMMGMR(model, *dims, weights=weights, backend="numba") for _ in range(2))
    xs = np.cumsum(rng.normal(scale=0.05, size=(120, 4)), axis=0)
    kept = []
    for t, x in enumerate(xs):
        th, thd = x[dims[0]], x[dims[1]]
        got = {"flat": lambda: one.step("s", th, thd), "row": lambda: one.step("s", th[None], thd[None]),
               "scalar": lambda: one.step("s", float(th[0]), float(thd[0]))}[form]()
        want = batch.step_many(["s"], th[None], thd[None])
        np.testing.assert_array_equal(got[0], want[0][0])
        np.testing.assert_array_equal(got[1], want[1][0])
        kept.append((got[0].copy(), got))
    assert all(np.array_equal(copy, got[0]) for copy, got in kept)   # earlier answers unchanged


def test_streaming_push_equals_push_many_bit_for_bit():
    rng = np.random.default_rng(4)
    models = [bakis_skill(rng), bakis_skill(rng, shared_cov=True)]
    one, batch = (StreamingScorer(models, window=5, backend="numba") for _ in range(2))
    xs = np.cumsum(rng.normal(scale=0.3, size=(150, 4)), axis=0)
    xs[60:70] += 40.0   # far out: renormalised and log-space rows on both paths
    kept = []
    for x in xs:
        got = one.push("s", x)
        np.testing.assert_array_equal(got, batch.push_many(["s"], x[None])[0])
        kept.append((got.copy(), got))
    assert all(np.array_equal(copy, got) for copy, got in kept)
    assert (one.shifted_steps, one.log_space_steps) == (batch.shifted_steps, batch.log_space_steps) != (0, 0)
