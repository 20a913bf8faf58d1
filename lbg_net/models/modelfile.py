"""Model files: npz-compatible zip of ``.npy`` arrays plus ``metadata.json``. No pickle.

Layout (``np.load(path)`` reads the arrays; any zip tool shows the JSON)::

    metadata.json          {"format": "lbg_net.model", "format_version": 1,
                            "kind": "gmmhmm" | "hmm_classifier" | "hcrf" | "hmm_gmr" | "seds",
                            "feature_names": [...], "units": [...],
                            "hyperparameters": {...}, "training": {...}, "extra": {...}}
    <name>.npy             learned arrays, e.g. transmat_.npy; a classifier's
                           per-class models under models/<i>/<name>.npy

Loading validates everything a consumer relies on — shapes, finiteness,
stochastic rows, positive-definite covariances, Bakis structural zeros, and
feature names against ``expected_features`` — and raises
:class:`~lbg_net.errors.ModelFileError` as ``"<file>: <field>: <reason>"``.
"""

from __future__ import annotations

import datetime as _dt
import io
import json
import os
import zipfile
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from lbg_net.errors import ModelFileError
from lbg_net.models.classify import HMMClassifier
from lbg_net.models.hcrf import HCRF
from lbg_net.models.hmm import COVAR_FLOORS, GMMHMM
from lbg_net.models.hmm_gmr import HMMGMR
from lbg_net.models.seds import SEDS
from lbg_net.models.topology import TOPOLOGIES, transition_mask

FORMAT = "lbg_net.model"
FORMAT_VERSION = 1
METADATA = "metadata.json"
_STOCHASTIC_TOL = 1e-6


@dataclass
class ModelFile:
    """A loaded model and what its file says about it."""

    model: object
    kind: str
    feature_names: list[str]
    units: list[str]
    hyperparameters: dict = field(default_factory=dict)
    training: dict = field(default_factory=dict)
    extra: dict = field(default_factory=dict)
    path: str = ""


# ------------------------------------------------------------------ reading
class _Reader:
    """Array access with validation; every failure names the file and the field."""

    def __init__(self, path: str, zf: zipfile.ZipFile, prefix: str = ""):
        self.path, self.zf, self.prefix = path, zf, prefix

    def error(self, name: str, reason: str) -> ModelFileError:
        return ModelFileError(f"{self.path}: {self.prefix}{name}: {reason}")

    def sub(self, prefix: str) -> _Reader:
        return _Reader(self.path, self.zf, self.prefix + prefix)

    def array(self, name: str, ndim: int, *, dtype_kind: str = "f") -> np.ndarray:
        member = f"{self.prefix}{name}.npy"
        try:
            with self.zf.open(member) as fh:
                arr = np.lib.format.read_array(io.BytesIO(fh.read()), allow_pickle=False)
        except KeyError:
            raise self.error(name, "missing from the file") from None
        except (ValueError, OSError, zipfile.BadZipFile, EOFError) as exc:
            raise self.error(name, f"unreadable array ({exc})") from None
        if arr.ndim != ndim:
            raise self.error(name, f"expected {ndim} dimensions, got shape {arr.shape}")
        if dtype_kind == "f":
            if arr.dtype.kind not in "fi":
                raise self.error(name, f"expected a float array, got dtype {arr.dtype}")
            arr = arr.astype(float)
            if not np.all(np.isfinite(arr)):
                raise self.error(name, "contains NaN or infinite values")
        elif arr.dtype.kind != dtype_kind:
            raise self.error(name, f"expected dtype kind {dtype_kind!r}, got {arr.dtype}")
        return arr

    def has(self, name: str) -> bool:
        return f"{self.prefix}{name}.npy" in self.zf.namelist()

    def shape(self, name: str, arr: np.ndarray, shape: tuple[int, ...]) -> None:
        if arr.shape != shape:
            raise self.error(name, f"expected shape {shape}, got {arr.shape}")

    def stochastic(self, name: str, arr: np.ndarray) -> None:
        """Non-negative, summing to one along the last axis."""
        if np.any(arr < 0):
            raise self.error(name, "has negative probabilities")
        sums = arr.sum(axis=-1)
        bad = np.abs(sums - 1.0) > _STOCHASTIC_TOL
        if np.any(bad):
            where = np.argwhere(np.atleast_1d(bad))[0].tolist()
            raise self.error(
                name, f"row {where} sums to {np.atleast_1d(sums)[tuple(where)]:.6g}, not 1"
            )

    def positive_definite(self, name: str, covs: np.ndarray) -> None:
        """covs (..., D, D): symmetric positive definite."""
        if not np.allclose(covs, np.swapaxes(covs, -1, -2), rtol=1e-8, atol=1e-12):
            raise self.error(name, "covariance matrices are not symmetric")
        flat = covs.reshape(-1, *covs.shape[-2:])
        for i, cov in enumerate(flat):
            try:
                np.linalg.cholesky(cov)
            except np.linalg.LinAlgError:
                index = np.unravel_index(i, covs.shape[:-2])
                raise self.error(
                    name, f"covariance {list(map(int, index))} is not positive definite"
                ) from None


