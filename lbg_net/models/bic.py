"""Number of states by the Bayesian Information Criterion (thesis ch. 4.3: "the number of
hidden states in HMMs were set by BIC"), with an effective sample count for 50 Hz data.

Naive BIC = −2 log L + p log N, p the free parameters (:meth:`GMMHMM.n_free_parameters`),
N the number of frames. It assumes N independent samples; 50 Hz frames are not (their
integrated autocorrelation times reach hundreds of frames, :mod:`lbg_net.models.autocorr`),
so the naive penalty is far too small and the curve keeps falling (measured on the ch. 4
demonstrations: to K = 60 for λ_K, 120 for λ_θ).

**Effective BIC** (``effective="max"``, the default here): with demonstration i of T_i
frames worth N_eff,i = T_i/τ_i independent samples (τ_i its integrated autocorrelation
time, Sokal's automatic window, the slowest feature; see :mod:`~lbg_net.models.autocorr`),

    BIC_eff = −2 Σ_i (N_eff,i / T_i) log L_i + p log N_eff,    N_eff = Σ_i N_eff,i.

Replacing N by N_eff in the penalty alone would *lower* the penalty and overfit worse:
log L_i sums T_i log-densities, i.e. it counts each independent sample τ_i times. The
likelihood term is therefore tempered by the same factor 1/τ_i (each effective sample
contributes the average log-density of the τ_i frames it stands for); both terms are then
on the scale of N_eff independent observations. With one τ for all demonstrations this is
BIC_naive-with-N_eff divided by τ: the penalty per parameter grows by τ·log N_eff / log N
relative to the likelihood. ``effective=None`` gives the naive BIC (both columns are in
the table either way).

**Grid.** The candidates ``n_states`` are fitted; while the minimum sits at the top of the
fitted candidates the grid is extended upward by its top step, up to ``max_states``;
while it sits at the bottom (and K > 1) downward by its bottom step. A minimum still on
an edge — the top after the cap, or a bottom below which nothing could be fitted — raises
:class:`BICEdgeError` naming the model and the grid: the curve did not turn, there is no
choice to make. A minimum at K = 1 is accepted (no smaller model exists). A fit that fails
(``LinAlgError``, an underflowing sequence) or a K that ``check`` rejects is a table row
with its reason, skipped, never a crash.

**Check.** With ``heldout`` every fitted K is also scored on held-out data: by default
leave-one-demonstration-out (fitted on all demonstrations but one, the held-out one
scored); with ``heldout_groups`` (one label per demonstration, e.g. its track)
leave-one-group-out (fitted on the demonstrations of every other group, the group's
scored), so that a held-out drive cannot be explained by another drive of the same track.
The column is Σ_i log P(O_i | λ_{−g(i)}) / Σ_i T_i (nats per frame). It is printed beside
BIC, never used to choose.
"""

from __future__ import annotations

import logging
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass, field
from typing import NamedTuple

import numpy as np

from lbg_net.models.autocorr import COMBINE, effective_samples
from lbg_net.models.hmm import GMMHMM
from lbg_net.models.sequences import concatenate, split

log = logging.getLogger("lbg_net.models.bic")

#: what a fit may raise on data a K cannot describe; reported in the table, the K skipped
FIT_ERRORS = (np.linalg.LinAlgError, FloatingPointError)


class BICEdgeError(ValueError):
    """The BIC minimum lies on an edge of the grid that cannot be extended."""


class BICRow(NamedTuple):
    """One candidate K. The first four fields are the old table's (K, log L, p, BIC)."""

    n_states: int
    log_likelihood: float          # log L of all demonstrations (nan if the fit failed)
    free_parameters: int           # p (0 if not fitted)
    bic: float                     # the selecting criterion (effective BIC, or naive) (nan: failed)
    bic_naive: float = float("nan")  # −2 log L + p log N, N = frames
    heldout_ll: float = float("nan")  # leave-one-demonstration-out log-likelihood per frame
    n_iter: int = 0                # EM iterations of the full-data fit
    converged: bool = False        # EM stopped by ``tol`` (not by ``n_iter``)
    error: str = ""                # why this K was skipped ("" = fitted)

    @property
    def ok(self) -> bool:
        return not self.error


