"""Compiled per-sample kernels: the batched step of :class:`~lbg_net.models.streaming.StreamingScorer`
(``push``/``push_many``) and of :class:`~lbg_net.models.hmm_gmr.HMMGMR` (``step``/``step_many``).

Each kernel is the NumPy step of its class written as loops over streams, models,
ring places and states, on the class's own pooled state arrays and precomputed
factors (built once by the class; nothing is re-derived here). Same arithmetic,
same branches, same results up to float rounding of sums taken in another order —
the NumPy steps stay in their classes as the reference (``backend="numpy"``), and
tests/models/test_kernels.py compares both step by step. What the loops save is the
NumPy call overhead: at one stream a step is a few thousand flops behind ~40 array
calls. Where they differ, it is on the exact side:

* the scorer propagates only the ring rows in use, through A' = a_ij w_jm' in its
  factors — (Σ_m f_im) a_ij over each state's predecessors (Bakis: max_jump + 1 of K),
  times w_jm' — not the dense (S × S) product, and evaluates the quadratic form on the
  upper triangle of z zᵀ;
* the scorer decides "redo with shifted emissions" per stream (over all its models,
  as NumPy does for one stream); NumPy decides it for the whole batch. Which rows end
  up renormalised therefore differs in a batch, the scores do not (up to rounding);
  the shifted count is per stream (``StreamingScorer.shifted_steps``);
* the scorer's exact log-space recomputation of a row (NumPy: ``_rescue``) sums over
  each state's predecessors and then over its components (log-sum-exp both times:
  equally exact) and re-evaluates the ring's samples for that model only.

Compilation: explicit signatures, ``cache=True``. Importing this module compiles or
loads both kernels (the classes import it when built with ``backend="numba"``, so a
service pays that at start-up, not in its first period). The cache lives
in ``<base>/<source fingerprint>`` (:func:`lbg_net.numba_cache.ensure_cache_dir`: ``NUMBA_CACHE_DIR``, else ``$XDG_CACHE_HOME/lbg_net/numba``, else ``<tmp>/lbg_net-numba-<uid>``; a new folder whenever a library source changes, because numba keys a cached function on its own file only).
"""

from __future__ import annotations

import math

import numba
import numpy as np
from numba import njit

from lbg_net.numba_cache import ensure_cache_dir as _ensure_cache_dir


def ensure_cache_dir() -> str:
    """Where numba caches these kernels (see :func:`lbg_net.numba_cache.ensure_cache_dir`);
    runs before the decorators below."""
    return _ensure_cache_dir(__file__)


ensure_cache_dir()

_F8 = numba.float64
_I8 = numba.intp
_B1 = numba.boolean
# the GIL is kept: a 5 µs kernel gains nothing from releasing it, and re-taking it from
# another thread can cost a switch interval (5 ms)
_JIT = dict(cache=True, error_model="numpy", boundscheck=False)


@njit(inline="always")
def _nan_max(a) -> float:
    """max of a 1-D array; NaN if any entry is NaN (as ``np.max``)."""
    top = a[0]
    for v in a[1:]:
        if v > top or v != v:
            top = v
            if v != v:
                return v
    return top


@njit(inline="always")
def _logaddexp(x: float, y: float) -> float:
    """``np.logaddexp`` (npy_logaddexp): the same cases in the same order."""
    if x == y:
        return x + math.log(2.0)
    d = x - y
    if d > 0:
        return x + math.log1p(math.exp(-d))
    if d <= 0:
        return y + math.log1p(math.exp(d))
    return d


@njit(inline="always")
def _scaled(src, e, dst) -> float:
    """dst = src ⊙ e; returns Σ dst."""
    tot = 0.0
    for i in range(src.shape[0]):
        v = src[i] * e[i]
        dst[i] = v
        tot += v
    return tot


@njit(inline="always")
def _log_sum_exp(terms, n_terms: int) -> float:
    """log Σ exp over terms[:n_terms], as the NumPy rescue computes it: shifted by the
    maximum (by 0 when that is not finite: −inf if every term is −inf)."""
    top = _nan_max(terms[:n_terms])
    safe = top if math.isfinite(top) else 0.0
    acc = 0.0
    for i in range(n_terms):
        d = terms[i] - safe
        acc += 1.0 if d == 0.0 else math.exp(d)  # exp(0) = 1 exactly: one exp saved
    return math.log(acc) + safe


