"""Campaign against campaign (#14 item 1, in part): per condition the forces side by side, the
difference and Welch's test of it; the API and the page show the same."""

from __future__ import annotations

import numpy as np
import pytest
from scipy import stats

from app.analysis.compare import compare_conditions, welch
from tests.auth_helpers import sign_in


def _row(speed, drift, comp, forces, verdict="pass"):
    f = np.asarray(forces, float)
    return {
        "speed_deg_s": speed,
        "drift_ma_s": drift,
        "compensation": comp,
        "n_runs": int(f.size),
        "force_mean_n": float(f.mean()) if f.size else None,
        "force_sd_n": float(f.std(ddof=1)) if f.size > 1 else 0.0,
        "verdict": verdict,
        "quasi_static_margin_min_n": 160.0 - float(f.max()) if f.size else None,
    }


def test_welch_from_the_table_equals_scipy_on_the_runs():
    rng = np.random.default_rng(5)
    fa, fb = 47 + rng.normal(0, 1.5, 6), 52 + rng.normal(0, 3.0, 4)
    (row,) = compare_conditions([_row(4, 30, False, fa)], [_row(4, 30, False, fb)])
    ref = stats.ttest_ind(fb, fa, equal_var=False)
    assert row["test"] == "welch"
    assert row["difference_n"] == pytest.approx(fb.mean() - fa.mean())
    assert row["t"] == pytest.approx(ref.statistic) and row["p_value"] == pytest.approx(ref.pvalue)
    assert row["significant"] == (ref.pvalue < 0.05)
    assert row["dof"] == pytest.approx(ref.df)


def test_significance_and_what_cannot_be_tested():
    a = [
        _row(4, 0, False, [47.0, 47.2, 46.9]),
        _row(4, 90, False, [60.0, 61.0, 59.5]),
        _row(4, 30, False, [50.0]),
        _row(4, 60, False, []),
        _row(7, 0, False, [80.0, 81.0]),
    ]
    b = [
        _row(4, 0, False, [47.1, 46.8, 47.0]),  # the same cell: no difference
        _row(4, 90, False, [75.0, 76.0, 74.0]),  # far higher: significant
        _row(4, 30, False, [51.0, 52.0]),  # one run on A: not testable
        _row(4, 60, False, [55.0, 56.0]),  # every run of A invalid
        _row(4, 0, True, [46.0, 47.0]),  # only in B
    ]
    rows = {
        (r["speed_deg_s"], r["drift_ma_s"], r["compensation"]): r for r in compare_conditions(a, b)
    }
    assert rows[(4, 0, False)]["significant"] is False
    assert rows[(4, 90, False)]["significant"] is True
    assert rows[(4, 90, False)]["difference_n"] == pytest.approx(15.0, abs=0.5)
    assert rows[(4, 30, False)]["significant"] is None
    assert "fewer than 2 runs" in rows[(4, 30, False)]["test"]
    assert rows[(4, 30, False)]["difference_n"] == pytest.approx(1.5)
    assert "invalid" in rows[(4, 60, False)]["test"]
    assert rows[(7, 0, False)]["b"] is None and "one campaign only" in rows[(7, 0, False)]["test"]
    assert rows[(4, 0, True)]["a"] is None
    # ordered: compensation off first, then by speed and drift
    keys = [
        (r["compensation"], r["speed_deg_s"], r["drift_ma_s"]) for r in compare_conditions(a, b)
    ]
    assert keys == sorted(keys)
    assert welch(1.0, 0.0, 3, 2.0, 0.0, 3) is None  # no scatter: no uncertainty, no call


SHORT = {"preset": "custom", "speeds_deg_s": [8.0], "hold_s": 1.0, "repetitions": 2}


def test_the_api_and_the_page_compare_two_campaigns(web_client):
    client = web_client
    sign_in(client)
    ids = []
    for name, drifts in (("last month", [0.0, 60.0]), ("this week", [0.0, 60.0, 120.0])):
        r = client.post("/api/v1/campaigns", json={"name": name, **SHORT, "drifts_ma_s": drifts})
        assert r.status_code == 201 and r.json()["status"] == "done", r.text
        ids.append(r.json()["id"])
    a, b = ids
    r = client.get("/api/v1/compare/campaigns", params={"a": a, "b": b})
    assert r.status_code == 200, r.text
    cmp = r.json()
    assert cmp["a"]["campaign_id"] == a and cmp["b"]["name"] == "this week"
    assert cmp["same_body_region"] is True
    rows = cmp["conditions"]
    assert [(r["drift_ma_s"], r["test"] == "welch") for r in rows] == [
        (0.0, True),
        (60.0, True),
        (120.0, False),  # in B only
    ]
    va = client.get(f"/api/v1/campaigns/{a}/verdicts").json()["conditions"]
    assert rows[0]["a"]["force_mean_n"] == va[0]["force_mean_n"]
    assert rows[1]["difference_n"] == pytest.approx(
        rows[1]["b"]["force_mean_n"] - rows[1]["a"]["force_mean_n"]
    )
    page = client.get("/compare/campaigns", params={"a": a, "b": b})
    assert page.status_code == 200
    table = page.text[page.text.index('id="compare-table"') :]
    table = table[: table.index("</table>")]
    assert table.count("<tr data-significant") == 3 and "one campaign only" in table
    assert f'href="/compare/campaigns?a={a}"' in client.get(f"/campaigns/{a}/summary").text
    # bad and unknown ids
    assert client.get("/api/v1/compare/campaigns", params={"a": a}).status_code == 422
    assert client.get("/api/v1/compare/campaigns", params={"a": a, "b": 999}).status_code == 404
    assert client.get("/compare/campaigns", params={"a": "x", "b": b}).status_code == 422
    assert client.get("/compare/campaigns").status_code == 200  # the form alone


