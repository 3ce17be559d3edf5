"""One figure module (#11 item 2): the PDF's SVG and ``replicate``'s PNG files are drawn by the
same functions of :mod:`app.reports.figures`."""

from __future__ import annotations

import pytest

from app import plots
from app.analysis.iso15066 import get_region
from app.campaigns import RunSpec, run_campaign
from app.core.params import PlantParams
from app.reports import figures

CV = {
    "n_splits": 5,
    "split": "shuffled k-fold",
    "curve_iterations": [1, 2, 3, 4],
    "curve_mse_deg2_s2": [4.0, 1.0, 0.5, 0.4],
}
MAGIC = {"png": b"\x89PNG\r\n\x1a\n", "pdf": b"%PDF", "svg": b"<?xml"}


@pytest.mark.parametrize("fmt", figures.FORMATS)
def test_every_figure_function_speaks_every_format(fmt):
    data = figures.cv_curve_svg(CV, fmt=fmt)
    assert data.startswith(MAGIC[fmt]), data[:20]


def test_an_unknown_format_is_refused():
    with pytest.raises(ValueError, match="figure format must be one of"):
        figures.cv_curve_svg(CV, fmt="gif")
    with pytest.raises(ValueError, match="a figure file ends in one of"):
        plots._fmt("fig.jpg")


@pytest.fixture(scope="module")
def campaign():
    specs = [RunSpec(8.0, d, c, 0) for c in (False, True) for d in (0.0, 90.0)]
    specs += [RunSpec(8.0, 0.0, False, 1)]
    return run_campaign(specs, PlantParams(), seed=3, hold_s=1.0, predictor=lambda t, q, i: q * 0)


def test_replicates_files_are_the_report_figures(campaign, tmp_path):
    traces = plots.campaign_traces(campaign, drifts=(0.0, 90.0))
    # repetition 0 of each drift, compensation off and on; repetition 1 left out
    assert sorted((t.drift_ma_s, t.compensation) for t in traces) == [
        (0.0, False),
        (0.0, True),
        (90.0, False),
        (90.0, True),
    ]
    assert all(t.v_meas_deg_s.max() > 1.0 for t in traces)  # degrees at the edge, not rad
    png = plots.plot_fig9(campaign, tmp_path / "fig9.png", drifts=(0.0, 90.0))
    assert png.read_bytes().startswith(MAGIC["png"])
    svg = plots.plot_fig9(campaign, tmp_path / "fig9.svg", drifts=(0.0, 90.0))
    # the SVG file is byte for byte what the PDF embeds for the same traces
    assert svg.read_bytes() == figures.fig9_svg(traces, get_region("lower_arm_wrist"))
    rows = [
        {
            "drift_ma_s": d,
            "compensation": c,
            "force_mean_n": 40.0 + d / 10,
            "force_sd_n": 1.0,
            "deformation_mean_mm": 8.0,
            "deformation_sd_mm": 0.2,
        }
        for c in (False, True)
        for d in (0.0, 90.0)
    ]
    assert plots.plot_fig10(rows, tmp_path / "f10.png").read_bytes().startswith(MAGIC["png"])
