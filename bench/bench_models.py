"""Skill-model benchmarks against hmmlearn, measured in the same run.

    python bench/bench_models.py            # all
    python bench/bench_models.py --only similarity gmr

1. similarity: one 25-state, 2-component, 8-D full-covariance Bakis HMM on a
   5-sample window — StreamingScorer.push per step, compiled (numba) and NumPy backends,
   vs hmmlearn GMMHMM.score on the same window (same start prior). Targets: >= 300x,
   push <= 10 µs.
2. gmr: one HMM-GMR step (25 states; steering θ, θ̇ 1-D each, and 3-D each), every
   weighting, both backends. Target <= 10 µs.
3. baum-welch: 30 sequences x 500 samples, 25 states (2 components, 8-D), same
   initial parameters, 10 EM iterations each. Target: no slower than hmmlearn.
4. hcrf: training on 600 windows (5 samples) of 9 features, 15 hidden states, 6 labels. Target < 60 s.
5. batched: HMMGMR.step_many and StreamingScorer.push / push_many for 50 streams
   (25-state Bakis models) on expert-like, novice-like and far-out inputs.
   Every current backend (numba, numpy); ``--baseline REV`` also times the modules
   ``hmm_gmr.py`` and ``streaming.py`` of git revision REV, alternating call by call
   with the current ones in the same run.
6. setpoints: HMM-GMR set-point error (RMSE of θ̂ against the held-out expert's θ, θ̂̇
   against θ̇) of every weighting, on chapter-4 drives (lbg_net.training.drive.collect_drives:
   expert demonstrations on random tracks, held-out expert runs), thesis and context
   features, 25-state Bakis models, relative and absolute covariance floors.
Start-up (compile / cache load of the kernels): bench/bench_inference_rigs.py --startup.
"""

from __future__ import annotations

import argparse
import importlib.util
import subprocess
import sys
import time
import warnings
from pathlib import Path

import numpy as np

from lbg_net.models.hmm import GMMHMM
from lbg_net.models.topology import transition_mask


def stats(samples_s: list[float], rounds: int = 5) -> str:
    """Median and p99 of all samples, and the best median of ``rounds`` consecutive
    chunks (the machine is shared: the best round is closest to the uncontended cost)."""
    a = np.asarray(samples_s) * 1e6
    best = min(np.median(chunk) for chunk in np.array_split(a, rounds))
    return f"median {np.median(a):9.2f} µs   best-round median {best:9.2f} µs   p99 {np.percentile(a, 99):9.2f} µs"


def random_bakis(rng, n_states=25, n_mix=2, n_dims=8, max_jump=2) -> GMMHMM:
    model = GMMHMM(n_states, n_mix, topology="bakis", max_jump=max_jump)
    model.startprob_ = np.eye(n_states)[0]
    trans = rng.dirichlet(np.ones(n_states), size=n_states) * transition_mask(
        n_states, "bakis", max_jump
    )
    trans[np.arange(n_states), np.arange(n_states)] += 3.0  # realistic dwell times
    model.transmat_ = trans / trans.sum(axis=1, keepdims=True)
    model.weights_ = rng.dirichlet(np.ones(n_mix) * 3, size=n_states)
    model.means_ = np.cumsum(rng.normal(size=(n_states, n_mix, n_dims)), axis=0)
    a = rng.normal(size=(n_states, n_mix, n_dims, n_dims)) * 0.4
    model.covars_ = a @ np.swapaxes(a, -1, -2) + 0.2 * np.eye(n_dims)
    return model


def to_hmmlearn(model: GMMHMM, startprob=None):
    from hmmlearn.hmm import GMMHMM as Ref

    ref = Ref(
        model.n_components,
        model.weights_.shape[1],
        covariance_type="full",
        init_params="",
        params="",
    )
    ref.startprob_ = model.startprob_ if startprob is None else startprob
    ref.transmat_, ref.weights_, ref.means_, ref.covars_ = (
        model.transmat_,
        model.weights_,
        model.means_,
        model.covars_,
    )
    ref.n_features = model.n_features
    return ref


