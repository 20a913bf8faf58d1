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
    wheel_log_ns: list[int] = []
    for m in reader.messages():
        if not m.channel.rejected:
            per_key.setdefault(m.channel.topic, []).append(decode(m.data))
            if m.channel.topic == "lbg/rig1/wheel/state":
                wheel_log_ns.append(m.log_time_ns)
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
    assert len(wheel) / span == pytest.approx(500, rel=0.25)  # a loaded machine slows the sim loop
    # the wheel service numbers its states and its health messages from one counter: every
    # number between the first and the last recorded state is one or the other
    first, last = wheel[0].seq, wheel[-1].seq
    health_between = [h for h in per_key["lbg/rig1/wheel/health"] if first < h.seq < last]
    issued = last - first + 1
    missing = issued - len(wheel) - len(health_between)
    # wheel states are a control topic, published with congestion control DROP: on a loaded
    # 2-vCPU host the link drops up to ~1 % of them before the recorder sees them (24 of 2167
    # once); what the recorder received it wrote (its own drop count is checked below)
    assert 0 <= missing <= 0.03 * issued, f"{missing} of {issued} wheel messages not recorded"
    for key, msgs in per_key.items():
        seqs = [m.seq for m in msgs]
        assert seqs == sorted(seqs), f"{key} out of order"
    robot = per_key["lbg/rig1/robot/state"]
    assert robot[-1].x_m > robot[0].x_m + 0.3, "the simulated expert drove forward"
    assert int(reader.session_end["dropped"]) == 0
    assert reader.world_spec()["name"] == "slalom"
    assert reader.session["operator"] == "sim-expert"

    import rerun.chunk as rc

    # the viewer and the recorder subscribe at different moments (process start order), so
    # compare what the viewer showed while the recorder was also listening, with a margin
    window_lo, window_hi = wheel_log_ns[0] + 200_000_000, wheel_log_ns[-1] - 200_000_000
    shown: dict[str, list] = {}
    steer_shown: list[float] = []
    for chunk in rc.RrdReader(str(tmp_path / "view.rrd")).stream().to_chunks():
        columns = chunk.to_record_batch().to_pydict()
        for col, values in columns.items():
            shown.setdefault(f"{chunk.entity_path}:{col}", []).extend(values)
        if chunk.entity_path == "/angles/steer" and "time" in columns:
            times = [t.value for t in columns["time"]]  # pandas Timestamps, ns since the epoch
            steer_shown += [
                v[0] for t, v in zip(times, columns["Scalars:scalars"]) if window_lo <= t <= window_hi
            ]
    steer_on_bus = {m.steer_rad for m in wheel}
    assert len(steer_shown) > 100 and len(set(steer_shown) & steer_on_bus) > 0.9 * len(
        set(steer_shown)
    )
    assert "/map/world/obstacles:LineStrips2D:strips" in shown
    xs_on_bus = {round(m.x_m, 5) for m in robot}  # positions are float32 in Rerun
    xs_shown = {round(p[0][0], 5) for p in shown["/map/robot/pose:Points2D:positions"]}
    assert len(xs_shown & xs_on_bus) > 0.9 * len(xs_shown)
