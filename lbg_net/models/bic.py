"""Number of states by the Bayesian Information Criterion (thesis ch. 4).

BIC = −2 log L + p log N, with p counting free parameters only (see
:meth:`GMMHMM.n_free_parameters`) and N the number of samples.
"""

from __future__ import annotations

from collections.abc import Callable, Iterable
from dataclasses import dataclass, field

from lbg_net.models.hmm import GMMHMM
from lbg_net.models.sequences import concatenate


@dataclass
class BICResult:
    best: GMMHMM
    # (n_states, log-likelihood, free parameters, BIC) for every candidate
    table: list[tuple[int, float, int, float]] = field(default_factory=list)


def select_n_states(
    X,
    lengths=None,
    *,
    n_states: Iterable[int],
    template: GMMHMM,
    on_candidate: Callable[[int, float], None] | None = None,
) -> BICResult:
    """Fit ``template``'s configuration for every K in ``n_states``; keep the lowest BIC."""
    X, lengths = concatenate(X, lengths)
    best, best_bic, table = None, float("inf"), []
    for k in n_states:
        params = template.get_params() | {"n_components": int(k)}
        model = GMMHMM(**params, callback=template.callback).fit(X, lengths)
        log_l = model.score(X, lengths)
        p = model.n_free_parameters()
        bic = model.bic(X, lengths)
        table.append((int(k), log_l, p, bic))
        if on_candidate is not None:
            on_candidate(int(k), bic)
        if bic < best_bic:
            best, best_bic = model, bic
    if best is None:
        raise ValueError("n_states is empty")
    return BICResult(best, table)
