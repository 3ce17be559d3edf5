"""One figure module (#11 item 2): the PDF's SVG, ``replicate``'s PNG files and the API's Plotly
JSON are drawn by the same functions of :mod:`app.reports.figures`."""

from __future__ import annotations

import json

import numpy as np
import plotly.graph_objects as go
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
MAGIC = {"png": b"\x89PNG\r\n\x1a\n", "pdf": b"%PDF", "svg": b"<?xml", "plotly": b'{"data":'}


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


ROWS = [
    {
        "speed_deg_s": 8.0,
        "drift_ma_s": d,
        "compensation": c,
        "force_mean_n": 40.0 + d / (3 if c else 1),
        "force_sd_n": 1.0 + d / 90,
        "deformation_mean_mm": 8.0 + d / 30,
        "deformation_sd_mm": 0.2,
    }
    for c in (False, True)
    for d in (0.0, 30.0, 90.0)
]


def _plotly(data: bytes) -> dict:
    fig = json.loads(data)
    go.Figure(fig)  # plotly's own schema validation: raises on any unknown or bad property
    return fig


def test_fig10_as_plotly_json_is_the_drawn_figure():
    region = get_region("lower_arm_wrist")
    fig = _plotly(figures.fig10_svg(ROWS, region, fmt="plotly"))
    by_name = {}
    for t in fig["data"]:
        by_name.setdefault(t["name"], []).append(t)
    # one error-bar trace per mode and panel, with the drawn means and SDs
    off_f, off_d = by_name["compensation off"]
    assert off_f["x"] == [0.0, 30.0, 90.0] and off_f["y"] == [40.0, 70.0, 130.0]
    assert np.allclose(off_f["error_y"]["array"], [1.0, 1.0 + 1 / 3, 2.0])
    assert (off_f["xaxis"], off_f["yaxis"], off_d["xaxis"]) == ("x", "y", "x2")
    assert off_d["y"] == [8.0, 9.0, 11.0] and off_f["marker"]["symbol"] == "circle"
    # one legend entry per name: the second panel's trace is in the first one's group
    assert (off_f["showlegend"], off_d["showlegend"]) == (True, False)
    assert off_f["legendgroup"] == off_d["legendgroup"] == "compensation off"
    on_f = by_name["compensation on"][0]
    assert on_f["y"] == [40.0, 50.0, 70.0] and on_f["marker"]["symbol"] == "square"
    # the limit line (130 + 2 ≥ 0.6 × 160): across the drawn x range at 160 N, dashed
    (limit,) = by_name["limit 160 N"]
    assert limit["y"] == pytest.approx([160.0, 160.0])
    assert limit["x"] == pytest.approx(fig["layout"]["xaxis"]["range"])
    assert limit["line"]["dash"] == "dash"
    lay = fig["layout"]
    assert lay["yaxis"]["title"]["text"] == "steady-state force (N)"
    assert lay["xaxis2"]["title"]["text"] == "injected current drift rate (mA/s)"
    assert lay["xaxis"]["domain"][1] <= lay["xaxis2"]["domain"][0]  # side by side
    titles = [a["text"] for a in lay["annotations"]]
    assert "<b>Steady-state force (quasi-static limit 160 N)</b>" in titles