@njit(inline="always")
def _emissions(x, center, quad, j0, j1, S, z, zz, out):
    """Scaled log-densities log N(x) − c_j of every sub-state of models j0..j1−1 into
    out ((j1 − j0)·S,): vec(z zᵀ) · quad, z = [x − centre, 1], on the upper triangle."""
    D = x.shape[0]
    for d in range(D):
        z[d] = x[d] - center[d]
    z[D] = 1.0
    f = 0
    for a in range(D + 1):
        for c in range(a, D + 1):
            zz[f] = z[a] * z[c]
            f += 1
    out[:] = 0.0
    for f in range(quad.shape[0]):
        w = zz[f]
        for q in range(j0 * S, j1 * S):
            out[q - j0 * S] += w * quad[f, q]


@njit
def _exact_rows(j, s, t, todo, n_todo, samples, center, quad, prior, priors, forward, log_weights,
                pred_index, pred_log_a, offsets, underflow, rows, extra, limit):
    """``StreamingScorer._rescue`` for ring places todo[:n_todo] of model j, stream slot s
    (latest sample t): each row recomputed from the raw samples by the exact log-space
    recursion (log-sum-exp over each state's predecessors, then over its components),
    renormalised to sum one, its log sum in ``extra``, its limit afresh."""
    n, S = rows.shape[2], rows.shape[3]
    K, M, P = log_weights.shape[1], log_weights.shape[2], pred_index.shape[2]
    D = samples.shape[2]
    log_b = np.empty((n, S))  # log N(x) of the ring's samples, by ring place
    z, zz = np.empty(D + 1), np.empty(quad.shape[0])
    oldest = t
    for q in range(n_todo):
        oldest = min(oldest, t - (t - todo[q]) % n)
    for u in range(oldest, t + 1):  # the samples of the windows to recompute
        _emissions(samples[s, u % n], center, quad, j, j + 1, S, z, zz, log_b[u % n])
        for i in range(S):
            log_b[u % n, i] += offsets[1, j]
    la, g, terms = np.empty(S), np.empty(K), np.empty(max(P, M))
    for q in range(n_todo):
        k = todo[q]
        start = t - (t - k) % n  # the sample this ring place's window starts at
        p0 = priors[s, k, j] if forward else prior[j]
        for i in range(S):
            la[i] = np.log(p0[i]) + log_b[k, i]
        for u in range(start + 1, t + 1):
            for i in range(K):  # log Σ_m α_(i,m)
                for m in range(M):
                    terms[m] = la[i * M + m]
                g[i] = _log_sum_exp(terms, M)
            for to in range(K):  # log Σ_i α_i a_i,to, then the components' weights and densities
                for p in range(P):
                    terms[p] = g[pred_index[j, to, p]] + pred_log_a[j, to, p]
                into = _log_sum_exp(terms, P)
                for m in range(M):
                    la[to * M + m] = into + log_weights[j, to, m] + log_b[u % n, to * M + m]
        top = _nan_max(la)
        total = 0.0
        if math.isfinite(top):
            for i in range(S):
                la[i] = math.exp(la[i] - top)
                total += la[i]
            for i in range(S):
                rows[j, s, k, i] = la[i] / total
            log_p = top + math.log(total)
        else:
            rows[j, s, k] = 0.0
            log_p = top
        extra[j, s, k] = log_p - offsets[t - start + 1, j]
        limit[j, s, k] = underflow