@dataclass
class BICResult:
    best: GMMHMM
    table: list[BICRow] = field(default_factory=list)   # sorted by K
    n_samples: int = 0
    n_effective: float = 0.0                            # Σ_i N_eff,i (= n_samples if naive)
    tau: list[float] = field(default_factory=list)      # τ_i per demonstration
    effective: str | None = "max"
    heldout_by: str = "demonstration"                   # what a held-out fold leaves out

    @property
    def chosen(self) -> int:
        return int(self.best.n_components)

    def heldout_best(self) -> BICRow | None:
        rows = [r for r in self.table if r.ok and np.isfinite(r.heldout_ll)]
        return max(rows, key=lambda r: r.heldout_ll) if rows else None

    def reason(self) -> str:
        """One sentence: which K, by what, and how the held-out check compares."""
        row = next(r for r in self.table if r.n_states == self.chosen)
        crit = f"effective BIC (N_eff = {self.n_effective:.0f} of {self.n_samples} frames)" \
            if self.effective else f"BIC (N = {self.n_samples})"
        fitted = [r.n_states for r in self.table if r.ok]
        where = "K = 1, the smallest model (BIC rises from it)" if self.chosen == 1 else "an interior minimum"
        text = f"K = {self.chosen}: lowest {crit} over K = {fitted[0]}..{fitted[-1]}, {where}"
        hb = self.heldout_best()
        if hb is not None:
            text += (f"; held-out log-likelihood (leave one {self.heldout_by} out) {row.heldout_ll:.2f} "
                     f"nats/frame at K = {self.chosen}, best {hb.heldout_ll:.2f} at K = {hb.n_states}")
        return text


def weighted_log_likelihood(model: GMMHMM, X, lengths, weights: np.ndarray) -> tuple[float, float]:
    """(log L, Σ_i w_i log L_i) of sequences X (n_samples, D) under ``model``."""
    per_seq = model.score_sequences(X, lengths)
    return float(per_seq.sum()), float(np.dot(weights, per_seq))


def heldout_log_likelihood(X, lengths, template: GMMHMM, n_states: int, groups: Sequence | None = None) -> float:
    """Held-out log-likelihood per frame of K = ``n_states``: Σ_i log P(O_i | λ_{−g(i)}) / Σ_i T_i,
    λ_{−g} fitted with ``template``'s settings on every sequence outside group g. ``groups``:
    one label per sequence (default: each sequence its own group, leave-one-out). NaN if
    there is one group or a fold's fit fails."""
    X, lengths = concatenate(X, lengths)
    seqs = split(X, lengths)
    labels = list(range(len(seqs))) if groups is None else list(groups)
    if len(labels) != len(seqs):
        raise ValueError(f"heldout_groups has {len(labels)} labels for {len(seqs)} sequences")
    folds = list(dict.fromkeys(labels))
    if len(folds) < 2:
        return float("nan")
    total = 0.0
    for g in folds:
        train = [s for s, lab in zip(seqs, labels) if lab != g]
        test = [s for s, lab in zip(seqs, labels) if lab == g]
        try:
            model = _fit(template, n_states, train)
            total += float(model.score_sequences(test).sum())
        except FIT_ERRORS:
            return float("nan")
    return total / float(sum(lengths))


def _fit(template: GMMHMM, k: int, X, lengths=None) -> GMMHMM:
    params = template.get_params() | {"n_components": int(k)}
    return GMMHMM(**params, callback=template.callback).fit(X, lengths)


def _grid_text(table: Sequence[BICRow]) -> str:
    return ", ".join(f"{r.n_states}{'' if r.ok else ' (skipped)'}" for r in table)


