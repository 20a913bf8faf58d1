"""A protocol's conditions checked against its live setup before anything runs (``lbg-net
study plan`` and ``run``): each condition's ``params`` (and its guidance mode) are put
into the guidance service's params of the setup, under ``live.params_path``, and built by
the same loader ``lbg-net launch`` uses, so an unknown key or a value out of range
(``steer_torque_limit_nm: 500``) is refused with the protocol file and the condition's key
instead of at the first live ``param set``, mid-session."""

from __future__ import annotations

from pathlib import Path
from typing import Any

from lbg_net.bus.config import build, read_setup
from lbg_net.bus.registry import SERVICES
from lbg_net.errors import ConfigError
from lbg_net.study.protocol.schema import Protocol


def _put(data: dict, dotted: str, overrides: dict[str, Any]) -> dict:
    """``data`` with ``overrides`` merged into the mapping at ``dotted`` (empty: the top)."""
    if not dotted:
        return {**data, **overrides}
    head, _, rest = dotted.partition(".")
    inner = data.get(head) or {}
    if not isinstance(inner, dict):
        inner = {}
    return {**data, head: _put(inner, rest, overrides)}


def check_conditions(protocol: Protocol, file: str) -> None:
    """ConfigError naming ``file`` and ``conditions[i].params`` for a condition the setup's
    guidance service would refuse; nothing for a protocol without a ``live`` section."""
    live = protocol.live
    if live is None:
        return
    setup_path = Path(live.setup)
    setup = read_setup(setup_path)
    entry = setup.services.get(live.guidance_service)
    if entry is None:
        raise ConfigError(f"the setup {setup_path} has no service {live.guidance_service!r} "
                          f"(services: {', '.join(setup.services)})", file=file, key="live.guidance_service")
    params_cls = SERVICES.load(entry.kind, file=str(setup_path), key=f"services.{live.guidance_service}.kind").Params
    for i, condition in enumerate(protocol.conditions):
        data = _put(dict(entry.params), live.params_path, condition.params)
        data = _put(data, "", {live.mode_param: condition.guidance})
        try:
            build(params_cls, data, file=str(setup_path), key=f"services.{live.guidance_service}.params")
        except ConfigError as exc:
            raise ConfigError(f"condition {condition.name!r} applied to the setup: {exc}", file=file,
                              key=f"conditions[{i}].params") from None