@njit(
    numba.types.UniTuple(_I8, 2)(
        _I8[::1], _F8[:, ::1],  # idx (B,), X (B, D)
        _F8[::1], _F8[:, ::1], _F8[:, ::1], _F8[:, ::1], _B1,  # centre, quad, prior, startprob, forward?
        _F8[:, :, ::1], _F8[:, :, ::1], _I8[:, :, ::1], _F8[:, :, ::1], _F8[:, :, ::1],
        # weights, log weights, pred_index, pred_a, pred_log_a
        _F8[:, ::1], _F8,  # offsets, underflow
        _F8[:, :, :, ::1], _F8[:, :, ::1], _F8[:, :, ::1],  # rows, extra, limit
        _F8[:, :, ::1], _F8[:, :, :, ::1], numba.int64[::1], numba.int64[::1],  # samples, priors, count, dirty
        _F8[:, ::1],  # out (B, J)
    ),
    **_JIT,
)
def scorer_push(idx, X, center, quad, prior, startprob, forward, weights, log_weights, pred_index, pred_a,
                pred_log_a, offsets, underflow, rows, extra, limit, samples, priors, count, dirty_until, out):
    """``StreamingScorer._push`` (NumPy: ``_push``, ``_advance``, ``_rescue``) for sample X[b]
    of pool slot idx[b], in place on the pooled arrays; out[b, j] = log P(window | λ_j).
    Returns (streams redone with shifted emissions, rows recomputed in log space).

    quad: the scorer's quadratic-form weights on the upper triangle of z zᵀ ((D+1)(D+2)/2,
    J·S); A' = a_ij w_jm' in its factors: weights (J, K, M) and each state's predecessors
    pred_index (J, K, P) with their a (pred_a; padding 0) and logs."""
    B, D = X.shape
    J, S = startprob.shape
    K, M = weights.shape[1], weights.shape[2]
    n, P = rows.shape[2], pred_index.shape[2]
    z, zz = np.empty(D + 1), np.empty(quad.shape[0])
    mass = np.empty(K)
    log_e = np.empty(J * S)
    e = np.empty(S)
    pred = np.empty((J, n, S))
    total = np.empty((J, n))
    used = np.empty((J, S))
    todo = np.empty(n, dtype=np.intp)
    n_shifted = 0
    n_exact = 0
    for b in range(B):
        s = idx[b]
        t = count[s]
        count[s] = t + 1
        place = t % n
        samples[s, place] = X[b]
        # 1. emissions of every sub-state of every model
        _emissions(X[b], center, quad, 0, J, S, z, zz, log_e)
        live = t + 1 if t < n - 1 else n  # ring places 0..live-1 hold rows in use
        first = (place + 1) % n if t >= n - 1 else 0
        length = min(n, t + 1)
        # 2. every row in use propagated by A': (Σ_m f_im) a_ij over j's predecessors i, times w_jm'
        for j in range(J):
            for k in range(live):
                for i in range(K):
                    acc = 0.0
                    for m in range(M):
                        acc += rows[j, s, k, i * M + m]
                    mass[i] = acc
                for to in range(K):
                    acc = 0.0
                    for p in range(P):
                        acc += mass[pred_index[j, to, p]] * pred_a[j, to, p]
                    for m in range(M):
                        pred[j, k, to * M + m] = acc * weights[j, to, m]
            if forward:  # the filter of the previous sample, propagated (π' at the start)
                if t == 0:
                    used[j] = startprob[j]
                else:
                    prev = (place - 1) % n
                    norm = 0.0
                    for i in range(S):
                        norm += pred[j, prev, i]
                    for i in range(S):
                        used[j, i] = pred[j, prev, i] / norm
                priors[s, place, j] = used[j]
            else:
                used[j] = prior[j]
        # 3. rows times the scaled emissions; every row in use must stay above its limit
        ok = True
        for j in range(J):
            for i in range(S):
                e[i] = math.exp(log_e[j * S + i])
            extra[j, s, place] = 0.0
            limit[j, s, place] = underflow
            for k in range(live):
                tot = _scaled(used[j] if k == place else pred[j, k], e, rows[j, s, k])
                total[j, k] = tot
                if not tot > limit[j, s, k]:  # NaN too
                    ok = False
        if ok:
            for j in range(J):
                out[b, j] = (math.log(total[j, first]) + offsets[length, j]) + extra[j, s, first]
            continue
        # far from the model: shift by this sample's best sub-state and renormalise every row;
        # rows below their limit even so are recomputed exactly in log space
        n_shifted += 1
        dirty_until[s] = t + n
        for j in range(J):
            shift = _nan_max(log_e[j * S : (j + 1) * S])
            for i in range(S):
                e[i] = math.exp(log_e[j * S + i] - shift)
            n_todo = 0
            for k in range(live):
                tot = _scaled(used[j] if k == place else pred[j, k], e, rows[j, s, k])
                if not tot > limit[j, s, k]:
                    todo[n_todo] = k
                    n_todo += 1
                for i in range(S):
                    rows[j, s, k, i] /= tot
                extra[j, s, k] += np.log(tot)
                limit[j, s, k] /= tot  # renormalising magnifies what was lost before
                extra[j, s, k] += shift
            if n_todo:
                n_exact += n_todo
                _exact_rows(j, s, t, todo, n_todo, samples, center, quad, prior, priors, forward,
                            log_weights, pred_index, pred_log_a, offsets, underflow, rows, extra, limit)
            out[b, j] = extra[j, s, first] + offsets[length, j]
    return n_shifted, n_exact


