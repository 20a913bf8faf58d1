"""``lbg-net train`` configuration: YAML -> typed, validated dataclasses.

Example (paths are relative to the YAML file)::

    model: hmm_classifier        # gmmhmm | hmm_gmr | hmm_classifier | hcrf
    features: [x, y, z, vx, vy, vz, ax, ay, az]
    units: [m, m, m, m/s, m/s, m/s, m/s^2, m/s^2, m/s^2]   # optional
    data: [gestures_train.csv]
    output: gestures_hmm.npz
    label: null                  # gmmhmm / hmm_gmr: train only on this label
    hmm:
      n_states: 5                # or  n_states: {bic: [3, 10]}: K by BIC (lbg_net.models.bic),
      bic_effective: max         #   N_eff = frames / τ_int (mean or max over features; none: N = frames)
      bic_max_states: null       #   the grid extends upward while its minimum is at the top (cap; null: 4 x max)
      bic_heldout: true          #   leave-one-sequence-out log-likelihood per frame beside BIC
      n_mix: 1
      topology: bakis            # or ergodic
      max_jump: 1
      n_iter: 100
      tol: 0.01
      min_covar: 1.0e-3          # covariance floor: this fraction of each feature's variance
      random_state: 0
    hcrf:
      n_hidden: 15
      sigma2: 10.0
      max_iter: 300
      random_state: 0
      window: null               # train on windows of this many samples ...
      window_step: 1             # ... cut every window_step samples
    gmr:                         # hmm_gmr only
      theta: [theta_s]
      theta_dot: [theta_s_dot]
      weights: thesis            # eq. 20 as printed (forward variable on N(θ)); or joint, input
"""

from __future__ import annotations

from dataclasses import dataclass, field, fields
from pathlib import Path

from lbg_net.errors import ConfigError
from lbg_net.models.hmm_gmr import WEIGHTS

MODEL_KINDS = ("gmmhmm", "hmm_gmr", "hmm_classifier", "hcrf")


@dataclass(frozen=True)
class HMMSettings:
    n_states: int = 5
    bic_range: tuple[int, int] | None = None
    n_mix: int = 1
    topology: str = "bakis"
    max_jump: int = 1
    n_iter: int = 100
    tol: float = 1e-2
    min_covar: float = 1e-3
    covar_floor: str = "relative"   # min_covar a fraction of each feature's variance; "absolute": feature units²
    random_state: int | None = 0
    bic_effective: str = "max"      # BIC's N: frames / τ_int (mean or max over features); "none": N = frames
    bic_max_states: int | None = None  # cap of the grid's upward extension (None: 4 x the range's top)
    bic_heldout: bool = True        # leave-one-sequence-out log-likelihood beside BIC

    def __post_init__(self) -> None:
        if self.covar_floor not in ("relative", "absolute"):
            raise ValueError(f"covar_floor must be 'relative' or 'absolute' (got {self.covar_floor!r})")
        if self.bic_effective not in ("mean", "max", "none"):
            raise ValueError(f"bic_effective must be mean, max or none (got {self.bic_effective!r})")
        if self.bic_max_states is not None and (not isinstance(self.bic_max_states, int) or self.bic_max_states < 1):
            raise ValueError(f"bic_max_states must be a positive integer (got {self.bic_max_states!r})")


@dataclass(frozen=True)
class HCRFSettings:
    n_hidden: int = 15
    sigma2: float = 10.0
    max_iter: int = 300
    tol: float = 1e-7
    random_state: int | None = 0
    window: int | None = None
    window_step: int = 1


@dataclass(frozen=True)
class GMRSettings:
    theta: tuple[str, ...] = ()
    theta_dot: tuple[str, ...] = ()
    weights: str = "thesis"


@dataclass(frozen=True)
class TrainConfig:
    path: Path
    model: str
    features: tuple[str, ...]
    data: tuple[Path, ...]
    output: Path
    units: tuple[str, ...] | None = None
    label: str | None = None
    hmm: HMMSettings = field(default_factory=HMMSettings)
    hcrf: HCRFSettings = field(default_factory=HCRFSettings)
    gmr: GMRSettings = field(default_factory=GMRSettings)


def load_train_config(path: str | Path) -> TrainConfig:
    import yaml

    path = Path(path)
    try:
        raw = yaml.safe_load(path.read_text())
    except FileNotFoundError:
        raise ConfigError("file not found", file=str(path)) from None
    except (OSError, yaml.YAMLError) as exc:
        raise ConfigError(f"unreadable YAML ({exc})", file=str(path)) from None
    return parse_train_config(raw, path)