def bench_similarity(rng) -> None:
    from lbg_net.models.streaming import BACKENDS, StreamingScorer

    print("\n== similarity: 25 states x 2 components, 8-D full covariance, window 5 ==")
    model = random_bakis(rng)
    stream, _ = model.sample(3000, random_state=1)
    ref = to_hmmlearn(model, startprob=model.start_occupancy())
    scorers = {b: StreamingScorer([model], window=5, backend=b) for b in BACKENDS}
    for b, scorer in scorers.items():  # warm-up, and the same score as hmmlearn on the same window
        got = [scorer.push("check", x)[0] for x in stream[:50]][-1]
        assert abs(got - ref.score(stream[45:50])) < 1e-8 * abs(got), f"{b} scorer disagrees with hmmlearn"
    # the backends take turns every 100 pushes (call by call, each evicts the other's data from
    # the caches, which a service running one of them does not see)
    ours = alternate({f"StreamingScorer.push {b}": (lambda t, s=s: s.push("rig", stream[t]))
                      for b, s in scorers.items()}, len(stream), block=100)
    windows = range(5, 205)  # hmmlearn: ms per window here, fewer windows
    theirs = alternate({"hmmlearn GMMHMM.score(window)": lambda t: ref.score(stream[t : t + 5]),
                        "GMMHMM.score(window)": lambda t: model.score(stream[t : t + 5])}, len(windows))
    hl = np.median(theirs["hmmlearn GMMHMM.score(window)"])
    for b in BACKENDS:
        med = np.median(ours[f"StreamingScorer.push {b}"])
        print(f"{b:6s} push median {med * 1e6:7.2f} µs (target <= 10 µs); hmmlearn / {b}: {hl / med:9.1f} x "
              f"(target >= 300 x)")
    print(f"numpy / numba (push medians): {np.median(ours['StreamingScorer.push numpy']) / np.median(ours['StreamingScorer.push numba']):.2f} x")
    for n_models in (4, 8):
        models = [random_bakis(np.random.default_rng(s)) for s in range(n_models)]
        multi = {b: StreamingScorer(models, window=5, backend=b) for b in BACKENDS}
        times = alternate({f"{n_models} models per push {b}": (lambda t, s=s: s.push("rig", stream[t]))
                           for b, s in multi.items()}, 2000, block=100)
        print("   per model: " + ", ".join(f"{name.split()[-1]} {np.median(v) / n_models * 1e6:.2f} µs"
                                           for name, v in times.items()))


def bench_gmr(rng) -> None:
    from lbg_net.models.hmm_gmr import BACKENDS, WEIGHTS, HMMGMR

    for dim in (1, 3):
        print(f"\n== HMM-GMR step: 25 states, theta {dim}-D, theta_dot {dim}-D (target <= 10 µs) ==")
        model = random_bakis(rng, n_states=25, n_mix=1, n_dims=2 * dim, max_jump=1)
        stream, _ = model.sample(3000, random_state=2)
        calls = {}
        for weights in WEIGHTS:
            for b in BACKENDS:
                gmr = HMMGMR(model, list(range(dim)), list(range(dim, 2 * dim)), weights=weights, backend=b)
                calls[f"step {weights} {b}"] = lambda t, g=gmr, d=dim: g.step("rig", stream[t, :d], stream[t, d:])
        times = alternate(calls, len(stream), block=100)
        print("   numpy / numba (medians): " + ", ".join(
            f"{w} {np.median(times[f'step {w} numpy']) / np.median(times[f'step {w} numba']):.2f} x" for w in WEIGHTS))


def bench_baum_welch(rng, n_iter: int = 10) -> None:
    from hmmlearn.hmm import GMMHMM as Ref

    print(
        f"\n== Baum-Welch: 30 sequences x 500 samples, 25 states x 2 components, 8-D, {n_iter} iterations =="
    )
    truth = random_bakis(rng)
    seqs = [truth.sample(500, random_state=100 + i)[0] for i in range(30)]
    X, lengths = np.concatenate(seqs), [500] * 30
    init = GMMHMM(25, 2, topology="bakis", max_jump=2, n_iter=0, random_state=0).fit(X, lengths)
    ours = GMMHMM(
        25, 2, topology="bakis", max_jump=2, n_iter=n_iter, tol=-np.inf, init="none", min_covar=1e-3,
        covar_floor="absolute",  # hmmlearn's min_covar is absolute
    )
    for name in ("startprob_", "transmat_", "weights_", "means_", "covars_"):
        setattr(ours, name, getattr(init, name).copy())
    t0 = time.perf_counter()
    ours.fit(X, lengths)
    t_ours = time.perf_counter() - t0
    ref = Ref(
        25, 2, covariance_type="full", n_iter=n_iter, tol=-np.inf, init_params="", params="stmcw"
    )
    ref.startprob_, ref.transmat_ = init.startprob_.copy(), init.transmat_.copy()
    ref.weights_, ref.means_, ref.covars_ = (
        init.weights_.copy(),
        init.means_.copy(),
        init.covars_.copy(),
    )
    ref.n_features = 8
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        t0 = time.perf_counter()
        ref.fit(X, lengths)
        t_ref = time.perf_counter() - t0
    print(
        f"ours      {t_ours:8.2f} s  ({t_ours / n_iter * 1e3:7.1f} ms/iter)  final log L {ours.score(X, lengths):.6g}"
    )
    try:
        ref_final = f"final log L {ref.score(X, lengths):.6g}"
    except ValueError as exc:  # hmmlearn floors covariances only at init; they can collapse in EM
        ref_final = f"score failed after fit: {exc}"
    ref_hist = getattr(ref.monitor_, "history", [])
    print(f"hmmlearn  {t_ref:8.2f} s  ({t_ref / n_iter * 1e3:7.1f} ms/iter)  {ref_final}")
    print(
        f"          last EM log L: ours {ours.history_[-1]:.6g}, hmmlearn {ref_hist[-1] if ref_hist else float('nan'):.6g}; "
        f"ours min covariance eigenvalue {np.linalg.eigvalsh(ours.covars_).min():.3g}, "
        f"hmmlearn {np.linalg.eigvalsh(ref.covars_).min():.3g}"
    )
    print(f"ratio (hmmlearn / ours)  {t_ref / t_ours:6.1f} x   (target >= 1 x)")