def test_runs_of_two_campaigns_overlaid_at_contact_and_at_stop(web_client):
    client = web_client
    sign_in(client)
    ids = []
    for name in ("A", "B"):
        r = client.post(
            "/api/v1/campaigns", json={"name": name, **SHORT, "drifts_ma_s": [0.0, 90.0]}
        )
        ids.append(r.json()["id"])
    runs_a = client.get(f"/api/v1/campaigns/{ids[0]}/runs").json()["items"]
    runs_b = client.get(f"/api/v1/campaigns/{ids[1]}/runs").json()["items"]
    chosen = [runs_a[0]["id"], runs_b[-1]["id"]]
    q = ",".join(map(str, chosen))
    r = client.get("/api/v1/compare/runs", params={"ids": q, "align": "contact"})
    assert r.status_code == 200, r.text
    ov = r.json()
    assert [x["run_id"] for x in ov["runs"]] == chosen and ov["unaligned"] == []
    assert {x["campaign_id"] for x in ov["runs"]} == set(ids)
    for run in ov["runs"]:
        contact = next(x for x in runs_a + runs_b if x["id"] == run["run_id"])["metrics"][
            "contact_time_s"
        ]
        assert run["t_ref_s"] == pytest.approx(contact)
        f = run["channels"]["force"]
        t = np.array(f["t_s"])
        y = np.array([np.nan if v is None else v for v in f["values"]])
        assert np.nanmax(y[t < -0.2]) < 2.0 < np.nanmax(y[t > 0.5])  # contact at time zero
        pos = [v for v in run["channels"]["position"]["values"] if v is not None]
        assert max(pos) > 5.0  # degrees, not radians
    assert ov["labels"]["current"] == "measured current (drift injected)"
    stop = client.get("/api/v1/compare/runs", params={"ids": q, "align": "stop"}).json()
    assert [x["t_ref_s"] for x in stop["runs"]] == pytest.approx(
        [next(x for x in runs_a + runs_b if x["id"] == i)["stop_time_s"] for i in chosen]
    )
    # a run with nothing to align on is listed, not drawn at a made-up time
    fresh = client.post(
        "/api/v1/campaigns", json={"name": "C", **SHORT, "drifts_ma_s": [0.0], "queue": False}
    ).json()
    not_run = client.get(f"/api/v1/campaigns/{fresh['id']}/runs").json()["items"][0]["id"]
    mixed = client.get(
        "/api/v1/compare/runs", params={"ids": f"{chosen[0]},{not_run}", "align": "stop"}
    )
    assert [u["run_id"] for u in mixed.json()["unaligned"]] == [not_run]
    # the page draws the same overlay; bad requests are 422 naming the parameter, unknown 404
    page = client.get("/compare/runs", params={"ids": q, "align": "contact"})
    assert page.status_code == 200 and 'id="overlay-config"' in page.text
    assert '"fn": "overlay"' in page.text
    for bad, field in (("x,2", "ids"), (",".join(str(i) for i in range(1, 11)), "ids")):
        r = client.get("/api/v1/compare/runs", params={"ids": bad})
        assert r.status_code == 422 and field in r.json()["detail"], r.text
    r = client.get("/api/v1/compare/runs", params={"ids": q, "align": "middle"})
    assert r.status_code == 422 and "query.align" in r.json()["detail"]
    assert client.get("/api/v1/compare/runs", params={"ids": "99999"}).status_code == 404
    assert client.get("/compare/runs", params={"ids": "x"}).status_code == 422
    detail = client.get(f"/campaigns/{ids[0]}").text
    assert 'id="overlay-link"' in detail