def _meta_error(path: str, key: str, reason: str) -> ModelFileError:
    return ModelFileError(f"{path}: {METADATA}: {key}: {reason}")


# ---------------------------------------------------------------- GMMHMM codec
def _encode_gmmhmm(model: GMMHMM) -> tuple[dict, dict, dict]:
    arrays = {name: np.asarray(getattr(model, name), dtype=float) for name in _GMMHMM_ARRAYS}
    for name in _GMMHMM_OPTIONAL:  # absent for models whose parameters were set, not fitted
        value = getattr(model, name, None)
        if value is not None:
            arrays[name] = np.asarray(value, dtype=float)
    return arrays, model.get_params(), {}


_GMMHMM_ARRAYS = ("startprob_", "transmat_", "weights_", "means_", "covars_")
# covar_floor_: the per-feature covariance floor the fit used (feature units²)
_GMMHMM_OPTIONAL = ("occupancy_", "covar_floor_")


def _upgrade_hyperparameters(hyper: dict) -> dict:
    """Hyperparameters of a file written before covariance floors became relative
    (no ``covar_floor`` key): its ``min_covar`` was an absolute floor, so it reads as
    ``covar_floor="absolute"`` and refitting reproduces the old behaviour."""
    if "covar_floor" in hyper:
        return hyper
    return {**hyper, "covar_floor": "absolute"}


def _decode_gmmhmm(reader: _Reader, hyper: dict, n_features: int, extra: dict) -> GMMHMM:
    start = reader.array("startprob_", 1)
    K = start.shape[0]
    trans = reader.array("transmat_", 2)
    reader.shape("transmat_", trans, (K, K))
    weights = reader.array("weights_", 2)
    if weights.shape[0] != K:
        reader.shape("weights_", weights, (K, weights.shape[1]))
    M = weights.shape[1]
    means = reader.array("means_", 3)
    reader.shape("means_", means, (K, M, n_features))
    covars = reader.array("covars_", 4)
    reader.shape("covars_", covars, (K, M, n_features, n_features))
    for name, arr in (("startprob_", start), ("transmat_", trans), ("weights_", weights)):
        reader.stochastic(name, arr)
    reader.positive_definite("covars_", covars)
    legacy_floor = "covar_floor" not in hyper
    hyper = _upgrade_hyperparameters(hyper)
    if hyper["covar_floor"] not in COVAR_FLOORS:
        raise reader.error(
            "hyperparameters.covar_floor", f"must be one of {COVAR_FLOORS}, got {hyper['covar_floor']!r}"
        )
    topology = hyper.get("topology", "ergodic")
    if topology not in TOPOLOGIES:
        raise reader.error(
            "hyperparameters.topology", f"must be one of {TOPOLOGIES}, got {topology!r}"
        )
    for key, value in (("n_components", K), ("n_mix", M)):
        if key in hyper and hyper[key] != value:
            raise reader.error(
                f"hyperparameters.{key}", f"says {hyper[key]} but the arrays have {value}"
            )
    try:
        model = GMMHMM(**{k: v for k, v in hyper.items() if k in GMMHMM().get_params()})
    except TypeError as exc:
        raise reader.error("hyperparameters", str(exc)) from None
    mask = transition_mask(K, topology, int(hyper.get("max_jump", 1)))
    if np.any(trans[~mask] != 0):
        raise reader.error(
            "transmat_",
            f"non-zero entries outside the {topology} structure (max_jump={model.max_jump})",
        )
    model.startprob_, model.transmat_, model.weights_, model.means_, model.covars_ = (
        start,
        trans,
        weights,
        means,
        covars,
    )
    if reader.has("occupancy_"):
        occ = reader.array("occupancy_", 1)
        reader.shape("occupancy_", occ, (K,))
        reader.stochastic("occupancy_", occ)
        model.occupancy_ = occ
    if reader.has("covar_floor_"):
        floor = reader.array("covar_floor_", 1)
        reader.shape("covar_floor_", floor, (n_features,))
        if not np.all(floor > 0):
            raise reader.error("covar_floor_", "must be positive")
        model.covar_floor_ = floor
    elif legacy_floor and isinstance(hyper.get("min_covar"), (int, float)):
        model.covar_floor_ = np.full(n_features, float(hyper["min_covar"]))  # what that fit used
    return model