def bench_hcrf() -> None:
    from lbg_net.models.hcrf import HCRF
    from lbg_net.models.synthetic import gestures, windows

    print("\n== HCRF training: 600 windows x 5 samples, 9 features, 15 hidden states, 6 labels ==")
    seqs, labels = gestures(10, seed=0)
    wins, wlabels = windows(seqs, labels, 5, 10, seed=1)
    t0 = time.perf_counter()
    model = HCRF(n_hidden=15, sigma2=10.0, max_iter=300, random_state=0).fit(wins, wlabels)
    elapsed = time.perf_counter() - t0
    test, test_labels = gestures(5, seed=2)
    twins, tlabels = windows(test, test_labels, 5, 5, seed=3)
    acc = np.mean(model.predict(twins) == np.array(tlabels))
    print(
        f"fit {elapsed:6.2f} s, {model.n_iter_} L-BFGS iterations, converged={model.converged_}, "
        f"held-out window accuracy {100 * acc:.1f} %   (target < 60 s)"
    )
    from lbg_net.models.hcrf import HCRFWindowScorer

    scorer = HCRFWindowScorer(model, window=5)
    times = []
    for x in np.concatenate(test)[:2000]:
        t0 = time.perf_counter()
        scorer.push("rig", x)
        times.append(time.perf_counter() - t0)
    print(f"HCRFWindowScorer.push (window 5)       {stats(times)}")


def _git_source(rev: str, name: str) -> str:
    root = Path(__file__).resolve().parents[1]
    return subprocess.run(
        ["git", "show", f"{rev}:lbg_net/models/{name}.py"], cwd=root, check=True,
        capture_output=True, text=True,
    ).stdout


def baseline_module(rev: str, name: str, helpers: tuple[str, ...] = ("gaussian",)):
    """``lbg_net/models/<name>.py`` as it was at git revision ``rev``, loaded as a module,
    with the ``helpers`` modules it imports also taken from ``rev``."""
    def load(module_name: str, source_name: str):
        spec = importlib.util.spec_from_loader(module_name, loader=None)
        module = importlib.util.module_from_spec(spec)
        sys.modules[module_name] = module  # dataclasses look their module up
        exec(compile(_git_source(rev, source_name), f"{rev}:lbg_net/models/{source_name}.py", "exec"),
             module.__dict__)
        return module

    saved = {h: sys.modules.get(f"lbg_net.models.{h}") for h in helpers}
    try:
        for h in helpers:  # the old module binds the old helpers' names at import
            sys.modules[f"lbg_net.models.{h}"] = load(f"_baseline_{rev}_{h}", h)
        return load(f"_baseline_{rev}_{name}", name)
    finally:
        for h, mod in saved.items():
            if mod is None:
                sys.modules.pop(f"lbg_net.models.{h}", None)
            else:
                sys.modules[f"lbg_net.models.{h}"] = mod


def drives(model, n_streams, n_steps, scale, seed):
    """(n_steps, n_streams, D): samples of ``model`` plus ``scale`` x N(0, I) (expert: 0)."""
    rng = np.random.default_rng(seed)
    xs = np.stack([model.sample(n_steps, random_state=seed + i)[0] for i in range(n_streams)], axis=1)
    return xs + scale * rng.standard_normal(xs.shape)


DRIVES = {"expert": 0.0, "novice": 3.0, "far (100 sd)": 100.0}