def test_the_campaign_report_prints_the_comparison_when_asked(web_client):
    import io

    import pypdf

    client = web_client
    sign_in(client)
    ids = [
        client.post(
            "/api/v1/campaigns", json={"name": n, **SHORT, "drifts_ma_s": [0.0, 60.0]}
        ).json()["id"]
        for n in ("reference", "candidate")
    ]
    a, b = ids
    plain = client.get(f"/api/v1/campaigns/{b}/report.pdf")
    both = client.get(f"/api/v1/campaigns/{b}/report.pdf", params={"compare_with": a})
    assert both.status_code == 200 and both.headers["content-type"] == "application/pdf"

    def outline(r):
        reader = pypdf.PdfReader(io.BytesIO(r.content))
        titles = [o.title for o in reader.outline if not isinstance(o, list)]
        return reader, titles

    _, plain_titles = outline(plain)
    reader, titles = outline(both)
    assert f"9 Comparison with campaign {a}" in titles and len(titles) == len(plain_titles) + 1
    assert titles[-2:] == ["10 Data integrity", "11 Sign-off"]
    text = "\n".join(p.extract_text() for p in reader.pages)
    start = text.rindex(f"9 Comparison with campaign {a}\n")  # the heading, not the contents
    section = text[start : text.rindex("10 Data integrity")]
    cmp = client.get("/api/v1/compare/campaigns", params={"a": a, "b": b}).json()
    assert cmp["a"]["force_limit_n"] == cmp["b"]["force_limit_n"] == 160.0
    assert "quasi-static limit 160 N" in cmp["b"]["force_limit_label"]
    assert "black dashed: the body region's quasi-static force limit" in section
    for row in cmp["conditions"]:
        assert f"{row['a']['force_mean_n']:.1f} ±" in section
        assert f"{row['difference_n']:.1f}" in section
    assert "B − A" in section
    assert "Comparison: steady-state force" in section
    # the comparison is part of the sealed results: the document id changes with it
    assert both.headers["X-Document-Id"] != plain.headers["X-Document-Id"]
    missing = client.get(f"/api/v1/campaigns/{b}/report.pdf", params={"compare_with": 999})
    assert missing.status_code == 404
    page = client.get("/compare/campaigns", params={"a": a, "b": b}).text
    assert f'href="/api/v1/campaigns/{b}/report.pdf?compare_with={a}"' in page


def test_the_campaign_report_prints_overlaid_runs_when_asked(web_client):
    """``report.pdf?overlay_runs=&overlay_align=`` adds a section: the runs (of this and another
    campaign) with each one's time zero, the region limit on the force panel, and the figure;
    the overlay page links to it; bad parameters are 422 naming them, nothing half-made."""
    import io
    import json

    import pypdf

    client = web_client
    sign_in(client)
    ids = [
        client.post(
            "/api/v1/campaigns", json={"name": n, **SHORT, "drifts_ma_s": [0.0, 90.0]}
        ).json()["id"]
        for n in ("this week", "last month")
    ]
    runs = [r for cid in ids for r in client.get(f"/api/v1/campaigns/{cid}/runs").json()["items"]]
    chosen = [runs[0]["id"], runs[1]["id"], runs[-1]["id"]]
    q = ",".join(map(str, chosen))
    ov = client.get("/api/v1/compare/runs", params={"ids": q, "align": "stop"}).json()
    from app.analysis.iso15066 import get_region

    forearm = get_region("lower_arm_wrist")
    assert ov["force_limits"] == [
        {
            "body_region": "lower_arm_wrist",
            "label": f"{forearm.name} quasi-static limit 160 N",
            "force_n": 160.0,
        }
    ]
    r = client.get(
        f"/api/v1/campaigns/{ids[0]}/report.pdf",
        params={"overlay_runs": q, "overlay_align": "stop"},
    )
    assert r.status_code == 200 and r.headers["content-type"] == "application/pdf"
    reader = pypdf.PdfReader(io.BytesIO(r.content))
    titles = [o.title for o in reader.outline if not isinstance(o, list)]
    assert "9 Overlaid runs" in titles and titles[-2:] == ["10 Data integrity", "11 Sign-off"]
    text = "\n".join(p.extract_text() for p in reader.pages)
    section = text[text.rindex("9 Overlaid runs\n") : text.rindex("10 Data integrity")]
    for run in ov["runs"]:
        assert f"{run['t_ref_s']:.3f}" in section
        assert run["campaign_name"] in section
    assert f"Runs {', '.join(map(str, chosen))} overlaid" in section
    # the overlay is sealed in the results attachment (no traces: those are hashed series)
    blob = json.loads(reader.attachments["results.json"][0])
    assert [x["run_id"] for x in blob["overlay"]["runs"]] == chosen
    assert "channels" not in blob["overlay"]["runs"][0]
    for params, field in (
        ({"overlay_runs": "3,x"}, "query.overlay_runs"),
        ({"overlay_runs": f"{chosen[0]},99999"}, "query.overlay_runs"),  # no such run
        ({"overlay_runs": q, "overlay_align": "middle"}, "query.overlay_align"),
    ):
        bad = client.get(f"/api/v1/campaigns/{ids[0]}/report.pdf", params=params)
        assert bad.status_code == 422 and field in bad.json()["detail"], bad.text
    page = client.get("/compare/runs", params={"ids": q, "align": "stop"}).text
    expected = f"/api/v1/campaigns/{runs[0]['campaign_id']}/report.pdf?overlay_runs="
    assert 'id="overlay-pdf"' in page and expected in page