def select_n_states(
    X,
    lengths=None,
    *,
    n_states: Iterable[int],
    template: GMMHMM,
    on_candidate: Callable[[int, float], None] | None = None,
    effective: str | None = "max",
    max_states: int | None = None,
    extend: bool = True,
    heldout: bool = True,
    heldout_groups: Sequence | None = None,
    check: Callable[[int], str | None] | None = None,
    name: str = "model",
) -> BICResult:
    """K by BIC over ``n_states`` (extended while the minimum is on an edge; see the module).

    X : (n_samples, D) with ``lengths``, or a list of (T_i, D) demonstrations.
    template : a GMMHMM whose settings every candidate uses (only K changes).
    effective : ``"max"`` / ``"mean"`` (how features' τ combine) for the effective BIC,
        None for the naive one.
    max_states : the cap of the upward extension (default: 4 × the largest candidate).
    extend : False fits ``n_states`` only (an edge minimum is still an error).
    heldout : also compute the held-out column (leave one demonstration out).
    heldout_groups : one label per demonstration; the held-out column then leaves one group
        out (e.g. the demonstrations' tracks).
    check : ``check(K)`` returns why the data cannot support K (the row is skipped), or None.
    name : the model's name in messages.
    """
    X, lengths = concatenate(X, lengths)
    if not np.isfinite(X).all():
        bad = np.argwhere(~np.isfinite(X))[0]
        raise ValueError(f"{name}: NaN or infinity in the data (sample {bad[0]}, feature {bad[1]})")
    grid = sorted({int(k) for k in n_states})
    if not grid:
        raise ValueError(f"{name}: n_states is empty")
    if grid[0] < 1:
        raise ValueError(f"{name}: n_states must be >= 1 (got {grid[0]})")
    if effective is not None and effective not in COMBINE:
        raise ValueError(f"effective must be one of {COMBINE} or None, got {effective!r}")
    cap = max_states if max_states is not None else 4 * grid[-1]
    seqs = split(X, lengths)
    n = float(X.shape[0])
    n_eff_i = effective_samples(seqs, effective) if effective else np.asarray(lengths, dtype=float)
    weights = n_eff_i / np.asarray(lengths, dtype=float)
    n_eff = float(n_eff_i.sum())
    up = grid[-1] - grid[-2] if len(grid) > 1 else max(grid[-1], 1)
    down = grid[1] - grid[0] if len(grid) > 1 else max(grid[0] // 2, 1)
    rows: dict[int, BICRow] = {}
    models: dict[int, GMMHMM] = {}

    def candidate(k: int) -> None:
        why = check(k) if check is not None else None
        if why is None:
            try:
                model = _fit(template, k, X, lengths)
                log_l, tempered = weighted_log_likelihood(model, X, lengths, weights)
            except FIT_ERRORS as exc:
                why = f"fit failed: {type(exc).__name__}: {exc}"
        if why is not None:
            rows[k] = BICRow(k, float("nan"), 0, float("nan"), error=why)
            log.warning("%s: K = %d skipped: %s", name, k, why)
            return
        p = model.n_free_parameters()
        models[k] = model
        rows[k] = BICRow(k, log_l, p, -2.0 * tempered + p * np.log(n_eff), -2.0 * log_l + p * np.log(n),
                         n_iter=model.n_iter_, converged=bool(model.converged_))
        if on_candidate is not None:
            on_candidate(k, rows[k].bic)

    for k in grid:
        candidate(k)
    while True:
        fitted = sorted(k for k in rows if rows[k].ok)
        if not fitted:
            raise BICEdgeError(f"{name}: no candidate K could be fitted (grid {_grid_text(_sorted(rows))}): "
                               + "; ".join(f"K = {k}: {r.error}" for k, r in sorted(rows.items())))
        best = min(fitted, key=lambda k: rows[k].bic)
        if len(fitted) > 1 and fitted[0] < best < fitted[-1]:
            break
        if best == fitted[-1] and (len(fitted) > 1 or best != 1):
            nxt = max(rows) + up
            if extend and nxt <= cap and max(rows) == best:
                candidate(nxt)
                continue
            raise BICEdgeError(
                f"{name}: the BIC minimum is at the top of the grid (K = {best}; grid {_grid_text(_sorted(rows))}, "
                f"cap {cap}): the curve did not turn, no K is chosen; raise the cap (max_states) or check the data")
        if best == 1:
            break
        nxt = max(1, min(rows) - down)
        if extend and min(rows) == best and nxt not in rows:
            candidate(nxt)
            continue
        raise BICEdgeError(
            f"{name}: the BIC minimum is at the bottom of the grid (K = {best}; grid {_grid_text(_sorted(rows))}) "
            "and no smaller K could be fitted: the curve did not turn, no K is chosen")
    if heldout:
        for k in sorted(models):
            rows[k] = rows[k]._replace(heldout_ll=heldout_log_likelihood(X, lengths, template, k, heldout_groups))
    result = BICResult(models[best], _sorted(rows), int(n), n_eff, [float(t) for t in np.asarray(lengths) / n_eff_i],
                       effective, "demonstration" if heldout_groups is None else "group")
    if not rows[best].converged:
        log.warning("%s: EM did not converge at K = %d in %d iterations (n_iter)", name, best, rows[best].n_iter)
    return result


def _sorted(rows: dict[int, BICRow]) -> list[BICRow]:
    return [rows[k] for k in sorted(rows)]