def alternate(calls: dict, n_steps: int, block: int = 1) -> dict:
    """Time each callable of ``calls`` (name -> f(step)) on every step, taking turns every
    ``block`` steps (1: call by call), and print the wall-clock stats and the median CPU
    time of this thread (less affected by the other work on a shared machine). Returns
    the wall times (s) by name."""
    wall = {name: [] for name in calls}
    cpu = {name: [] for name in calls}
    for start in range(0, n_steps, block):
        for name, f in calls.items():
            for t in range(start, min(start + block, n_steps)):
                c0, t0 = time.thread_time_ns(), time.perf_counter()
                f(t)
                wall[name].append(time.perf_counter() - t0)
                cpu[name].append(time.thread_time_ns() - c0)
    for name in calls:
        print(f"{name:28s} {stats(wall[name])}   CPU median {np.median(cpu[name]) / 1e3:9.2f} µs")
    return wall


def bench_batched(rng, baseline: str | None, n_streams: int = 50, n_steps: int = 400) -> None:
    from lbg_net.models import hmm_gmr, streaming

    # (HMM-GMR module, scorer module, constructor options): each current backend, the baseline
    versions = {f"now {b}": (hmm_gmr, streaming, {"backend": b}) for b in getattr(hmm_gmr, "BACKENDS", ())}
    versions = versions or {"now": (hmm_gmr, streaming, {})}
    if baseline:
        versions[baseline] = (baseline_module(baseline, "hmm_gmr"), baseline_module(baseline, "streaming"), {})
    ids = [f"rig{i}" for i in range(n_streams)]
    for dim in (1, 3):
        model = random_bakis(rng, n_states=25, n_mix=1, n_dims=2 * dim, max_jump=1)
        for drive, scale in DRIVES.items():
            xs = drives(model, n_streams, n_steps, scale, seed=7)
            print(f"\n== HMMGMR: {n_streams} streams, 25 states, theta {dim}-D, {drive} ==")
            calls = {}
            for label, (mod, _, kw) in versions.items():
                for w in mod.WEIGHTS:
                    g, one = (mod.HMMGMR(model, list(range(dim)), list(range(dim, 2 * dim)), weights=w, **kw)
                              for _ in range(2))
                    calls[f"{label} {w} step_many"] = (
                        lambda t, g=g, xs=xs, dim=dim: g.step_many(ids, xs[t, :, :dim], xs[t, :, dim:])
                    )
                    calls[f"{label} {w} step"] = (
                        lambda t, g=one, xs=xs, dim=dim: g.step("rig0", xs[t, 0, :dim], xs[t, 0, dim:])
                    )
            alternate(calls, n_steps)
    model = random_bakis(rng)  # 25 states x 2 components, 8-D
    for drive, scale in DRIVES.items():
        xs = drives(model, n_streams, n_steps, scale, seed=8)
        print(f"\n== StreamingScorer: {n_streams} streams, 25 states x 2 comp., 8-D, window 5, {drive} ==")
        calls = {}
        for label, (_, mod, kw) in versions.items():
            many, one = (mod.StreamingScorer([model], window=5, **kw) for _ in range(2))
            calls[f"{label} push_many"] = lambda t, s=many, xs=xs: s.push_many(ids, xs[t])
            calls[f"{label} push"] = lambda t, s=one, xs=xs: s.push("rig0", xs[t, 0])
        alternate(calls, n_steps)