# --------------------------------------------------------------- HMM-GMR codec
def _encode_hmm_gmr(model: HMMGMR) -> tuple[dict, dict, dict]:
    arrays, hyper, _ = _encode_gmmhmm(model.model)
    extra = {
        "theta_dims": model.theta_dims,
        "theta_dot_dims": model.theta_dot_dims,
        "weights": model.weights,
        "start_prior": model.start_prior,
    }
    return arrays, hyper, extra


def _decode_hmm_gmr(reader: _Reader, hyper: dict, n_features: int, extra: dict) -> HMMGMR:
    hmm = _decode_gmmhmm(reader, hyper, n_features, {})
    try:
        return HMMGMR(
            hmm,
            extra["theta_dims"],
            extra["theta_dot_dims"],
            extra.get("weights", "joint"),
            extra.get("start_prior", "occupancy"),
        )
    except KeyError as exc:
        raise reader.error(f"extra.{exc.args[0]}", "missing") from None
    except (TypeError, ValueError, IndexError) as exc:
        raise reader.error("extra", str(exc)) from None


# ------------------------------------------------------------------ HCRF codec
_HCRF_ARRAYS = (
    "obs_weights_",
    "label_weights_",
    "trans_weights_",
    "feature_mean_",
    "feature_scale_",
)


def _encode_hcrf(model: HCRF) -> tuple[dict, dict, dict]:
    arrays = {name: np.asarray(getattr(model, name), dtype=float) for name in _HCRF_ARRAYS}
    return arrays, model.get_params(), {"classes": [str(c) for c in model.classes_]}


def _decode_hcrf(reader: _Reader, hyper: dict, n_features: int, extra: dict) -> HCRF:
    classes = extra.get("classes")
    if (
        not isinstance(classes, list)
        or len(classes) < 2
        or len(set(map(str, classes))) != len(classes)
    ):
        raise reader.error("extra.classes", "must list at least two distinct class labels")
    obs = reader.array("obs_weights_", 2)
    H, Y = obs.shape[0], len(classes)
    reader.shape("obs_weights_", obs, (H, 2 * n_features))
    lam = reader.array("label_weights_", 2)
    reader.shape("label_weights_", lam, (Y, H))
    tau = reader.array("trans_weights_", 3)
    reader.shape("trans_weights_", tau, (Y, H, H))
    mean = reader.array("feature_mean_", 1)
    reader.shape("feature_mean_", mean, (n_features,))
    scale = reader.array("feature_scale_", 1)
    reader.shape("feature_scale_", scale, (n_features,))
    if np.any(scale <= 0):
        raise reader.error("feature_scale_", "must be positive")
    if hyper.get("n_hidden", H) != H:
        raise reader.error(
            "hyperparameters.n_hidden", f"says {hyper['n_hidden']} but the arrays have {H}"
        )
    try:
        model = HCRF(**{k: v for k, v in hyper.items() if k in HCRF().get_params()})
    except TypeError as exc:
        raise reader.error("hyperparameters", str(exc)) from None
    model.classes_ = np.array([str(c) for c in classes])
    model.obs_weights_, model.label_weights_, model.trans_weights_ = obs, lam, tau
    model.feature_mean_, model.feature_scale_ = mean, scale
    return model


