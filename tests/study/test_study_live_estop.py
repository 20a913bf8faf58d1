"""An e-stop during a live study trial, over real Zenoh on the simulated wheel/robot setup:
the trial is aborted (stored as aborted with the e-stop's reason, an 'aborted' marker in
the recording, no 'end'), the next attempt does not start while the services are latched
(no second start marker; a rig without estop.ca cannot be released, so it never does), and
the session stops after max_attempts_per_trial naming the trial and the latch."""

from __future__ import annotations

import io
import threading
import time

import pytest

from lbg_net.bus.messages import ESTOP_ENGAGE, STUDY_TRIAL, EstopEngage, decode
from lbg_net.ops.study_live import KeyQueue, LiveExecutor
from lbg_net.record.reader import RecordingReader
from lbg_net.study.protocol.schema import load_protocol
from lbg_net.study.protocol.session import LinePrompter, SessionStopped, run_session
from lbg_net.study.protocol.store import ResultsStore
from lbg_net.study.protocol.tasks import COLUMNS

from .test_protocol_live import TIME_LIMIT_S, protocol_file

pytestmark = pytest.mark.slow

ENGAGE_AFTER_S = 2.0


def engage_during_first_trial(executor: LiveExecutor, done: threading.Event, engaged: list[float]) -> None:
    """Waits for the executor's bus and its first start marker, then engages the e-stop
    (the engage's stamp appended to ``engaged``)."""
    while executor.bus is None and not done.is_set():
        time.sleep(0.1)
    if done.is_set():
        return
    markers = executor.bus.subscriber(STUDY_TRIAL)
    while not done.is_set():
        latest = markers.latest()
        if latest is not None and latest.msg.phase == "start":
            time.sleep(ENGAGE_AFTER_S)
            engaged.append(time.monotonic())
            executor.bus.publisher(ESTOP_ENGAGE).put(EstopEngage(seq=1, stamp_s=engaged[-1],
                                                                 issuer="experimenter", reason="subject's hand"))
            return
        time.sleep(0.05)


def test_an_estop_aborts_the_live_trial_and_holds_the_next(tmp_path):
    path = protocol_file(tmp_path)
    protocol = load_protocol(path)
    store = ResultsStore(tmp_path / "out", protocol.name, path, COLUMNS["drive"])
    lines: list[str] = []
    prompter = LinePrompter(lines.append)
    executor = LiveExecutor(protocol, str(path), store.folder, "S01", keys=KeyQueue(io.StringIO()),
                            prompter=prompter, log=lines.append)
    done = threading.Event()
    engaged: list[float] = []
    engager = threading.Thread(target=engage_during_first_trial, args=(executor, done, engaged), daemon=True)
    engager.start()
    try:
        with pytest.raises(SessionStopped, match=r"S01 stopped: trial 1 .* aborted 3 times .*last: not started: "
                                                 r".*e-stop latched \(experimenter: subject's hand\)"):
            run_session(protocol, "S01", executor, store, prompter)
    finally:
        done.set()
        executor.close()
    rows = store.rows("S01")
    assert [(r["index"], r["status"]) for r in rows] == [("0", "aborted")] * 3
    assert rows[0]["end_reason"].startswith("e-stop engaged (experimenter: subject's hand)")
    assert all(r["end_reason"].startswith("not started: ") for r in rows[1:])
    assert any("release the e-stop" in line for line in lines)   # the experimenter was asked

    (mcap,) = (store.folder / "sessions").glob("*.mcap")
    markers = [decode(m.data) for m in RecordingReader(mcap).messages() if m.channel.topic == STUDY_TRIAL.key("rig1")]
    # one start (the latched attempts never started), ended as aborted with the reason, no 'end'
    assert [(t.phase, t.index) for t in markers] == [("start", 0), ("aborted", 0)]
    assert markers[1].end_reason == rows[0]["end_reason"]
    # aborted by the e-stop: after it was engaged, and before the trial's time limit would
    # have ended it (same-host stamps; how soon is the e-stop tests' deadline)
    assert engaged and engaged[0] <= markers[1].stamp_s < markers[0].stamp_s + TIME_LIMIT_S, (engaged, markers)
