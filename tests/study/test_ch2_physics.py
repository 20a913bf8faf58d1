"""Chapter 2 study, what the physics makes robust (never a result built in):

* negative control: CS-HG with a zero gain is NHG -- the modes differ only in their
  trials' noise, so no metric differs beyond it;
* the more compliant the operators' arms, the more the same CS-HG gain deflects the
  tool towards the path: the path error under CS-HG falls as compliance rises, and the
  guidance's benefit over NHG grows.
"""

import numpy as np
from scipy import stats

from lbg_net.study import ch2

SMALL = dict(subjects=6, tasks=("square",), square_side_m=0.03, max_time_s=8.0, modes=("NHG", "CS-HG"))


def by_mode(records, metric):
    subjects = sorted({r["subject"] for r in records})
    return {
        m: np.array([next(r[metric] for r in records if r["subject"] == s and r["mode"] == m)
                     for s in subjects])
        for m in ("NHG", "CS-HG")
    }


def test_zero_gain_guidance_equals_no_guidance_within_noise(tmp_path):
    result = ch2.run(ch2.Config(**SMALL, constant_stiffness=0.0), tmp_path, quiet=True)
    assert all(r["mean_stiffness_n_m"] == 0.0 for r in result.records)
    for metric in ("time_s", "path_length_m", "n_ms", "aae_deg", "rmse_mm"):
        y = by_mode(result.records, metric)
        diff = y["CS-HG"] - y["NHG"]
        assert np.std(diff) > 0  # independent noise per trial, so not identical ...
        t = stats.ttest_rel(y["CS-HG"], y["NHG"]).statistic
        assert abs(t) < 4.03, (metric, t)  # ... but none beyond it (two-sided p > 0.01, 5 df)


def test_path_error_under_cs_hg_falls_as_the_arm_gets_more_compliant(tmp_path):
    rmse = {}
    for scale in (0.5, 2.0):  # arm stiffness halved (compliant) or doubled (stiff)
        cfg = ch2.Config(**{**SMALL, "subjects": 4}, arm_stiffness_scale=scale)
        rmse[scale] = by_mode(ch2.run(cfg, tmp_path / str(scale), quiet=True).records, "rmse_mm")
    assert np.all(rmse[0.5]["CS-HG"] < rmse[2.0]["CS-HG"])  # every subject
    benefit = {s: rmse[s]["NHG"] - rmse[s]["CS-HG"] for s in rmse}
    assert np.all(benefit[0.5] > benefit[2.0])