@njit(
    numba.void(
        _I8[::1], _F8[:, ::1], _B1[::1],  # idx (B,), u = [θ̇, θ, 1] (B, n_in + 1), fresh (B,)
        _F8[::1], _F8[:, ::1], _F8[::1], _F8[::1], _I8[::1],  # centre, proj, offset, log_const, col_start
        _I8[::1], _F8[:, ::1], _F8[::1],  # band offsets (to − from), band log a (bands, K), log prior
        _F8[:, ::1], _F8[:, :, ::1],  # gain (K·(dp + dv), n_in + 1), log_h pool (slots, rows, K)
        _F8[:, ::1], _F8[:, ::1],  # θ̂ (B, dp), θ̂̇ (B, dv)
    ),
    **_JIT,
)
def gmr_step(idx, u, fresh, center, proj, offset, log_const, col_start, band_offset, band_log_a, log_prior,
             gain, log_h, theta_hat, theta_dot_hat):
    """``HMMGMR.step_many`` after slot allocation: for stream slot idx[b] the exact
    log-space filter step on u[b] (prior instead of the belief where ``fresh``), log h
    stored up to its maximum, and the GMR outputs."""
    B, n_u = u.shape
    n_in = n_u - 1
    n_slots, R, K = log_h.shape
    dp, dv = theta_hat.shape[1], theta_dot_hat.shape[1]
    W = proj.shape[1]
    y = np.empty(W)
    log_b = np.empty((R, K))
    la = np.empty(K)
    h = np.empty(K)
    per_state = np.empty((K, dp + dv))
    for b in range(B):
        s = idx[b]
        # emissions of every row and state from the whitened residual (u − centre) P − offset
        for c in range(W):
            y[c] = 0.0
        for i in range(n_in):
            ci = u[b, i] - center[i]
            for c in range(W):
                y[c] += ci * proj[i, c]
        for g in range(R * K):
            maha = 0.0
            for c in range(col_start[g], col_start[g + 1]):
                r = y[c] - offset[c]
                maha += r * r
            log_b[g // K, g % K] = log_const[g] - 0.5 * maha
        for o in range(K):  # every state's regressions [gain | offset] · [θ̇, θ, 1]: θ̂_k on θ̇, θ̂̇_k on θ
            for d in range(dp + dv):
                lo, hi = (0, dv) if d < dp else (dv, n_in)  # the gain's other block is zero
                acc = 0.0
                for i in range(lo, hi):
                    acc += u[b, i] * gain[o * (dp + dv) + d, i]
                per_state[o, d] = acc + gain[o * (dp + dv) + d, n_in]
        for r in range(R):
            # prediction: log Σ_i h_i a_ij, one logaddexp per diagonal of A (main diagonal first)
            if fresh[b]:
                for k in range(K):
                    la[k] = log_prior[k]
            else:
                for k in range(K):
                    la[k] = -math.inf
                for q in range(band_offset.shape[0]):
                    off = band_offset[q]
                    lo, hi = max(0, off), K + min(0, off)
                    if q == 0 and off == 0:
                        for k in range(K):
                            la[k] = log_h[s, r, k] + band_log_a[q, k]
                    else:
                        for k in range(lo, hi):
                            la[k] = _logaddexp(la[k], log_h[s, r, k - off] + band_log_a[q, k])
            for k in range(K):
                la[k] += log_b[r, k]
            top = _nan_max(la)
            if top == -math.inf:  # impossible from the belief: restart from the prior
                for k in range(K):
                    la[k] = log_prior[k] + log_b[r, k]
                top = _nan_max(la)
            norm = 0.0
            for k in range(K):
                v = la[k] - top
                log_h[s, r, k] = v
                h[k] = math.exp(v)
                norm += h[k]
            for k in range(K):
                h[k] /= norm
            if r == 0:
                for d in range(dp):
                    acc = 0.0
                    for k in range(K):
                        acc += h[k] * per_state[k, d]
                    theta_hat[b, d] = acc
            if r == R - 1:
                for d in range(dv):
                    acc = 0.0
                    for k in range(K):
                        acc += h[k] * per_state[k, dp + d]
                    theta_dot_hat[b, d] = acc
