"""One vocabulary (#14 item 3): the run page's charts, the PDF's run figure and the mismatch
page name the same channels with the same words, and no surface calls two different currents
"raw"."""

from __future__ import annotations

import re
from pathlib import Path

import pytest

from app.analysis.iso15066 import get_region
from app.campaigns import RunSpec, run_campaign
from app.core.params import PlantParams
from app.reports import figures
from app.reports.data import Trace
from app.services.mismatch_view import CHANNEL_LABELS as MISMATCH_LABELS
from app.vocabulary import CHANNELS, MISMATCH_CHANNELS, label
from app.web.pages.common import CHANNEL_LABELS

CHARTS_JS = Path(__file__).resolve().parents[1] / "static" / "js" / "charts.js"


@pytest.fixture(scope="module")
def trace() -> Trace:
    res = run_campaign([RunSpec(8.0, 60.0, False, 0)], PlantParams(), seed=4, hold_s=1.0)
    rec, m = res.recordings[0], res.metrics[0]
    return Trace.of_recording(
        rec,
        run_id=1,
        speed_deg_s=8.0,
        drift_ma_s=60.0,
        compensation=False,
        stop_current_a=1.75,
        stop_signal="measured",
        stop_time_s=rec.stop_time_s,
        contact_time_s=m.contact_time_s,
    )


def test_the_pdfs_run_figure_and_the_web_charts_use_the_same_words(trace):
    fig = figures.run_traces_svg.__wrapped__(trace, get_region("lower_arm_wrist"), 0.5)
    legends = {
        t.get_text() for ax in fig.axes if ax.get_legend() for t in ax.get_legend().get_texts()
    }
    plotted = [
        "robot.actual_current_0",
        "controller.current_meas_a",
        "controller.current_filtered_a",
        "controller.v_cmd_deg_s",
        "robot.actual_qd_0",
        "derived.force_n",
        "derived.deformation_mm",
    ]
    for channel in plotted:
        assert label(channel) in legends, channel
        assert CHANNEL_LABELS[channel] == label(channel)  # the web's legends


def test_the_run_charts_take_every_legend_from_the_vocabulary():
    js = CHARTS_JS.read_text()
    block = js[js.index("function runCharts(cfg)") : js.index("var jobs = []")]
    channels = re.findall(r'channel: "([^"]+)"', block)
    assert channels and set(channels) <= set(CHANNELS)
    assert "name:" not in block  # no legend word of its own
    assert "as read" not in js and "(raw)" not in js


def test_no_two_currents_share_a_name_and_none_is_raw():
    currents = [c for c in CHANNELS if "current" in c]
    labels = [label(c) for c in currents]
    assert len(set(labels)) == len(labels) == 3
    assert not any("raw" in x for x in labels)
    # the mismatch analysis fits the robot's own current: it says so in the same words
    assert MISMATCH_LABELS is MISMATCH_CHANNELS
    assert MISMATCH_CHANNELS["current"] == label("robot.actual_current_0")
    with pytest.raises(KeyError, match="no vocabulary entry for channel 'x'"):
        label("x")


def test_the_api_speaks_the_same_words(web_client) -> None:
    """The series listing names each channel with the vocabulary's label and meaning, and the
    OpenAPI describes the ``channel`` parameter with every channel's words and SI unit."""
    from tests.auth_helpers import sign_in

    sign_in(web_client)
    body = {"name": "v", "preset": "custom", "speeds_deg_s": [8.0], "drifts_ma_s": [0.0],
            "repetitions": 1, "hold_s": 1.0}  # fmt: skip
    cid = web_client.post("/api/v1/campaigns", json=body).json()["id"]
    rid = web_client.get(f"/api/v1/campaigns/{cid}/runs").json()["items"][0]["id"]
    listed = {s["channel"]: s for s in web_client.get(f"/api/v1/runs/{rid}/series").json()}
    assert {"derived.force_n", "controller.current_meas_a"} <= set(listed)
    for name, s in listed.items():
        words = CHANNELS.get(name)
        assert (s["label"], s["meaning"]) == (
            (words.label, words.meaning) if words else (None, None)
        )
    doc = web_client.get("/openapi.json").json()
    param = next(
        p
        for p in doc["paths"]["/api/v1/runs/{run_id}/series/{channel}"]["get"]["parameters"]
        if p["name"] == "channel"
    )
    for name, c in CHANNELS.items():
        assert f"`{name}` — {c.label} ({c.unit_si})" in param["description"]
