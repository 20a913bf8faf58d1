"""The setup a live study session launches: a copy of the protocol's ``live.setup`` in the
store's ``sessions/`` (what ran is kept beside its recording), with

* every relative path of the setup made absolute (they were relative to the setup file,
  the copy sits elsewhere), found by building each service's typed params;
* with ``live.models: study``, the inference service's ``spec`` set to the models the study
  trained into its store's ``models/`` (so a fresh clone needs no hand-made models);
* each viewer that saves an .rrd (``sink: save``) saving ``sessions/<subject>-<UTC>.rrd``.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path
from typing import Any

import yaml

from lbg_net.bus.config import ServiceEntry, SessionConfig, build, load_yaml
from lbg_net.errors import ConfigError
from lbg_net.services import resolve_service


def _child(resolved: Any, key: str) -> Any:
    if isinstance(resolved, dict):
        return resolved.get(key)
    return getattr(resolved, key, None)


def absolute_paths(raw: Any, resolved: Any) -> Any:
    """``raw`` (a setup's plain data) with each value that ``resolved`` (its typed build)
    holds as a Path replaced by that absolute path."""
    if isinstance(resolved, Path):
        return str(resolved)
    if isinstance(raw, dict) and (dataclasses.is_dataclass(resolved) or isinstance(resolved, dict)):
        return {k: absolute_paths(v, _child(resolved, k)) for k, v in raw.items()}
    if isinstance(raw, list) and isinstance(resolved, tuple) and len(raw) == len(resolved):
        return [absolute_paths(v, r) for v, r in zip(raw, resolved)]
    return raw


def _service(name: str, data: dict, source: Path) -> dict:
    key = f"services.{name}"
    entry = build(ServiceEntry, data, file=str(source), key=key)
    resolved = resolve_service(entry, file=str(source), key=key)
    out = dict(data)
    if "params" in data:
        out["params"] = absolute_paths(data["params"], resolved.params)
    if "device" in data:
        out["device"] = absolute_paths(data["device"], resolved.device_params)
    return out


def session_setup(source: Path, target: Path, *, rrd: Path, spec: Path | None = None,
                  inference_service: str = "inference", protocol_file: str = "") -> Path:
    """Write the session's copy of the setup ``source`` to ``target`` (see the module doc);
    ``spec``: the inference models put into ``inference_service``. Errors name ``source``."""
    source = Path(source)
    data = load_yaml(source)
    if not isinstance(data, dict) or not isinstance(data.get("services"), dict):
        raise ConfigError("expected a mapping with rig, session and services", file=str(source))
    services = {name: dict(entry or {}) for name, entry in data["services"].items()}
    if spec is not None:
        entry = services.get(inference_service)
        if entry is None or entry.get("kind") != "inference":
            raise ConfigError(f"models: study puts the study's models into service {inference_service!r}, "
                              f"which the setup {source} has not as an inference service (services: "
                              f"{', '.join(services)})", file=protocol_file, key="live.inference_service")
        entry["params"] = {**(entry.get("params") or {}), "spec": str(Path(spec).resolve())}
    for entry in services.values():
        params = entry.get("params") or {}
        if entry.get("kind") == "viewer" and params.get("sink") == "save":
            entry["params"] = {**params, "save": str(Path(rrd).resolve())}
    out = dict(data, services={name: _service(name, entry, source) for name, entry in services.items()})
    if "session" in data:
        out["session"] = absolute_paths(data["session"], build(SessionConfig, data["session"], file=str(source),
                                                                 key="session"))
    target.parent.mkdir(parents=True, exist_ok=True)
    target.write_text(f"# session copy of {source.resolve()} (lbg_net.ops.study_setup)\n" +
                      yaml.safe_dump(out, sort_keys=False))
    return target
