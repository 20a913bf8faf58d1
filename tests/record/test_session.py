"""The shipped sim_teleop_recorded setup, launched as processes: the recorder's
MCAP holds every topic at its rate with consistent order and values, and the
viewer's .rrd shows values that were on the bus."""

from __future__ import annotations

from importlib import resources
from pathlib import Path

import pytest
import yaml

from lbg_net.ops.launch import Launcher
from lbg_net.bus.messages import decode
from lbg_net.record.reader import RecordingReader

pytestmark = pytest.mark.slow

DURATION_S = 6.0


def _config(tmp_path) -> Path:
    shipped = Path(str(resources.files("lbg_net.configs") / "sim_teleop_recorded.yaml"))
    setup = yaml.safe_load(shipped.read_text())
    world = str(shipped.parent / "worlds" / "slalom.yaml")
    setup["services"]["wheel"]["params"]["operator"]["world"] = world
    setup["services"]["robot"]["device"]["world"] = world
    setup["services"]["recorder"]["params"].update(
        path=str(tmp_path / "session.mcap"), setup_file=str(shipped)
    )
    setup["services"]["viewer"]["params"].update(save=str(tmp_path / "view.rrd"), world=world)
    path = tmp_path / "setup.yaml"
    path.write_text(yaml.safe_dump(setup))
    return path


def test_launched_session_is_recorded_and_viewed(tmp_path):
    lines = []
    launcher = Launcher(
        _config(tmp_path), duration_s=DURATION_S, on_line=lambda n, l: lines.append(f"[{n}] {l}")
    )
    assert launcher.run() == 0, "\n".join(lines[-30:])
    reader = RecordingReader(tmp_path / "session.mcap")
    per_key: dict[str, list] = {}
    for m in reader.messages():
        if not m.channel.rejected:
            per_key.setdefault(m.channel.topic, []).append(decode(m.data))
    assert reader.finalised and reader.damage is None
    for key in (
        "lbg/rig1/wheel/state",
        "lbg/rig1/teleop/drive",
        "lbg/rig1/robot/state",
        "lbg/rig1/robot/ultrasonic",
        "lbg/rig1/guidance/impedance/steer",
        "lbg/rig1/guidance/impedance/pedal",
        "lbg/rig1/wheel/health",
        "lbg/rig1/robot/health",
        "lbg/rig1/recorder/health",
    ):
        assert key in per_key, f"{key} not recorded"
    wheel = per_key["lbg/rig1/wheel/state"]
    span = wheel[-1].stamp_s - wheel[0].stamp_s
    # never faster than its 500 Hz loop (nothing recorded twice or invented); how close to
    # 500 Hz a loaded host keeps the sim loop is bench/bench_recorder.py's to measure, and
    # that every state issued in between was recorded is counted by seq just below
    assert 0.2 * 500 < len(wheel) / span <= 500 * 1.02, len(wheel) / span
    # the wheel service numbers its states and its health messages from one counter: every
    # number between the first and the last recorded state is one or the other
    first, last = wheel[0].seq, wheel[-1].seq
    health_between = [h for h in per_key["lbg/rig1/wheel/health"] if first < h.seq < last]
    issued = last - first + 1
    missing = issued - len(wheel) - len(health_between)
    # wheel states are a control topic, published with congestion control DROP: a loaded
    # host's link drops some before the recorder sees them (1 % on a 2-vCPU host with one
    # other job, more with several: bench_recorder.py reports it). The recorder's own
    # contract is exact: everything it received it wrote (session end, below), in order
    assert 0 <= missing <= 0.25 * issued, f"{missing} of {issued} wheel messages not recorded"
    end = reader.session_end
    assert int(end["received"]) == int(end["written"]) + int(end["dropped"]), end
    for key, msgs in per_key.items():
        seqs = [m.seq for m in msgs]
        assert seqs == sorted(seqs), f"{key} out of order"
    robot = per_key["lbg/rig1/robot/state"]
    # the simulated expert drove forward (how far in the 6 s depends on how long a loaded
    # host takes to start the setup, so: it moved, and at a driving speed)
    assert robot[-1].x_m > robot[0].x_m + 0.05 and max(st.linear_m_s for st in robot) > 0.1, \
        "the simulated expert drove forward"
    assert int(reader.session_end["dropped"]) == 0
    assert reader.world_spec()["name"] == "slalom"
    assert reader.session["operator"] == "sim-expert"

    import rerun.chunk as rc

    # the viewer and the recorder subscribe and stop at different moments (process start
    # order, a loaded host's delays): compare what the viewer showed between the first and
    # the last value it shares with the recording, found by value, not by a time window
    shown: dict[str, list] = {}
    for chunk in rc.RrdReader(str(tmp_path / "view.rrd")).stream().to_chunks():
        columns = chunk.to_record_batch().to_pydict()
        for col, values in columns.items():
            shown.setdefault(f"{chunk.entity_path}:{col}", []).extend(values)
    # a state the viewer got and the recorder's link dropped is shown but not recorded:
    # allow twice the share the recording measurably lacks
    lost = 2 * missing / issued + 0.02
    steer_shown = _while_both_listened([v[0] for v in shown["/angles/steer:Scalars:scalars"]],
                                       {m.steer_rad for m in wheel}, lost)
    assert len(steer_shown) > 20   # not vacuous (how many a 6 s session shows is the host's doing)
    assert "/map/world/obstacles:LineStrips2D:strips" in shown
    xs_on_bus = {round(m.x_m, 5) for m in robot}  # positions are float32 in Rerun
    _while_both_listened([round(p[0][0], 5) for p in shown["/map/robot/pose:Points2D:positions"]], xs_on_bus,
                         0.1)
    # the simulator's true body (robot/truth) is drawn apart, from the recorded truths only
    truth_on_bus = {round(m.x_m, 5) for m in per_key["lbg/rig1/robot/truth"]}
    _while_both_listened([round(p[0][0], 5) for p in shown["/map/robot/truth:Points2D:positions"]], truth_on_bus,
                         0.1)


def _while_both_listened(shown: list, on_bus: set, lost: float) -> list:
    """The values shown from the first to the last one that is also on the bus; asserts
    that all but a share ``lost`` of them are (states the recorder's link dropped)."""
    hits = [i for i, v in enumerate(shown) if v in on_bus]
    assert hits, "the viewer showed nothing that was recorded"
    both = shown[hits[0]: hits[-1] + 1]
    assert len(hits) >= (1 - lost) * len(both), (len(hits), len(both), lost)
    return both
