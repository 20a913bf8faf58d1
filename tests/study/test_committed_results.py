"""Each CI-size study config (configs/experiments/*_small.yaml) re-run from scratch gives
byte-identical tables and CSVs to the results committed under docs/results/<name>/
(written with `lbg-net experiment CONFIG --out DIR --export docs/results/<name>`)."""

from __future__ import annotations

from pathlib import Path

import pytest

from lbg_net.study.runner import MANIFEST, compare_results

ROOT = Path(__file__).resolve().parents[2]
SMALL = sorted((ROOT / "configs" / "experiments").glob("*_small.yaml"))
RESULTS = ROOT / "docs" / "results"


@pytest.mark.slow
@pytest.mark.timeout(3600)
@pytest.mark.parametrize("config", SMALL, ids=[p.stem for p in SMALL])
def test_fresh_run_matches_committed_results(config, small_study):
    committed = RESULTS / config.stem
    if not (committed / MANIFEST).is_file():
        pytest.skip(f"no committed results in {committed.relative_to(ROOT)}/ (make them with "
                    f"`lbg-net experiment {config.relative_to(ROOT)} --out /tmp/{config.stem} "
                    f"--export {committed.relative_to(ROOT)}` and commit the folder)")
    _, _, fresh = small_study(config.stem.removesuffix("_small"))  # run once, shared with the study tests
    diffs = compare_results(fresh, committed)
    assert not diffs, f"{config.name} no longer reproduces {committed}:\n" + "\n".join(diffs)


def test_every_small_config_is_covered():
    # a guard against the glob silently matching nothing (e.g. after a rename)
    assert {p.stem for p in SMALL} >= {"ch2_small", "ch3_small", "ch4_small"}