def test_a_log_axis_and_a_band_and_proxy_legend_entries_survive():
    cv = _plotly(figures.cv_curve_svg(CV, fmt="plotly"))
    assert cv["layout"]["yaxis"]["type"] == "log"
    lo, hi = cv["layout"]["yaxis"]["range"]
    assert lo < np.log10(0.4) and hi > np.log10(4.0)  # log10 of the drawn limits
    assert [t["y"] for t in cv["data"]] == [[4.0, 1.0, 0.5, 0.4]]

    pts = [
        {"force_n": f, "current_a": 0.5 + 0.005 * f + e, "drift_ma_s": d, "run_id": i}
        for i, (f, e, d) in enumerate(
            [(40, 0.01, 0), (45, -0.01, 0), (60, 0.0, 30), (66, 0.02, 30), (90, -0.02, 90)]
        )
    ]
    result = {
        "points": pts,
        "slope_a_per_n": 0.005,
        "intercept_a": 0.5,
        "limit_n": 160.0,
        "r2": 0.97,
        "confidence": 0.95,
        "i_ss0_a": 0.7,
        "current_at_limit_a": 1.3,
        "conservative_current_at_limit_a": 1.2,
    }
    ad = _plotly(figures.allowable_drift_svg(result, fmt="plotly"))
    band = [t for t in ad["data"] if t.get("fill") == "toself"]
    assert len(band) == 1 and band[0]["name"] == "95 % prediction band"
    assert band[0]["fillcolor"].startswith("rgba(") and band[0]["fillcolor"].endswith(",0.12)")
    # the band brackets the fit line at its middle
    fit = next(t for t in ad["data"] if t["name"].startswith("fit I = "))
    mid = fit["x"][100], fit["y"][100]
    inside = [y for x, y in zip(band[0]["x"], band[0]["y"], strict=True) if abs(x - mid[0]) < 1]
    assert min(inside) < mid[1] < max(inside)
    runs30 = next(t for t in ad["data"] if t["name"] == "runs at 30 mA/s")
    assert runs30["mode"] == "markers" and runs30["x"] == [60.0, 66.0]
    assert any(t["name"] == "I_ss(0) = 0.700 A" and t["y"] == [0.7, 0.7] for t in ad["data"])

    # Fig. 9's legend is a figure legend of proxy entries: they come as legend-only traces
    rows9 = figures.fig9_svg([], get_region("lower_arm_wrist"), fmt="plotly")
    names = {t["name"] for t in _plotly(rows9)["data"] if t["showlegend"]}
    assert {"stop threshold", "stop command"} <= names


def test_a_campaigns_figures_over_the_api_in_every_format(web_client):
    from tests.auth_helpers import sign_in

    client = web_client
    sign_in(client)
    body = {"name": "f", "preset": "custom", "speeds_deg_s": [8.0], "drifts_ma_s": [0.0, 60.0],
            "repetitions": 2, "hold_s": 1.0, "queue": True}  # fmt: skip
    cid = client.post("/api/v1/campaigns", json=body).json()["id"]
    assert client.get(f"/api/v1/campaigns/{cid}").json()["status"] == "done"
    for name in ("fig10", "allowable-drift", "fig9"):
        for fmt in figures.FORMATS:
            r = client.get(f"/api/v1/campaigns/{cid}/figures/{name}", params={"format": fmt})
            assert r.status_code == 200, (name, fmt, r.text[:300])
            assert r.headers["content-type"].startswith(figures.MEDIA_TYPES[fmt])
            assert r.content.startswith(MAGIC[fmt]), (name, fmt)
    fig = _plotly(client.get(f"/api/v1/campaigns/{cid}/figures/fig10?format=plotly").content)
    # the drawn means are the campaign's condition table
    rows = client.get(f"/api/v1/campaigns/{cid}/verdicts").json()["conditions"]
    means = sorted(r["force_mean_n"] for r in rows)
    off = next(t for t in fig["data"] if t["name"] == "compensation off")
    assert len(means) == 2 and sorted(off["y"]) == pytest.approx(means)
    page = client.get(f"/campaigns/{cid}/summary").text  # it links every format
    assert all(f"/figures/fig10?format={f}" in page for f in figures.FORMATS)
    bad = client.get(f"/api/v1/campaigns/{cid}/figures/fig10", params={"format": "gif"})
    assert bad.status_code == 422 and "format" in bad.text
    assert client.get(f"/api/v1/campaigns/{cid}/figures/fig11").status_code == 422
    assert client.get("/api/v1/campaigns/999999/figures/fig10").status_code == 404
    empty = client.post("/api/v1/campaigns", json={**body, "queue": False}).json()["id"]
    r = client.get(f"/api/v1/campaigns/{empty}/figures/fig10")
    assert r.status_code == 409 and r.json()["type"].endswith("no-figure-data")
