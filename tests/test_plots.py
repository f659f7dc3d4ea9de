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
    import matplotlib.image
    for path in paths:
        image = matplotlib.image.imread(path)  # decodes: a real PNG
        assert image.ndim == 3 and image.shape[0] >= 300 and image.shape[1] >= 400, path.name
        rgb = image[..., :3]
        # drawn on: well beyond the axes' frame, and in more than black and white
        not_white = (rgb < 0.95).any(axis=2).mean()
        coloured = (rgb.max(axis=2) - rgb.min(axis=2) > 0.2).mean()
        assert not_white > 0.02 and coloured > 0.002, (path.name, not_white, coloured)
