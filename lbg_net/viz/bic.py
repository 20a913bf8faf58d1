"""BIC curves (number of states chosen by BIC, thesis ch. 4.3.1): the summary recorded in
a model file's ``training`` metadata and a PNG of BIC against K.

A table is what :func:`lbg_net.models.bic.select_n_states` returns: rows of
(n_states, log-likelihood, free parameters, BIC).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path

BicTable = Sequence[tuple[int, float, int, float]]


def bic_summary(table: BicTable) -> dict:
    """JSON-able columns of a BIC table and the chosen K (lowest BIC)."""
    return {"n_states": [int(r[0]) for r in table], "log_likelihood": [float(r[1]) for r in table],
            "free_parameters": [int(r[2]) for r in table], "bic": [float(r[3]) for r in table],
            "chosen": int(min(table, key=lambda r: r[3])[0])}


def format_bic(name: str, table: BicTable) -> str:
    """Plain-text BIC table of one model, the choice marked."""
    chosen = min(table, key=lambda r: r[3])[0]
    lines = [f"{name}: BIC over K = {', '.join(str(r[0]) for r in table)}",
             f"{'K':>5} {'log L':>12} {'params':>7} {'BIC':>12}"]
    lines += [f"{k:>5} {ll:>12.1f} {p:>7d} {b:>12.1f}{'  <- chosen' if k == chosen else ''}" for k, ll, p, b in table]
    return "\n".join(lines)


def plot_bic(tables: Mapping[str, BicTable], path: str | Path, title: str = "") -> Path:
    """BIC against the number of states, one line per model, the choice starred (Agg canvas, no pyplot)."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=(6, 4), dpi=100)
    FigureCanvasAgg(fig)
    ax = fig.add_subplot(1, 1, 1)
    for name, table in tables.items():
        ks, bics = [r[0] for r in table], [r[3] for r in table]
        best = min(table, key=lambda r: r[3])
        (line,) = ax.plot(ks, bics, marker="o", label=name)
        ax.plot([best[0]], [best[3]], marker="*", markersize=14, color=line.get_color())
    ax.set_xlabel("number of states K")
    ax.set_ylabel("BIC = -2 log L + p log N")
    if title:
        ax.set_title(title, fontsize=9)
    ax.legend(fontsize=8)
    fig.tight_layout()
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, format="png", metadata={"Software": None})
    return path
