"""Bus fuzzer against the running simulated teleop setup (real processes, real Zenoh)."""

import pytest

from lbg_net.ops.fuzz import run_setup_fuzz


@pytest.mark.slow
def test_services_survive_and_count_every_bad_payload(tmp_path):
    report = run_setup_fuzz(tmp_path, 1500, seed=7)
    assert all(report.alive.values()), report.alive
    assert set(report.states.values()) == {"running"}, report.states
    assert not report.bad_outputs, report.bad_outputs[:5]
    for k in report.keys:
        assert k.sent_bad > 0 and k.counted == k.sent_bad, k
        # the observer recognised every sample the fuzzer sent, by its source, on every key
        assert k.recognised == k.sent_bad + k.sent_extreme, k
        assert len(k.by_kind) >= 8, k.by_kind        # most kinds of bad payload were exercised
    assert report.outputs_seen["wheel"] > 0 and report.outputs_seen["robot"] > 0
    assert report.ok
