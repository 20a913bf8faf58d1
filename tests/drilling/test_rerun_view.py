"""Virtual X-rays in Rerun: display mapping, and the .rrd of `lbg-net drill-demo --save` read back."""

from __future__ import annotations

import numpy as np
import pytest

from lbg_net.sim.drilling.phantom import make_femur_phantom
from lbg_net.viz.drilling import _display, rrd_entities, to_display_pixels
from lbg_net.sim.drilling.xray import standard_views


@pytest.fixture(scope="module")
def phantom():
    return make_femur_phantom(1e-3)


def test_projected_points_land_on_the_matching_pixels(phantom):
    volume, geometry = phantom
    head = np.asarray(geometry.head_centre)
    # air above-lateral of the head; its mirror image (z -> size - z) is shaft bone,
    # so a wrong flip of the display would put this point on a dark pixel
    air = np.array([0.017, 0.020, 0.079])
    assert geometry.labels_at(air[None])[0] == 0
    for name, drr in standard_views(volume).items():
        img = _display(drr)
        (hx, hy), (ax, ay) = to_display_pixels(drr, np.array([head, air]))
        assert 0 <= hx < img.shape[1] and 0 <= hy < img.shape[0]
        assert img[int(hy), int(hx)] < 200, name  # bone attenuates
        if name != "top":  # the top view looks down z: the air point is above the head there
            assert img[int(ay), int(ax)] > 250, name


def test_z_points_up_in_the_front_view(phantom):
    volume, _ = phantom
    drr = standard_views(volume)["front"]
    low, high = to_display_pixels(drr, np.array([[0.02, 0.02, 0.01], [0.02, 0.02, 0.07]]))
    assert high[1] < low[1]  # image y grows downwards


@pytest.mark.slow
@pytest.mark.timeout(1800)
def test_drill_demo_saves_an_rrd_that_reads_back(tmp_path, capsys):
    from lbg_net.cli import main

    rrd = tmp_path / "demo.rrd"
    code = main(["drill-demo", "--save", str(rrd), "--out", str(tmp_path / "xrays"), "--spacing", "0.001",
                 "--cortical", "0.0015", "--train-trials", "1", "--max-time", "30", "--guided", "--path", "shallow"])
    assert code == 0
    printed = capsys.readouterr().out
    for text in ("expert:", "resident (LbG):", "skill discrimination:", "necrosis:", "RMSE"):
        assert text in printed
    entities = rrd_entities(rrd)
    for view in ("front", "side", "top"):
        assert entities[f"/xray/{view}/image"] == 1
        assert f"/xray/{view}/planned" in entities
        for trial in ("expert", "resident"):
            assert entities[f"/xray/{view}/{trial}/tip"] > 10  # the tip over time
            assert f"/xray/{view}/{trial}/drilled" in entities
    for path in ("/world/planned", "/world/expert/drilled", "/world/resident/tip",
                 "/series/resident/gain", "/series/expert/temperature"):
        assert path in entities
    for view in ("front", "side", "top"):
        assert (tmp_path / "xrays" / f"xray_{view}.png").stat().st_size > 1000


def test_log_drilling_needs_no_viewer(tmp_path, phantom):
    """save_rrd on a hand-made trial: entity paths and the tip row count."""
    from lbg_net.sim.operators.drilling import EXPERT_SKILL, DrillTrial
    from lbg_net.viz.drilling import save_rrd

    volume, geometry = phantom
    path = np.array([[0.039, 0.02, 0.066], list(geometry.necrosis_centre)])
    n = 12
    pos = path[0] + np.linspace(0, 1, n)[:, None] * (path[1] - path[0])
    trial = DrillTrial(t=0.02 * np.arange(1, n + 1), features=np.hstack([pos, np.zeros((n, 9))]),
                       labels=np.zeros(n, dtype=int), temperature=np.full(n, 37.0), gain=np.zeros(n),
                       guidance_n=np.zeros(n), completed=True, completion_time_s=0.24, necrosis_events=(),
                       planned=path, skill=EXPERT_SKILL, removed_mass_kg=0.0)
    rrd = tmp_path / "t.rrd"
    save_rrd(rrd, volume, path, {"t1": trial})
    entities = rrd_entities(rrd)
    assert entities["/world/t1/tip"] == n // 5 + (n % 5 > 0)  # one sample in 5
    assert "/xray/side/t1/drilled" in entities

