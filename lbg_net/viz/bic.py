"""BIC curves (number of states chosen by BIC, thesis ch. 4.3.1): the summary recorded in
a model file's ``training`` metadata, a text table, and a PNG of the selecting BIC, the
naive BIC and the held-out log-likelihood against K.

A result is what :func:`lbg_net.models.bic.select_n_states` returns (a ``BICResult``:
rows of K, log L, free parameters, BIC, naive BIC, held-out log-likelihood per frame,
EM iterations, converged, error).
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from pathlib import Path


def _num(v: float) -> float | None:
    return None if not math.isfinite(v) else float(v)


def bic_summary(result) -> dict:
    """JSON-able columns of a BIC result and the chosen K (non-finite values as null)."""
    t = result.table
    return {"n_states": [int(r.n_states) for r in t], "log_likelihood": [_num(r.log_likelihood) for r in t],
            "free_parameters": [int(r.free_parameters) for r in t], "bic": [_num(r.bic) for r in t],
            "bic_naive": [_num(r.bic_naive) for r in t], "heldout_ll_per_frame": [_num(r.heldout_ll) for r in t],
            "n_iter": [int(r.n_iter) for r in t], "converged": [bool(r.converged) for r in t],
            "skipped": [r.error for r in t], "heldout_by": result.heldout_by, "effective": result.effective, "n_samples": int(result.n_samples),
            "n_effective": float(result.n_effective), "tau": [float(x) for x in result.tau],
            "chosen": int(result.chosen), "reason": result.reason()}


def format_bic(name: str, result) -> str:
    """Plain-text BIC table of one model, the choice marked, skipped K with their reason."""
    crit = f"effective BIC ({result.effective} of the features' tau)" if result.effective else "BIC"
    lines = [f"{name}: {crit} over K = {', '.join(str(r.n_states) for r in result.table)}; "
             f"N = {result.n_samples} frames, N_eff = {result.n_effective:.1f}; held-out: leave one "
             f"{result.heldout_by} out",
             f"{'K':>5} {'log L':>12} {'params':>7} {'BIC':>12} {'naive BIC':>12} {'held-out':>9} {'iter':>5} conv"]
    for r in result.table:
        if not r.ok:
            lines.append(f"{r.n_states:>5}  skipped: {r.error}")
            continue
        mark = "  <- chosen" if r.n_states == result.chosen else ""
        lines.append(f"{r.n_states:>5} {r.log_likelihood:>12.1f} {r.free_parameters:>7d} {r.bic:>12.1f} "
                     f"{r.bic_naive:>12.1f} {r.heldout_ll:>9.3f} {r.n_iter:>5d} {'yes' if r.converged else 'NO'}{mark}")
    lines.append(f"  {result.reason()}")
    return "\n".join(lines)


def plot_bic(results: Mapping[str, object], path: str | Path, title: str = "") -> Path:
    """The selecting BIC, the naive BIC and the held-out log-likelihood per frame against K,
    one line per model, the choice starred (Agg canvas, no pyplot)."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=(12, 4), dpi=100)
    FigureCanvasAgg(fig)
    axes = [fig.add_subplot(1, 3, i) for i in (1, 2, 3)]
    columns = (("bic", "selecting BIC (effective N)"), ("bic_naive", "naive BIC (N = frames)"),
               ("heldout_ll", "held-out log L per frame (leave one "
                              f"{next(iter(results.values())).heldout_by if results else 'demonstration'} out)"))
    for name, result in results.items():
        rows = [r for r in result.table if r.ok]
        chosen = next(r for r in rows if r.n_states == result.chosen)
        color = None
        for ax, (col, _label) in zip(axes, columns):
            ks = [r.n_states for r in rows if math.isfinite(getattr(r, col))]
            if not ks:
                continue
            ys = [getattr(r, col) for r in rows if math.isfinite(getattr(r, col))]
            (line,) = ax.plot(ks, ys, marker="o", label=name, color=color)
            color = line.get_color()
            if math.isfinite(getattr(chosen, col)):
                ax.plot([chosen.n_states], [getattr(chosen, col)], marker="*", markersize=14, color=color)
    for ax, (_col, label) in zip(axes, columns):
        ax.set_xlabel("number of states K")
        ax.set_title(label, fontsize=9)
    axes[0].legend(fontsize=8)
    if title:
        fig.suptitle(title, fontsize=9)
    fig.tight_layout()
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, format="png", metadata={"Software": None})
    return path