def parse_train_config(raw, path: Path) -> TrainConfig:
    file = str(path)

    def fail(key: str, reason: str) -> ConfigError:
        return ConfigError(reason, file=file, key=key)

    if not isinstance(raw, dict):
        raise fail("", "must be a mapping")
    allowed = {"model", "features", "units", "data", "output", "label", "hmm", "hcrf", "gmr"}
    for key in raw:
        if key not in allowed:
            raise fail(str(key), f"unknown key (allowed: {', '.join(sorted(allowed))})")
    for key in ("model", "features", "data", "output"):
        if key not in raw:
            raise fail(key, "required")
    model = raw["model"]
    if model not in MODEL_KINDS:
        raise fail("model", f"must be one of {', '.join(MODEL_KINDS)} (got {model!r})")
    features = _str_list(raw["features"], "features", fail)
    units = _str_list(raw["units"], "units", fail) if raw.get("units") is not None else None
    if units is not None and len(units) != len(features):
        raise fail("units", f"{len(units)} units for {len(features)} features")
    data = raw["data"] if isinstance(raw["data"], list) else [raw["data"]]
    base = path.parent
    data_paths = tuple(base / str(_str(d, f"data[{i}]", fail)) for i, d in enumerate(data))
    if not data_paths:
        raise fail("data", "needs at least one file")
    hmm_raw = dict(raw.get("hmm") or {})
    bic_range = None
    n_states = hmm_raw.get("n_states", HMMSettings.n_states)
    if isinstance(n_states, dict):
        if set(n_states) != {"bic"}:
            raise fail("hmm.n_states", "an integer or {bic: [min, max]}")
        rng = n_states["bic"]
        if not (
            isinstance(rng, list)
            and len(rng) == 2
            and all(isinstance(v, int) and v >= 1 for v in rng)
            and rng[0] <= rng[1]
        ):
            raise fail("hmm.n_states.bic", f"must be [min, max] with 1 <= min <= max (got {rng!r})")
        bic_range, n_states = (rng[0], rng[1]), rng[0]
    hmm_raw["n_states"] = n_states
    hmm = _settings(HMMSettings, hmm_raw, "hmm", fail, extra={"bic_range": bic_range})
    if hmm.topology not in ("bakis", "ergodic"):
        raise fail("hmm.topology", f"must be bakis or ergodic (got {hmm.topology!r})")
    hcrf = _settings(HCRFSettings, dict(raw.get("hcrf") or {}), "hcrf", fail)
    gmr_raw = dict(raw.get("gmr") or {})
    for key in ("theta", "theta_dot"):
        if key in gmr_raw:
            gmr_raw[key] = tuple(_str_list(gmr_raw[key], f"gmr.{key}", fail))
    gmr = _settings(GMRSettings, gmr_raw, "gmr", fail)
    if model == "hmm_gmr":
        if not gmr.theta or len(gmr.theta) != len(gmr.theta_dot):
            raise fail("gmr", "theta and theta_dot must list the same number of features")
        for name in gmr.theta + gmr.theta_dot:
            if name not in features:
                raise fail("gmr", f"{name!r} is not one of the features")
        if gmr.weights not in WEIGHTS:
            raise fail("gmr.weights", f"must be one of {', '.join(WEIGHTS)} (got {gmr.weights!r})")
    label = raw.get("label")
    return TrainConfig(
        path=path,
        model=model,
        features=tuple(features),
        data=data_paths,
        output=base / str(_str(raw["output"], "output", fail)),
        units=tuple(units) if units is not None else None,
        label=None if label is None else str(label),
        hmm=hmm,
        hcrf=hcrf,
        gmr=gmr,
    )


def _str(value, key, fail) -> str:
    if not isinstance(value, (str, int, float)) or isinstance(value, bool):
        raise fail(key, f"must be a string (got {value!r})")
    return str(value)


def _str_list(value, key, fail) -> list[str]:
    if not isinstance(value, list) or not value:
        raise fail(key, "must be a non-empty list")
    return [_str(v, f"{key}[{i}]", fail) for i, v in enumerate(value)]


def _settings(cls, raw: dict, section: str, fail, extra: dict | None = None):
    """Build a settings dataclass, checking names and value types against the field defaults."""
    known = {f.name: f for f in fields(cls)}
    values = dict(extra or {})
    for key, value in raw.items():
        if key not in known or key in values:
            raise fail(
                f"{section}.{key}",
                f"unknown key (allowed: {', '.join(k for k in known if k not in values)})",
            )
        default = known[key].default
        if isinstance(default, bool) or value is None:
            pass
        elif isinstance(default, int) and not isinstance(default, bool):
            if not isinstance(value, int) or isinstance(value, bool):
                raise fail(f"{section}.{key}", f"must be an integer (got {value!r})")
            if value < 0 or (value == 0 and key not in ("max_jump", "random_state")):
                raise fail(f"{section}.{key}", f"must be > 0 (got {value})")
        elif isinstance(default, float):
            if not isinstance(value, (int, float)) or isinstance(value, bool):
                raise fail(f"{section}.{key}", f"must be a number (got {value!r})")
            if key != "tol" and value <= 0:
                raise fail(f"{section}.{key}", f"must be > 0 (got {value})")
            value = float(value)
        elif key in ("window", "window_step") and (not isinstance(value, int) or value < 1):
            raise fail(f"{section}.{key}", f"must be a positive integer (got {value!r})")
        values[key] = value
    try:
        return cls(**values)
    except ValueError as exc:
        raise fail(section, str(exc)) from None
