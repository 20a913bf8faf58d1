"""Chapter 3 results beside the thesis: reproduced / not reproduced / reversed."""

from __future__ import annotations

import numpy as np
import pytest

from lbg_net.study.ch3_compare import THESIS_PAIRS, effect_status, table6_rows, thesis_comparison
from lbg_net.study.report import summarize


@pytest.mark.parametrize("thesis_sig, sig, lower, expected", [
    (True, True, True, "reproduced"),
    (True, False, True, "not reproduced"),
    (True, False, False, "not reproduced"),
    (True, True, False, "reversed"),
    (False, False, True, "reproduced"),
    (False, True, True, "not reproduced"),
    (False, True, False, "reversed"),
])
def test_effect_status(thesis_sig, sig, lower, expected):
    assert effect_status(thesis_sig, sig, lower) == expected


def _records():
    """Time ordered as the thesis, temperature the other way round, RMSE all alike."""
    spread = np.array([-1.0, -0.6, -0.2, 0.2, 0.6, 1.0])  # the same within-group spread everywhere
    centre = {"time_s": {"E-NG": 20, "R-LbG": 30, "R-NG": 40},
              "temperature_c": {"E-NG": 60, "R-LbG": 50, "R-NG": 40},
              "rmse_mm": {"E-NG": 5, "R-LbG": 5, "R-NG": 5}}
    out = []
    for mode in ("E-NG", "R-LbG", "R-NG"):
        for i, d in enumerate(spread):
            out.append({"subject": f"{mode}-{i}", "mode": mode, **{m: c[mode] + d for m, c in centre.items()}})
    return out


def test_every_thesis_pair_gets_its_status():
    table6 = summarize(_records(), ["time_s", "rmse_mm", "temperature_c"], ["E-NG", "R-LbG", "R-NG"],
                       design="between", posthoc="tukey")
    rows = {(r[0], r[1]): r[4] for r in table6_rows(table6)}
    assert len(rows) == sum(len(p) for p in THESIS_PAIRS.values())
    assert {rows[("time_s", p)] for p in ("E-NG vs R-LbG", "E-NG vs R-NG", "R-LbG vs R-NG")} == {"reproduced"}
    assert {rows[("temperature_c", p)] for p in ("E-NG vs R-LbG", "E-NG vs R-NG", "R-LbG vs R-NG")} == {"reversed"}
    # RMSE: the thesis's two non-significant pairs are matched, its significant one is not
    assert rows[("rmse_mm", "E-NG vs R-LbG")] == "reproduced"
    assert rows[("rmse_mm", "R-LbG vs R-NG")] == "reproduced"
    assert rows[("rmse_mm", "E-NG vs R-NG")] == "not reproduced"
    text = thesis_comparison(table6, {}, [], "label_vote")
    assert "23.29" in text and "| temperature_c | E-NG vs R-LbG |" in text