def bench_setpoints(n_states: int = 25) -> None:
    from lbg_net.models.hmm_gmr import WEIGHTS, HMMGMR
    from lbg_net.training.drive import DriveTrainingConfig, collect_drives, gmr_features
    from lbg_net.study.ch4 import preregistered_training
    from lbg_net.trials.drive import DriveSetup

    root = Path(__file__).resolve().parents[1]
    cfg = preregistered_training(DriveTrainingConfig(n_states=n_states))
    t0 = time.perf_counter()
    drives = collect_drives(DriveSetup.from_world_file(root / "configs" / "worlds" / "slalom.yaml"), cfg)
    print(f"\n== HMM-GMR set-point error on {len(drives.heldout)} held-out expert drives "
          f"({len(drives.demos)} demonstrations, {n_states} states, recorded in "
          f"{time.perf_counter() - t0:.0f} s) ==")
    sys.path.insert(0, str(root))
    from tests.models.test_hmm_gmr_batch import exact_filter  # the plain exact log-space filter

    print(f"{'floor':9s}{'features':9s}{'axis':6s}{'weights':8s}{'RMSE theta':>12s}{'RMSE theta_dot':>16s}"
          f"{'vs exact filter (novices)':>28s}")
    for floor in ("relative", "absolute"):
        for context in (False, True):
            for axis in ("steer", "pedal"):
                names, pd, vd = gmr_features(axis, context)
                X = [d.features(names) for d in drives.demos]
                hmm = GMMHMM(n_states, 1, topology="bakis", n_iter=cfg.n_iter, min_covar=cfg.min_covar,
                             covar_floor=floor, init_refine=cfg.init_refine, random_state=cfg.seed).fit(X)
                held = [d.features(names) for d in drives.heldout]
                for w in WEIGHTS:
                    g = HMMGMR(hmm, pd, vd, weights=w)
                    err = []
                    for F in held:  # the controls: θ̂_s (or θ̂_p) and its rate
                        theta_hat, theta_dot_hat = g.predict_sequence(F[:, pd], F[:, vd])
                        err.append(np.column_stack([theta_hat[:, 0], theta_dot_hat[:, 0]]) - F[:, [pd[0], vd[0]]])
                    err = np.concatenate(err)
                    rmse = np.sqrt(np.mean(err**2, axis=0))
                    # largest deviation from the exact filter on the pretest novices' drives,
                    # relative to Σ h_k |term_k| (first 500 samples of each)
                    worst = 0.0
                    for d in drives.pretest:
                        F = d.features(names)[:500]
                        got = g.predict_sequence(F[:, pd], F[:, vd])
                        _, pos, vel, scale_pos, scale_vel = exact_filter(g, F)
                        worst = max(worst, float(np.max(np.abs(got[0] - pos) / scale_pos)),
                                    float(np.max(np.abs(got[1] - vel) / scale_vel)))
                    print(f"{floor:9s}{'context' if context else 'thesis':9s}{axis:6s}{w:8s}"
                          f"{rmse[0]:12.4f}{rmse[1]:16.4f}{worst:28.1e}", flush=True)
    spread = np.concatenate([d.features(("steer", "steer_rate", "pedal", "pedal_rate")) for d in drives.heldout])
    print("held-out spread (sd): " + ", ".join(f"{n} {v:.3f}" for n, v in
                                            zip(("steer", "steer_rate", "pedal", "pedal_rate"), spread.std(axis=0))))


def bench_passes(rng, rounds: int = 7) -> None:
    """The training passes (forward + backward, scaled) compiled vs the NumPy reference,
    on ch.4's shapes (3 drives x 1600 frames, K = 9) and the Baum-Welch bench's."""
    from lbg_net.models import forward_backward as fb

    print("\n== training passes: forward + backward, numba vs numpy (median of rounds) ==")
    for n_seq, n_steps, k in ((3, 1600, 9), (30, 500, 25)):
        a = rng.random((k, k)) + 0.1
        a /= a.sum(axis=1, keepdims=True)
        pi = np.full(k, 1.0 / k)
        emis, _ = fb.scaled_emissions(rng.normal(0, 3, (n_seq, n_steps, k)))
        times = {}
        for backend in fb.FB_BACKENDS:
            fb.backward_scaled(a, emis, fb.forward_scaled(pi, a, emis, backend)[1], backend)   # warm-up
            runs = []
            for _ in range(rounds):
                t0 = time.perf_counter()
                fb.backward_scaled(a, emis, fb.forward_scaled(pi, a, emis, backend)[1], backend)
                runs.append(time.perf_counter() - t0)
            times[backend] = float(np.median(runs))
        print(f"{n_seq:3d} x {n_steps:5d} x K {k:2d}: numba {times['numba'] * 1e3:8.2f} ms, "
              f"numpy {times['numpy'] * 1e3:8.2f} ms, numpy / numba {times['numpy'] / times['numba']:6.1f} x")


def main() -> None:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument(
        "--only", nargs="*", choices=["similarity", "gmr", "baum-welch", "passes", "hcrf", "batched", "setpoints"]
    )
    parser.add_argument("--baseline", help="git revision whose hmm_gmr/streaming to time alongside (batched)")
    args = parser.parse_args()
    chosen = set(args.only or ["similarity", "gmr", "baum-welch", "passes", "hcrf", "batched"])
    rng = np.random.default_rng(0)
    if "similarity" in chosen:
        bench_similarity(rng)
    if "gmr" in chosen:
        bench_gmr(rng)
    if "baum-welch" in chosen:
        bench_baum_welch(rng)
    if "passes" in chosen:
        bench_passes(rng)
    if "hcrf" in chosen:
        bench_hcrf()
    if "batched" in chosen:
        bench_batched(rng, args.baseline)
    if "setpoints" in chosen:
        bench_setpoints()


if __name__ == "__main__":
    main()