# -------------------------------------------------------- HMM classifier codec
def _encode_hmm_classifier(model: HMMClassifier) -> tuple[dict, dict, dict]:
    arrays, per_class = {}, []
    for i, hmm in enumerate(model.models_):
        sub, hyper, _ = _encode_gmmhmm(hmm)
        arrays.update({f"models/{i}/{name}": arr for name, arr in sub.items()})
        per_class.append(hyper)
    extra = {"classes": [str(c) for c in model.classes_], "per_class_hyperparameters": per_class}
    return arrays, model.get_params(), extra


def _decode_hmm_classifier(
    reader: _Reader, hyper: dict, n_features: int, extra: dict
) -> HMMClassifier:
    classes = extra.get("classes")
    per_class = extra.get("per_class_hyperparameters")
    if (
        not isinstance(classes, list)
        or len(classes) < 2
        or len(set(map(str, classes))) != len(classes)
    ):
        raise reader.error("extra.classes", "must list at least two distinct class labels")
    if not isinstance(per_class, list) or len(per_class) != len(classes):
        raise reader.error(
            "extra.per_class_hyperparameters", f"must be a list of {len(classes)} objects"
        )
    template = _upgrade_hyperparameters(hyper.get("template", {}))
    try:
        clf = HMMClassifier(
            GMMHMM(**{k: v for k, v in template.items() if k in GMMHMM().get_params()}),
            hyper.get("n_states_range"),
        )
    except TypeError as exc:
        raise reader.error("hyperparameters.template", str(exc)) from None
    clf.classes_ = np.array([str(c) for c in classes])
    clf.models_ = [
        _decode_gmmhmm(reader.sub(f"models/{i}/"), h, n_features, {})
        for i, h in enumerate(per_class)
    ]
    return clf


# ------------------------------------------------------------------ SEDS codec
# Features: the d positions then the d velocities (the joint GMM's order).
_SEDS_ARRAYS = ("attractor_", "priors_", "means_", "covariances_")


def _encode_seds(model: SEDS) -> tuple[dict, dict, dict]:
    arrays = {name: np.asarray(getattr(model, name), dtype=float) for name in _SEDS_ARRAYS}
    return arrays, model.get_params(), {}


def _decode_seds(reader: _Reader, hyper: dict, n_features: int, extra: dict) -> SEDS:
    if n_features % 2:
        raise reader.error(
            "feature_names", f"SEDS needs d positions then d velocities, got {n_features}"
        )
    d = n_features // 2
    attractor = reader.array("attractor_", 1)
    reader.shape("attractor_", attractor, (d,))
    priors = reader.array("priors_", 1)
    K = priors.shape[0]
    reader.stochastic("priors_", priors)
    means = reader.array("means_", 2)
    reader.shape("means_", means, (K, 2 * d))
    covs = reader.array("covariances_", 3)
    reader.shape("covariances_", covs, (K, 2 * d, 2 * d))
    reader.positive_definite("covariances_", covs)
    try:
        model = SEDS(**{k: v for k, v in hyper.items() if k in SEDS().get_params()})
        model._set_learned(attractor, priors, means, covs)  # the stability constraints
    except (TypeError, ValueError) as exc:
        raise reader.error("covariances_", str(exc)) from None
    return model


@dataclass(frozen=True)
class _Codec:
    cls: type
    encode: Callable
    decode: Callable


def _codecs() -> dict[str, _Codec]:
    return {
        "gmmhmm": _Codec(GMMHMM, _encode_gmmhmm, _decode_gmmhmm),
        "hmm_gmr": _Codec(HMMGMR, _encode_hmm_gmr, _decode_hmm_gmr),
        "hcrf": _Codec(HCRF, _encode_hcrf, _decode_hcrf),
        "hmm_classifier": _Codec(HMMClassifier, _encode_hmm_classifier, _decode_hmm_classifier),
        "seds": _Codec(SEDS, _encode_seds, _decode_seds),
    }


def _kind_of(model) -> str:
    for kind, codec in _codecs().items():
        if type(model) is codec.cls:
            return kind
    raise TypeError(f"no model file format for {type(model).__name__}")


