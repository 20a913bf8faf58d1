"""``lbg-net eval MODEL DATA...``: accuracy table, confusion matrix and per-class rates of a model file."""

from __future__ import annotations

import argparse
import sys


def register(subparsers) -> None:
    parser = subparsers.add_parser(
        "eval",
        help="evaluate a model file on labelled sequence files",
        description="Classifiers (hmm_classifier, hcrf): accuracy, per-class rates (eq. 11) and the confusion "
        "matrix. Single HMMs: log-likelihood per sequence and label; HMM-GMR: also reproduction RMSE.",
    )
    parser.add_argument("model", help="model file (.npz) written by lbg-net train")
    parser.add_argument(
        "data", nargs="+", help="CSV/NPZ sequence files (features are matched by name)"
    )
    parser.add_argument(
        "--window",
        type=int,
        default=None,
        help="classify every window of this many samples instead of whole sequences",
    )
    parser.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from lbg_net.errors import LbgError

    try:
        return _eval(args.model, args.data, args.window)
    except LbgError as exc:
        print(f"lbg-net eval: error: {exc}", file=sys.stderr)
        return 2


def _eval(model_path: str, data_paths: list[str], window: int | None) -> int:
    import numpy as np

    import lbg_net.record.data  # noqa: F401  (registers the .mcap loader)
    from lbg_net.models import data as data_io
    from lbg_net.models.crossval import evaluate
    from lbg_net.models.modelfile import load_model

    loaded = load_model(model_path)
    data = data_io.concat([data_io.load_sequences(p, loaded.feature_names) for p in data_paths])
    seqs, labels = data.sequences, data.labels
    if window is not None:
        from lbg_net.commands.train import _windows

        seqs, labels = _windows(seqs, labels, window, 1)
    print(f"{loaded.kind} from {model_path}: {len(seqs)} {'windows' if window else 'sequences'}")
    if loaded.kind in ("hmm_classifier", "hcrf"):
        report = evaluate(
            labels,
            loaded.model.predict(seqs),
            labels=sorted(set(labels) | set(map(str, loaded.model.classes_))),
        )
        print(report.format())
        return 0
    hmm = loaded.model.model if loaded.kind == "hmm_gmr" else loaded.model
    per_seq = hmm.score_sequences(seqs)
    per_sample = per_seq / np.array([len(s) for s in seqs])
    print(
        f"log-likelihood per sample: mean {per_sample.mean():.4g}, min {per_sample.min():.4g}, max {per_sample.max():.4g}"
    )
    for label in sorted(set(labels)):
        mask = np.array(labels) == label
        print(
            f"  {label or '(no label)'}: {mask.sum()} sequences, mean {per_sample[mask].mean():.4g} per sample"
        )
    if loaded.kind == "hmm_gmr":
        gmr = loaded.model
        errs_pos, errs_vel = [], []
        for s in seqs:
            th, thd = gmr.predict_sequence(s[:, gmr.theta_dims], s[:, gmr.theta_dot_dims])
            errs_pos.append(th - s[:, gmr.theta_dims])
            errs_vel.append(thd - s[:, gmr.theta_dot_dims])
        rmse = lambda e: np.sqrt(np.mean(np.concatenate(e) ** 2, axis=0))
        names = loaded.feature_names
        for dims, err in ((gmr.theta_dims, errs_pos), (gmr.theta_dot_dims, errs_vel)):
            for name, value in zip((names[i] for i in dims), rmse(err)):
                print(f"  HMM-GMR reproduction RMSE {name}: {value:.4g}")
    return 0
