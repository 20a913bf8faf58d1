"""Study trial markers behind a real router with the rig's ACL (mutual TLS): the
experimenter's `lbg-net study run` may put them; another member's are not delivered."""

from __future__ import annotations

import time

from lbg_net.bus import messages as m
from lbg_net.testing import wait_for


def test_only_the_experimenter_puts_study_markers(acl_bus):
    got: list[m.StudyTrial] = []
    acl_bus("monitor").subscriber(m.STUDY_TRIAL, got.append)
    operator = acl_bus("operator").publisher(m.STUDY_TRIAL)
    experimenter = acl_bus("experimenter").publisher(m.STUDY_TRIAL)

    def marker(subject: str) -> m.StudyTrial:
        return m.StudyTrial(seq=1, stamp_s=time.monotonic(), study="ch4", subject=subject, phase="start")

    assert wait_for(lambda: experimenter.put(marker("S01")) or any(t.subject == "S01" for t in got),
                    timeout=15, period=0.2), "the experimenter's marker never arrived"
    for _ in range(5):
        operator.put(marker("FORGED"))
        time.sleep(0.1)
    experimenter.put(marker("S02"))
    assert wait_for(lambda: any(t.subject == "S02" for t in got), timeout=10)
    assert not any(t.subject == "FORGED" for t in got)
