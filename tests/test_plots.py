"""The paper's figures are written from a plan (a short one: 3 ADMM iterations)."""

import pytest

from planner.plots import write_figures


@pytest.fixture(scope="module")
def short_plan():
    from tests.test_admm import make_planner

    planner = make_planner()
    return planner, planner.plan("admm", max_iterations=3)


def test_figures_are_written(short_plan, tmp_path):
    planner, result = short_plan
    baselines = {"hierarchical": planner.plan("hierarchical")}
    paths = write_figures(result, tmp_path / "figures", baselines)
    names = sorted(p.name for p in paths)
    assert names == ["fig2_residual.png", "fig3_com_xy.png", "fig4_residue_time.png",
                     "methods_comparison.png"]
    for path in paths:
        assert path.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
        assert path.stat().st_size > 10_000