# ---------------------------------------------------------------- public API
def save_model(
    path: str | os.PathLike,
    model,
    feature_names: Sequence[str],
    units: Sequence[str] | None = None,
    training: dict | None = None,
) -> Path:
    """Write ``model`` to ``path`` (atomically). ``training``: JSON-able data summary."""
    path = Path(path)
    kind = _kind_of(model)
    feature_names = [str(f) for f in feature_names]
    units = [str(u) for u in units] if units is not None else [""] * len(feature_names)
    if len(units) != len(feature_names):
        raise ValueError(f"{len(units)} units for {len(feature_names)} features")
    arrays, hyper, extra = _codecs()[kind].encode(model)
    metadata = {
        "format": FORMAT,
        "format_version": FORMAT_VERSION,
        "kind": kind,
        "feature_names": feature_names,
        "units": units,
        "hyperparameters": hyper,
        "training": training or {},
        "extra": extra,
        "created": _dt.datetime.now(_dt.UTC).isoformat(timespec="seconds"),
    }
    tmp = path.with_name(path.name + ".tmp")
    with zipfile.ZipFile(tmp, "w", compression=zipfile.ZIP_DEFLATED) as zf:
        zf.writestr(METADATA, json.dumps(metadata, indent=2, allow_nan=False))
        for name, arr in arrays.items():
            buf = io.BytesIO()
            np.lib.format.write_array(buf, np.ascontiguousarray(arr), allow_pickle=False)
            zf.writestr(f"{name}.npy", buf.getvalue())
    os.replace(tmp, path)
    return path


def load_model(
    path: str | os.PathLike, expected_features: Sequence[str] | None = None
) -> ModelFile:
    """Read and validate a model file; ``expected_features`` must equal its feature names (in order)."""
    spath = str(path)
    try:
        zf = zipfile.ZipFile(path)
    except FileNotFoundError:
        raise ModelFileError(f"{spath}: file not found") from None
    except (zipfile.BadZipFile, OSError) as exc:
        raise ModelFileError(
            f"{spath}: not a model file (not a readable zip/npz archive: {exc})"
        ) from None
    with zf:
        meta = _read_metadata(spath, zf)
        names, units = meta["feature_names"], meta["units"]
        if expected_features is not None and list(expected_features) != names:
            raise _meta_error(
                spath,
                "feature_names",
                f"model expects {names}, consumer provides {list(expected_features)}",
            )
        codec = _codecs()[meta["kind"]]
        model = codec.decode(
            _Reader(spath, zf), meta["hyperparameters"], len(names), meta.get("extra", {})
        )
    return ModelFile(
        model,
        meta["kind"],
        names,
        units,
        meta["hyperparameters"],
        meta["training"],
        meta["extra"],
        spath,
    )


def _read_metadata(path: str, zf: zipfile.ZipFile) -> dict:
    try:
        raw = zf.read(METADATA)
    except KeyError:
        raise ModelFileError(f"{path}: {METADATA}: missing from the file") from None
    except (zipfile.BadZipFile, OSError, EOFError) as exc:
        raise ModelFileError(f"{path}: {METADATA}: unreadable ({exc})") from None
    try:
        meta = json.loads(raw.decode("utf-8"))
    except (UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise ModelFileError(f"{path}: {METADATA}: invalid JSON ({exc})") from None
    if not isinstance(meta, dict):
        raise ModelFileError(f"{path}: {METADATA}: must be a JSON object")
    if meta.get("format") != FORMAT:
        raise _meta_error(path, "format", f"expected {FORMAT!r}, got {meta.get('format')!r}")
    if meta.get("format_version") != FORMAT_VERSION:
        raise _meta_error(
            path,
            "format_version",
            f"unsupported {meta.get('format_version')!r} (this build reads {FORMAT_VERSION})",
        )
    kinds = sorted(_codecs())
    if meta.get("kind") not in kinds:
        raise _meta_error(path, "kind", f"unknown {meta.get('kind')!r} (known: {', '.join(kinds)})")
    names = meta.get("feature_names")
    if not isinstance(names, list) or not names or not all(isinstance(n, str) for n in names):
        raise _meta_error(path, "feature_names", "must be a non-empty list of strings")
    units = meta.setdefault("units", [""] * len(names))
    if not isinstance(units, list) or len(units) != len(names):
        raise _meta_error(path, "units", f"must be a list of {len(names)} strings")
    for key in ("hyperparameters", "training", "extra"):
        if not isinstance(meta.setdefault(key, {}), dict):
            raise _meta_error(path, key, "must be a JSON object")
    return meta
