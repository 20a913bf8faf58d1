"""Every message type of the catalog (enumerated from the registry) has a view of its own in
Rerun: a recording of its messages (the project's MCAP writer), shown with
``view_recording`` (the path of ``lbg-net view FILE.mcap``) and read back with Rerun's own
reader, adds rows to entities that are not the generic ``/other/<key>`` text log. A type
with no view (a synthetic new type) is shown there, its fields as text, instead of being
dropped."""

from __future__ import annotations

import pytest

from lbg_net.bus import messages as m
from lbg_net.bus.wire import message_text
from lbg_net.testing import catalog, catalog_samples, synthetic_message_type, write_recording
from lbg_net.viz.recording import view_recording
from lbg_net.viz.telemetry import Sink, has_view

STEP_NS = 100_000_000  # 10 Hz per key: below every decimation rate, so each message is shown


def key_of(cls: type[m.Message]) -> str:
    return f"lbg/rig1/catalog/{cls.__name__}"


def _robot() -> dict[str, list[m.Message]]:
    """Robot states first: the ultrasonic beam is drawn from the robot's pose."""
    return {m.ROBOT_STATE.key("rig1"): catalog_samples(m.RobotState, n=3, seed=9)}


def _shown(tmp_path, name: str, messages: dict[str, list[m.Message]], read_rrd) -> dict[str, int]:
    """entity -> rows, of the recording of ``messages`` as ``lbg-net view`` shows it."""
    mcap, rrd = tmp_path / f"{name}.mcap", tmp_path / f"{name}.rrd"
    write_recording(mcap, messages, step_ns=STEP_NS)
    report = view_recording(mcap, Sink("save", path=str(rrd)))
    assert report.undecodable == 0 and report.skipped_channels == {}
    return {e: max(len(v) for v in cols.values()) for e, cols in read_rrd(rrd).items()}


@pytest.mark.filterwarnings("error")  # Rerun warns, and drops the entity, where a value does not fit it
@pytest.mark.parametrize("cls", catalog(), ids=lambda c: c.__name__)
def test_every_type_has_a_view_of_its_own(cls, tmp_path, read_rrd):
    assert has_view(cls), f"{cls.__name__}: no entity of its own in lbg_net/viz/telemetry.py"
    before = _shown(tmp_path, "robot", _robot(), read_rrd)
    after = _shown(tmp_path, "with", {**_robot(), key_of(cls): catalog_samples(cls, n=4)}, read_rrd)
    grew = {e for e, n in after.items() if n > before.get(e, 0)}
    assert grew, f"{cls.__name__}: nothing shown"
    assert not any(e.startswith("/other") for e in after), sorted(grew)


def test_estop_latch_is_a_series_and_its_changes_are_events(tmp_path, read_rrd):
    states = [m.EstopState(seq=i, stamp_s=float(i), service="robot", latched=i in (1, 2), since_s=0.0,
                           engaged_by="operator" if i in (1, 2) else "", releases_refused=0, last_refusal="")
              for i in range(4)]
    mcap, rrd = tmp_path / "estop.mcap", tmp_path / "estop.rrd"
    write_recording(mcap, {m.ROBOT_ESTOP.key("rig1"): states}, step_ns=STEP_NS)
    view_recording(mcap, Sink("save", path=str(rrd)))
    data = read_rrd(rrd)
    assert [v[0] for v in data["/estop/robot/latched"]["Scalars:scalars"]] == [0.0, 1.0, 1.0, 0.0]
    events = [e[0] for e in data["/events"]["TextLog:text"]]
    assert events == ["robot: e-stop not latched", "robot: e-stop latched by operator", "robot: e-stop released"]


def test_a_type_without_a_view_is_shown_as_text(tmp_path, read_rrd):
    with synthetic_message_type() as new:
        assert not has_view(new)
        samples = catalog_samples(new, n=3)
        mcap, rrd = tmp_path / "new.mcap", tmp_path / "new.rrd"
        write_recording(mcap, {key_of(new): samples}, step_ns=STEP_NS)
        report = view_recording(mcap, Sink("save", path=str(rrd)))
        data = read_rrd(rrd)
    assert report.logged == 3
    texts = [e[0] for e in data[f"/other/{key_of(new)}"]["TextLog:text"]]
    assert texts == [f"{new.SCHEMA} {message_text(s)}" for s in samples]
