"""Checks at plan time: each condition's params against the live setup's guidance service
(the same loader as lbg-net launch; errors name the protocol file and the condition's key),
and the uneven-counterbalancing warning (a warning, not an error)."""

from __future__ import annotations

import logging
from pathlib import Path

import pytest
import yaml

from lbg_net.cli import main
from lbg_net.errors import ConfigError
from lbg_net.ops.study_params import check_conditions
from lbg_net.study.protocol.schema import counterbalancing_warning, load_protocol

from .test_protocol_live import protocol_file

ROOT = Path(__file__).resolve().parents[2]


def with_condition_params(tmp_path: Path, params: dict, subjects: int = 2) -> Path:
    path = protocol_file(tmp_path)
    data = yaml.safe_load(path.read_text())
    data["conditions"][1]["params"] = params
    data["subjects"] = subjects
    path.write_text(yaml.safe_dump(data))
    return path


@pytest.mark.parametrize("params, reason", [
    ({"nope": 1}, "wheel.nope: unknown key"),
    ({"steer_torque_limit_nm": 500}, "steer_torque_limit_nm must be in [0, 100] (got 500.0)"),
    ({"steer": {"stiffness": -1.0}}, "stiffness must be in [0, 100000] (got -1.0)"),
])
def test_study_plan_refuses_a_condition_the_setup_would_refuse(tmp_path, capsys, params, reason):
    path = with_condition_params(tmp_path, params)
    assert main(["study", "plan", str(path)]) == 2
    err = capsys.readouterr().err
    assert f"{path}: conditions[1].params: condition 'CG' applied to the setup: " in err
    assert "services.guidance.params.wheel" in err and reason in err
    with pytest.raises(ConfigError, match=r"conditions\[1\]\.params"):
        check_conditions(load_protocol(path), str(path))


def test_valid_condition_params_pass(tmp_path, capsys):
    path = with_condition_params(tmp_path, {"steer": {"stiffness": 4.0}, "steer_torque_limit_nm": 3.0})
    assert main(["study", "plan", str(path)]) == 0
    out = capsys.readouterr().out
    assert "S01:" in out and "warning" not in out    # 2 subjects, 2 orders: even
    check_conditions(load_protocol(path), str(path))


def test_uneven_counterbalancing_is_a_warning(tmp_path, capsys, caplog):
    path = with_condition_params(tmp_path, {}, subjects=3)
    with caplog.at_level(logging.WARNING, logger="lbg_net.study.protocol"):
        protocol = load_protocol(path)                     # loads: a warning, not an error
    assert "uneven counterbalancing: 3 subjects are not a multiple of the 2" in caplog.text
    assert counterbalancing_warning(protocol).startswith("uneven counterbalancing")
    assert main(["study", "plan", str(path)]) == 0
    assert f"warning: {path}: uneven counterbalancing: 3 subjects" in capsys.readouterr().out
    # the shipped ch4 protocol: 20 subjects, 6 orders of the double square
    assert "20 subjects are not a multiple of the 6" in counterbalancing_warning(
        load_protocol(ROOT / "configs" / "studies" / "ch4.yaml"))
