"""The live study session's setup copy (lbg_net.ops.study_setup): written away from the
setup file, so its relative paths are made absolute; the study's models put into the
inference service; the viewer's .rrd in the session folder."""

from __future__ import annotations

from pathlib import Path

import pytest
import yaml

from lbg_net.errors import ConfigError
from lbg_net.ops.study_setup import session_setup
from lbg_net.services import load_setup

ROOT = Path(__file__).resolve().parents[2]
SIM_STUDY = ROOT / "configs" / "sim_study.yaml"
SLALOM = (ROOT / "configs" / "worlds" / "slalom.yaml").resolve()


def test_the_session_copy_runs_the_study_models_with_absolute_paths(tmp_path):
    spec = tmp_path / "store" / "models" / "inference.yaml"
    spec.parent.mkdir(parents=True)
    spec.write_text("window: 5\n")   # the loader checks that the file exists; the service loads it
    rrd = tmp_path / "store" / "sessions" / "S01-x.rrd"
    copy = session_setup(SIM_STUDY, tmp_path / "store" / "sessions" / "S01-x-setup.yaml", rrd=rrd, spec=spec)
    raw = yaml.safe_load(copy.read_text())["services"]
    assert raw["inference"]["params"]["spec"] == str(spec.resolve())
    assert raw["viewer"]["params"]["save"] == str(rrd.resolve())
    # the worlds were relative to configs/: the copy in sessions/ names the same files
    assert raw["robot"]["device"]["world"] == str(SLALOM)
    assert raw["wheel"]["params"]["operator"]["world"] == str(SLALOM)
    assert raw["viewer"]["params"]["world"] == str(SLALOM)
    assert raw["wheel"]["params"]["operator"]["cue"] == "study" and raw["guidance"]["params"]["mode"] == "none"
    setup = load_setup(copy)   # what the launcher loads: every service checks out
    assert set(setup.services) == {"wheel", "teleop", "robot", "inference", "guidance", "viewer"}


def test_the_shipped_setup_alone_needs_its_models(tmp_path):
    """Without the study's models the inference spec of sim_study.yaml is a study store's,
    which a fresh clone has not: the launch is refused naming the spec (not a crash)."""
    spec = yaml.safe_load(SIM_STUDY.read_text())["services"]["inference"]["params"]["spec"]
    if (SIM_STUDY.parent / spec).exists():
        pytest.skip(f"{spec} was trained in this clone")
    with pytest.raises(ConfigError, match="inference spec") as err:
        session_setup(SIM_STUDY, tmp_path / "s.yaml", rrd=tmp_path / "s.rrd")
    assert err.value.key == "services.inference.params"


def test_models_for_a_service_the_setup_has_not_are_refused(tmp_path):
    spec = tmp_path / "inference.yaml"
    spec.write_text("window: 5\n")
    with pytest.raises(ConfigError) as err:
        session_setup(SIM_STUDY, tmp_path / "s.yaml", rrd=tmp_path / "s.rrd", spec=spec, inference_service="guidance",
                      protocol_file="p.yaml")
    assert (err.value.file, err.value.key) == ("p.yaml", "live.inference_service")
    assert "'guidance'" in str(err.value) and not (tmp_path / "s.yaml").exists()
