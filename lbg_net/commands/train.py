"""``lbg-net train CONFIG``: fit a skill model from labelled sequence files and write a model file."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path


def register(subparsers) -> None:
    parser = subparsers.add_parser(
        "train",
        help="train a skill model (HMM, HMM classifier, HMM-GMR, HCRF) from a YAML config",
        description="Train a skill model; see docs/models.md for the YAML keys and data formats.",
    )
    parser.add_argument(
        "config", help="training YAML (model kind, features, states or BIC range, data, output)"
    )
    parser.add_argument("-q", "--quiet", action="store_true", help="no per-iteration progress")
    parser.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from lbg_net.errors import LbgError

    try:
        return _train(args.config, quiet=args.quiet)
    except LbgError as exc:
        print(f"lbg-net train: error: {exc}", file=sys.stderr)
        return 2


def _train(config_path: str, quiet: bool) -> int:
    import time

    import lbg_net.record.data  # noqa: F401  (registers the .mcap loader)
    from lbg_net.models import data as data_io
    from lbg_net.models.modelfile import save_model
    from lbg_net.models.train_config import load_train_config
    from lbg_net.viz.bic import bic_summary, plot_bic

    cfg = load_train_config(config_path)
    data = data_io.concat([data_io.load_sequences(p, cfg.features) for p in cfg.data])
    if cfg.label is not None:
        keep = [i for i, lab in enumerate(data.labels) if lab == cfg.label]
        if not keep:
            from lbg_net.errors import ConfigError

            raise ConfigError(
                f"no sequences labelled {cfg.label!r} in the data", file=str(cfg.path), key="label"
            )
        data = data_io.SequenceSet(
            [data.sequences[i] for i in keep],
            [cfg.label] * len(keep),
            data.feature_names,
            data.units,
            [data.ids[i] for i in keep],
            data.source,
        )
    units = list(cfg.units) if cfg.units is not None else data.units
    print(
        f"{cfg.model}: {len(data)} sequences, {sum(map(len, data.sequences))} samples, features {', '.join(cfg.features)}"
    )
    started = time.perf_counter()
    bic_tables: dict[str, list] = {}
    model = _fit(cfg, data, quiet, bic_tables)
    summary = data.summary() | {
        "config": str(cfg.path),
        "fit_seconds": round(time.perf_counter() - started, 3),
    }
    if bic_tables:
        summary["bic"] = {name: bic_summary(table) for name, table in bic_tables.items()}
    save_model(cfg.output, model, list(cfg.features), units, training=summary)
    print(f"wrote {cfg.output} ({summary['fit_seconds']} s)")
    if bic_tables:
        png = plot_bic(bic_tables,
                       Path(cfg.output).with_suffix(".bic.png"))
        print(f"wrote {png} (BIC and held-out log-likelihood curves)")
    return 0


def _progress(prefix: str, quiet: bool):
    if quiet:
        return None

    def report(iteration: int, log_likelihood: float) -> None:
        print(f"  {prefix}iter {iteration:4d}  log L = {log_likelihood:.6g}", flush=True)

    return report


def _hmm_template(cfg, callback):
    from lbg_net.models.hmm import GMMHMM

    h = cfg.hmm
    n_mix = 1 if cfg.model == "hmm_gmr" else h.n_mix
    return GMMHMM(
        h.n_states,
        n_mix,
        topology=h.topology,
        max_jump=h.max_jump,
        n_iter=h.n_iter,
        tol=h.tol,
        min_covar=h.min_covar,
        covar_floor=h.covar_floor,
        random_state=h.random_state,
        callback=callback,
    )


def _fit_hmm(cfg, sequences, quiet, bic_tables, prefix=""):
    from lbg_net.errors import ConfigError
    from lbg_net.models.bic import BICEdgeError, select_n_states
    from lbg_net.viz.bic import format_bic

    template = _hmm_template(cfg, _progress(prefix, quiet))
    if cfg.hmm.bic_range is None:
        return template.fit(sequences)
    lo, hi = cfg.hmm.bic_range
    h = cfg.hmm

    def candidate(k, bic):
        print(f"  {prefix}K = {k:3d}  BIC = {bic:.6g}", flush=True)

    name = prefix.strip("[] ") or "model"
    try:
        result = select_n_states(
            sequences, n_states=range(lo, hi + 1), template=template, on_candidate=candidate, name=name,
            effective=None if h.bic_effective == "none" else h.bic_effective, max_states=h.bic_max_states,
            heldout=h.bic_heldout,
        )
    except BICEdgeError as exc:
        raise ConfigError(str(exc), file=str(cfg.path), key="hmm.n_states.bic") from None
    print(format_bic(name, result))
    print(f"  {prefix}BIC chose K = {result.best.n_components}")
    bic_tables[name] = result
    return result.best


def _fit(cfg, data, quiet, bic_tables):
    if cfg.model == "gmmhmm":
        return _fit_hmm(cfg, data.sequences, quiet, bic_tables)
    if cfg.model == "hmm_gmr":
        from lbg_net.models.hmm_gmr import HMMGMR

        hmm = _fit_hmm(cfg, data.sequences, quiet, bic_tables)
        index = list(cfg.features).index
        return HMMGMR(
            hmm,
            [index(n) for n in cfg.gmr.theta],
            [index(n) for n in cfg.gmr.theta_dot],
            weights=cfg.gmr.weights,
        )
    if cfg.model == "hmm_classifier":
        import numpy as np

        from lbg_net.models.classify import HMMClassifier

        labels = np.array(data.labels)
        clf = HMMClassifier(_hmm_template(cfg, None))
        clf.classes_, clf.models_, clf.bic_tables_ = np.unique(labels), [], {}
        for label in clf.classes_:
            seqs = [s for s, lab in zip(data.sequences, labels) if lab == label]
            print(f" class {label!r}: {len(seqs)} sequences")
            clf.models_.append(_fit_hmm(cfg, seqs, quiet, bic_tables, prefix=f"[{label}] "))
        return clf
    from lbg_net.models.hcrf import HCRF

    h = cfg.hcrf
    seqs, labels = data.sequences, data.labels
    if h.window is not None:
        seqs, labels = _windows(seqs, labels, h.window, h.window_step)
        print(f" {len(seqs)} windows of {h.window} samples")
    model = HCRF(
        n_hidden=h.n_hidden,
        sigma2=h.sigma2,
        max_iter=h.max_iter,
        tol=h.tol,
        random_state=h.random_state,
        callback=_progress("", quiet),
    )
    return model.fit(seqs, labels)


def _windows(sequences, labels, length, step):
    out, out_labels = [], []
    for seq, lab in zip(sequences, labels):
        for start in range(0, len(seq) - length + 1, step):
            out.append(seq[start : start + length])
            out_labels.append(lab)
    return out, out_labels
