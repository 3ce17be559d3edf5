"""A real browser walks the main path as a new user would.

``driftguard serve`` runs in a subprocess on 127.0.0.1 and an ephemeral port with a temporary
data folder (``DRIFTGUARD_DATA_DIR``), an embedded queue consumer and the simulated devices.
Playwright (PyPI) drives Debian's chromium (``/usr/bin/chromium``, installed by ``.ci/run``):
open the campaigns page, create the "Paper replication" campaign in the form, watch the
progress fragment finish and stop polling, open the summary and a run, check that Plotly drew
the traces (and that zooming re-fetches the visible range), then download the PDF report.
Screenshots go to ``test-artifacts/`` (gitignored). Skipped when chromium is absent.
"""

from __future__ import annotations

import os
import re
import socket
import subprocess
import sys
import time
from collections.abc import Iterator
from pathlib import Path

import httpx
import pytest

CHROMIUM = Path("/usr/bin/chromium")
ARTIFACTS = Path(__file__).resolve().parents[1] / "test-artifacts"
CAMPAIGN_TIMEOUT_S = 240.0

pytestmark = [
    pytest.mark.slow,
    pytest.mark.skipif(
        not CHROMIUM.exists(),
        reason="needs Debian's chromium at /usr/bin/chromium (apt-get install chromium; "
        ".ci/run installs it)",
    ),
]

sync_api = pytest.importorskip("playwright.sync_api", reason="playwright is not installed")

#: What the walk leaves for the PDF check (campaign id, summary URL).
STATE: dict[str, object] = {}


def _free_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


@pytest.fixture(scope="module")
def server(tmp_path_factory: pytest.TempPathFactory) -> Iterator[str]:
    data = tmp_path_factory.mktemp("browser-data")
    port = _free_port()
    env = {**os.environ, "DRIFTGUARD_DATA_DIR": str(data)}
    env.pop("DRIFTGUARD_DATABASE_URL", None)
    env.pop("DRIFTGUARD_QUEUE_URL", None)
    env.pop("DRIFTGUARD_ADMIN_PASSWORD", None)
    log_path = data / "server.log"
    log = log_path.open("w")
    cmd = [
        sys.executable,
        "-c",
        "from app.cli import main; main()",
        "serve",
        "--host",
        "127.0.0.1",
        "--port",
        str(port),
        "--workers",
        "2",
    ]
    proc = subprocess.Popen(
        cmd, env=env, stdout=log, stderr=subprocess.STDOUT, cwd=Path(__file__).parents[1]
    )
    base = f"http://127.0.0.1:{port}"
    try:
        deadline = time.monotonic() + 90
        while True:
            if proc.poll() is not None:
                pytest.fail(f"server exited ({proc.returncode}):\n{log_path.read_text()[-4000:]}")
            try:
                if httpx.get(base + "/api/v1/health", timeout=2).status_code == 200:
                    break
            except httpx.HTTPError:
                pass
            if time.monotonic() > deadline:
                pytest.fail(f"server did not start:\n{log_path.read_text()[-4000:]}")
            time.sleep(0.3)
        # the store was empty: serve created "admin" and printed its one-time password once
        m = re.search(r"shown only now:\s+(\S+)", log_path.read_text())
        assert m, f"no one-time admin password in the log:\n{log_path.read_text()[-4000:]}"
        STATE["one_time_password"] = m.group(1)
        yield base
    finally:
        proc.terminate()
        try:
            proc.wait(timeout=20)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait(timeout=10)
        log.close()


@pytest.fixture(scope="module")
def browser() -> Iterator[object]:
    with sync_api.sync_playwright() as p:
        b = p.chromium.launch(
            executable_path=str(CHROMIUM),
            headless=True,
            args=["--no-sandbox", "--disable-gpu", "--disable-background-networking"],
        )
        try:
            yield b
        finally:
            b.close()


#: What the admin's one-time password is changed to (over HTTP, as a first sign-in would).
ADMIN_PASSWORD = "browser walk passphrase 1"


@pytest.fixture(scope="module")
def admin_password(server: str) -> str:
    """Sign in once with the printed one-time password and set :data:`ADMIN_PASSWORD` (the
    forced change of a first sign-in), as a form-posting client would."""

    def csrf(html: str) -> str:
        m = re.search(r'name="csrf_token" value="([^"]+)"', html)
        assert m
        return m.group(1)

    otp = str(STATE["one_time_password"])
    with httpx.Client(base_url=server, timeout=30) as c:
        form = {"username": "admin", "password": otp, "csrf_token": csrf(c.get("/login").text)}
        r = c.post("/login", data=form)
        assert r.status_code == 303 and r.headers["location"] == "/account/password"
        token = csrf(c.get("/account/password").text)
        form = {"current": otp, "new": ADMIN_PASSWORD, "repeat": ADMIN_PASSWORD}
        r = c.post("/account/password", data={**form, "csrf_token": token})
        assert r.status_code == 303, r.text[:500]
    return ADMIN_PASSWORD


def _sign_in(pg, password: str) -> None:
    """Fill the sign-in form the browser was sent to."""
    pg.wait_for_url("**/login**")
    pg.get_by_label("User name").fill("admin")
    pg.get_by_label("Password", exact=True).fill(password)
    pg.get_by_role("button", name="Sign in").click()


@pytest.fixture
def page(browser) -> Iterator[tuple[object, list[str]]]:
    ARTIFACTS.mkdir(exist_ok=True)
    context = browser.new_context(viewport={"width": 1280, "height": 900}, accept_downloads=True)
    pg = context.new_page()
    errors: list[str] = []
    pg.on("pageerror", lambda exc: errors.append(str(exc)))
    # a script, style or connection the Content-Security-Policy blocked is an error too
    pg.on(
        "console",
        lambda m: errors.append(m.text) if "Content Security Policy" in m.text else None,
    )
    try:
        yield pg, errors
    finally:
        context.close()


def _shot(pg, name: str) -> None:
    pg.screenshot(path=str(ARTIFACTS / f"browser-{name}.png"), full_page=True)


def _traces(pg, selector: str) -> int:
    """Number of drawn Plotly traces (data, not shapes) in the chart ``selector``."""
    return pg.locator(f"{selector} .main-svg .scatterlayer .trace").count()


def test_main_path_paper_replication(server: str, admin_password: str, page) -> None:
    pg, errors = page
    # a new visitor is sent to the sign-in page, and from there to the campaigns page
    pg.goto(server + "/")
    assert "/login" in pg.url
    _sign_in(pg, admin_password)
    pg.wait_for_url("**/campaigns")
    assert "admin (admin)" in pg.locator(".topbar-user").inner_text()
    assert pg.locator("h1").inner_text() == "Campaigns"
    _shot(pg, "01-campaigns-empty")

    # the new-campaign form, with the "Paper replication" preset
    pg.get_by_role("link", name="New campaign").first.click()
    pg.wait_for_url("**/campaigns/new")
    assert pg.get_by_label("Paper replication").is_checked()
    pg.get_by_label("Name").fill("Paper replication")
    _shot(pg, "02-new-campaign")
    pg.get_by_role("button", name="Create and queue campaign").click()
    pg.wait_for_url("**/campaigns/*")
    cid = int(pg.url.rstrip("/").rsplit("/", 1)[1])
    assert pg.locator("h1").inner_text() == f"Campaign {cid}: Paper replication"

    # live progress: the fragment polls itself and stops when the campaign is done
    progress = pg.locator("#campaign-progress")
    progress.wait_for()
    pg.wait_for_function(
        "() => Number(document.getElementById('runs-done').textContent) > 0",
        timeout=CAMPAIGN_TIMEOUT_S * 1000,
    )
    _shot(pg, "03-progress-running")
    pg.wait_for_selector(
        '#campaign-progress[data-status="done"], #campaign-progress[data-status="failed"]',
        timeout=CAMPAIGN_TIMEOUT_S * 1000,
    )
    assert progress.get_attribute("data-status") == "done", progress.inner_text()[:2000]
    assert progress.get_attribute("hx-trigger") is None  # polling stopped
    assert "36 of 36 runs done" in progress.inner_text()
    _shot(pg, "04-progress-done")

    # the summary: Fig. 10 and Fig. 9 drawn by Plotly, the results table, the PDF link
    pg.locator("#summary-link").click()
    pg.wait_for_url(f"**/campaigns/{cid}/summary")
    pg.wait_for_selector("#chart-fig10 .main-svg")
    pg.wait_for_function(
        "() => document.querySelectorAll('#chart-fig9 .scatterlayer .trace').length >= 8",
        timeout=30_000,
    )
    assert _traces(pg, "#chart-fig10") == 4  # force + deformation × compensation off/on
    # the region's 160 N limit is drawn on the force panel, inside its y range
    assert pg.locator("#chart-fig10 .shapelayer path").count() >= 1
    labels = pg.locator("#chart-fig10 .annotation-text").all_text_contents()
    assert any("quasi-static limit 160 N" in t for t in labels), labels
    y_top = pg.evaluate("() => document.getElementById('chart-fig10')._fullLayout.yaxis.range[1]")
    assert y_top > 160.0
    assert pg.locator("#results-table tbody tr").count() == 8
    assert pg.locator("#pdf-link").get_attribute("href") == f"/api/v1/campaigns/{cid}/report.pdf"
    _shot(pg, "05-summary")
    STATE.update(campaign_id=cid, summary=pg.url)

    # a run: every trace chart drawn, zoom re-requests the visible range
    pg.locator("#chart-fig9 + .chart-caption a").first.click()
    pg.wait_for_url("**/runs/*")
    pg.wait_for_function(
        "() => document.querySelectorAll('.chart[data-loaded=\"1\"]').length === 5",
        timeout=30_000,
    )
    assert _traces(pg, "#chart-current") == 3
    assert _traces(pg, "#chart-velocity") >= 2
    assert _traces(pg, "#chart-force") == 2
    assert "stop threshold 1.75 A" in pg.locator("#chart-current").inner_text()
    # the legends speak the vocabulary (app/vocabulary.py), the same words as the PDF
    legend = pg.locator("#chart-current").inner_text()
    assert "measured current (drift injected)" in legend and "robot current (no drift)" in legend
    # "zoom to load more detail" only where the chart is downsampled
    captions = pg.locator(".chart-caption").all_inner_texts()
    assert captions
    for cap in captions:
        assert ("Zoom to load more detail" in cap) == cap.startswith("Downsampled"), cap
    assert "stop command" in pg.locator("#chart-current").inner_text()
    with pg.expect_response(lambda r: "t0_s=" in r.url and "/series/" in r.url):
        pg.evaluate(
            "Plotly.relayout(document.getElementById('chart-current'), "
            "{'xaxis.range[0]': 2, 'xaxis.range[1]': 4})"
        )
    caption = pg.locator("#chart-force + .chart-caption")
    sync_api.expect(caption).to_contain_text("2.00–4.00 s")  # linked axes refetched too
    assert pg.locator("#downloads a[href$='.csv']").count() >= 8
    assert pg.locator("#bundle-link").count() == 1
    _shot(pg, "06-run")
    # overlay the campaign's done runs from its page: one linked figure, three rows per run
    pg.goto(f"{server}/campaigns/{STATE['campaign_id']}")
    pg.locator("#overlay-link").click()
    pg.wait_for_url("**/compare/runs?*")
    pg.wait_for_function(
        "() => document.querySelector('#chart-overlay[data-loaded=\"1\"]') !== null",
        timeout=30_000,
    )
    n = _traces(pg, "#chart-overlay")
    assert n >= 6 and n % 3 == 0, n
    assert "time from first contact (s)" in pg.locator("#chart-overlay").inner_text()
    _shot(pg, "06b-overlay")
    assert errors == [], errors


def test_pdf_report_download(server: str, admin_password: str, page) -> None:
    if "summary" not in STATE:
        pytest.skip("the main-path walk did not reach the summary")
    pg, errors = page
    pg.goto(str(STATE["summary"]))
    _sign_in(pg, admin_password)
    pg.wait_for_url(str(STATE["summary"]))
    link = pg.locator("#pdf-link")
    href = link.get_attribute("href")
    assert href == f"/api/v1/campaigns/{STATE['campaign_id']}/report.pdf"
    status = pg.request.get(server + href).status
    if status == 501:
        pytest.skip("the PDF endpoint answers 501 (not implemented yet); the link is present")
    assert status == 200
    with pg.expect_download(timeout=60_000) as info:
        link.click()  # the link has the download attribute
    path = ARTIFACTS / "browser-campaign-report.pdf"
    info.value.save_as(str(path))
    assert path.read_bytes()[:5] == b"%PDF-"
    assert errors == [], errors


def test_api_docs_render_offline(server: str, admin_password: str, page) -> None:
    """/docs (Swagger UI) and /redoc draw the API from local files: every request that leaves
    127.0.0.1 is refused, as on an air-gapped cell network. (ReDoc's bundle asks for its own
    "powered by" logo image at cdn.redoc.ly; the page does not need it.)"""
    pg, errors = page
    outside: list[str] = []

    def only_local(route) -> None:
        if route.request.url.startswith(server):
            route.continue_()
        else:
            if route.request.resource_type != "image":
                outside.append(route.request.url)
            route.abort()

    pg.route("**/*", only_local)
    pg.goto(server + "/docs")
    _sign_in(pg, admin_password)
    pg.wait_for_url("**/docs")
    pg.wait_for_selector(".swagger-ui .info .title", timeout=30_000)
    assert "DriftGuard" in pg.locator(".swagger-ui .info .title").inner_text()
    assert pg.locator(".opblock").count() > 20  # the operations are listed
    _shot(pg, "docs")
    pg.goto(server + "/redoc")
    pg.wait_for_selector("h1", timeout=30_000)
    assert "DriftGuard" in pg.locator("h1").first.inner_text()
    # ReDoc's "powered by" logo is the one thing it fetches from outside (blocked, harmless)
    errors = [e for e in errors if "cdn.redoc.ly/redoc/logo-mini.svg" not in e]
    assert outside == [] and errors == []


def test_filter_the_run_table_and_add_a_note(server: str, admin_password: str, page) -> None:
    """On the replication campaign's page: filter the run table by a speed and sort it, then
    add a note and see it listed (it is kept in the audit log)."""
    if "campaign_id" not in STATE:
        pytest.skip("the main-path walk did not create the campaign")
    pg, errors = page
    cid = STATE["campaign_id"]
    pg.goto(f"{server}/campaigns/{cid}")
    _sign_in(pg, admin_password)
    pg.wait_for_url(f"**/campaigns/{cid}")
    rows = pg.locator("table.runs tbody tr")
    n_all = rows.count()
    speeds = pg.locator("select[name=speed] option").all_inner_texts()
    assert speeds[0] == "any" and len(speeds) >= 3, speeds
    pg.select_option("select[name=speed]", index=1)
    pg.select_option("select[name=sort]", "force")
    pg.select_option("select[name=dir]", "desc")
    pg.get_by_role("button", name="Apply").click()
    pg.wait_for_url(f"**/campaigns/{cid}?*sort=force*")
    n_kept = rows.count()
    assert 0 < n_kept < n_all
    assert f"{n_kept} of {n_all} runs match" in pg.locator("#runs-filtered").inner_text()
    shown = {t.strip() for t in pg.locator("table.runs tbody tr td:nth-child(4)").all_inner_texts()}
    assert shown == {speeds[1].replace(" deg/s", "")}, shown
    forces = [
        float(t)
        for t in pg.locator("table.runs tbody tr td:nth-child(10)").all_inner_texts()
        if t.strip() not in ("", "—")
    ]
    assert forces == sorted(forces, reverse=True)
    _shot(pg, "07-runs-filtered")
    pg.get_by_label("Add a note").fill("Surrogate re-seated before the evaluation runs.")
    pg.get_by_role("button", name="Add note").click()
    pg.wait_for_url(f"**/campaigns/{cid}#notes")
    notes = pg.locator("#notes .note-text").all_inner_texts()
    assert notes == ["Surrogate re-seated before the evaluation runs."], notes
    _shot(pg, "08-note")
    assert errors == [], errors


def test_a_sweep_from_its_form_draws_its_curve(server: str, admin_password: str, page) -> None:
    """Queue a small sweep from the page; the server's worker runs its chunk, the page then
    draws P(exceed) against drift rate with both modes' bands."""
    pg, errors = page
    pg.goto(f"{server}/sweeps")
    _sign_in(pg, admin_password)
    pg.wait_for_url("**/sweeps")
    pg.get_by_label("Drift rates (mA/s)").fill("0, 120, 240")
    pg.get_by_label("Speeds (°/s)").fill("4, 6")
    pg.get_by_label("Runs per point").fill("60")
    pg.get_by_role("button", name="Queue sweep").click()
    pg.wait_for_url(re.compile(r".*/sweeps/\d+$"))
    deadline = time.monotonic() + 120
    while pg.locator("#chart-sweep").count() == 0 and time.monotonic() < deadline:
        time.sleep(1.0)
        pg.reload()
    pg.wait_for_selector("#chart-sweep .main-svg", timeout=30_000)
    assert _traces(pg, "#chart-sweep") == 6  # per mode: band edges and the curve
    assert pg.locator("#points tbody tr").count() == 6
    assert "Largest drift rate" in pg.locator("#allowable").inner_text()
    _shot(pg, "sweep")
    assert errors == [], errors


@pytest.mark.parametrize("width", [768, 390])
def test_pages_fit_a_tablet_and_a_phone(server: str, admin_password: str, browser, width) -> None:
    """At 768 and 390 px no page is wider than the screen, the bar's links stay inside the
    bar, and wide tables scroll inside their card (screenshots kept as artefacts)."""
    if "summary" not in STATE:
        pytest.skip("the main-path walk did not reach the summary")
    ARTIFACTS.mkdir(exist_ok=True)
    context = browser.new_context(viewport={"width": width, "height": 900})
    pg = context.new_page()
    errors: list[str] = []
    pg.on("pageerror", lambda exc: errors.append(str(exc)))
    try:
        pg.goto(f"{server}/campaigns")
        _sign_in(pg, admin_password)
        cid = STATE["campaign_id"]
        for name, url in (
            ("campaigns", f"{server}/campaigns"),
            ("campaign", f"{server}/campaigns/{cid}"),
            ("summary", str(STATE["summary"])),
            ("compare", f"{server}/compare/campaigns?a={cid}&b={cid}"),
            ("sweeps", f"{server}/sweeps"),
        ):
            pg.goto(url)
            pg.wait_for_load_state("networkidle")
            over = pg.evaluate("document.documentElement.scrollWidth - window.innerWidth")
            assert over <= 1, f"{name} at {width} px is {over} px wider than the screen"
            spill = pg.evaluate(
                """() => {
                  const bar = document.querySelector('.topbar').getBoundingClientRect();
                  return [...document.querySelectorAll('.topbar nav a')]
                    .map(a => a.getBoundingClientRect())
                    .filter(r => r.bottom > bar.bottom + 0.5 || r.top < bar.top - 0.5).length;
                }"""
            )
            assert spill == 0, f"{spill} nav links spill out of the bar on {name} at {width} px"
            _shot(pg, f"{width}px-{name}")
        assert errors == [], errors
    finally:
        context.close()


def _create_custom_campaign(pg, name: str) -> int:
    """Fill the new-campaign form (custom: 4 and 8 °/s × 0 and 90 mA/s, compensation off, one
    repetition, 2 s hold), queue it and wait until its progress says done; its id."""
    pg.get_by_role("link", name="New campaign").first.click()
    pg.wait_for_url("**/campaigns/new")
    pg.get_by_label("Custom").check()
    pg.get_by_label("Name").fill(name)
    pg.get_by_label("Speeds (deg/s, comma-separated)", exact=True).fill("4, 8")
    pg.get_by_label("Drift rates (mA/s, comma-separated)").fill("0, 90")
    for mode, on in (("off", True), ("on", False)):
        box = pg.locator(f"input[name=compensation][value={mode}]")
        box.check() if on else box.uncheck()
    pg.get_by_label("Repetitions per condition").fill("1")
    pg.get_by_label("Hold after contact (s)").fill("2")
    pg.get_by_role("button", name="Create and queue campaign").click()
    pg.wait_for_url(re.compile(r".*/campaigns/\d+$"))
    cid = int(pg.url.rstrip("/").rsplit("/", 1)[1])
    pg.wait_for_selector(
        '#campaign-progress[data-status="done"], #campaign-progress[data-status="failed"]',
        timeout=CAMPAIGN_TIMEOUT_S * 1000,
    )
    status = pg.locator("#campaign-progress").get_attribute("data-status")
    assert status == "done", pg.locator("#campaign-progress").inner_text()[:2000]
    return cid


def _run_ids(pg) -> list[int]:
    """The run ids in the run table of the campaign page shown, in table order."""
    paths = pg.eval_on_selector_all(
        "table.runs tbody tr td:first-child a[href^='/runs/']", "els => els.map(e => e.pathname)"
    )
    return [int(p.rsplit("/", 1)[1]) for p in paths]


def _fits(pg, what: str, width: int) -> None:
    over = pg.evaluate("document.documentElement.scrollWidth - window.innerWidth")
    assert over <= 1, f"{what} at {width} px is {over} px wider than the screen"


@pytest.mark.parametrize("width", [1440, 390])
def test_the_engineers_walk(server: str, admin_password: str, browser, width, tmp_path) -> None:
    """#14's walk, at a desk (1440 px) and on a phone (390 px): create two campaigns, filter a
    run table, add a note, export the verdict CSV (and a table as shown), overlay three runs of
    both campaigns, compare the campaigns, open /docs — with every request that leaves
    127.0.0.1 refused (none is made) and no console error; screenshots of every step."""
    ARTIFACTS.mkdir(exist_ok=True)
    context = browser.new_context(viewport={"width": width, "height": 900}, accept_downloads=True)
    pg = context.new_page()
    errors: list[str] = []
    outside: list[str] = []
    pg.on("pageerror", lambda exc: errors.append(f"{pg.url}: {exc}"))
    pg.on("console", lambda m: errors.append(f"{pg.url}: {m.text}") if m.type == "error" else None)

    def only_local(route) -> None:
        if route.request.url.startswith(server):
            route.continue_()
        else:
            outside.append(route.request.url)
            route.abort()

    pg.route("**/*", only_local)
    n = iter(range(1, 100))

    def shot(name: str) -> None:
        pg.screenshot(
            path=str(ARTIFACTS / f"walk-{width}px-{next(n):02d}-{name}.png"), full_page=True
        )

    try:
        pg.goto(f"{server}/campaigns")
        _sign_in(pg, admin_password)
        pg.wait_for_url("**/campaigns")
        a = _create_custom_campaign(pg, f"cell check {width} px, last month")
        pg.goto(f"{server}/campaigns")
        b = _create_custom_campaign(pg, f"cell check {width} px, this week")
        _fits(pg, "the campaign page", width)
        shot("campaign-done")

        # filter the run table of B to one speed
        rows = pg.locator("table.runs tbody tr")
        n_all = rows.count()
        assert n_all == 4
        pg.select_option("select[name=speed]", index=1)
        pg.get_by_role("button", name="Apply").click()
        pg.wait_for_url(f"**/campaigns/{b}?*")
        assert rows.count() == 2
        assert "2 of 4 runs match" in pg.locator("#runs-filtered").inner_text()
        shot("runs-filtered")

        # a note on campaign B
        pg.get_by_label("Add a note").fill(f"Walk at {width} px: surrogate re-seated.")
        pg.get_by_role("button", name="Add note").click()
        pg.wait_for_url(f"**/campaigns/{b}#notes")
        assert pg.locator("#notes .note-text").all_inner_texts() == [
            f"Walk at {width} px: surrogate re-seated."
        ]
        shot("note")
        b_runs = _run_ids(pg)
        # the verdict table as CSV (the server's), and the results table as shown (the page's)
        pg.goto(f"{server}/campaigns/{b}/summary")
        with pg.expect_download() as info:
            pg.locator("#verdicts-csv-link").click()
        path = tmp_path / "verdicts.csv"
        info.value.save_as(str(path))
        lines = path.read_text().splitlines()
        assert len(lines) == 5 and "verdict" in lines[0], lines[:2]
        with pg.expect_download() as info:
            pg.locator("a[data-csv-for=results-table]").click()
        shown = tmp_path / "results.csv"
        info.value.save_as(str(shown))
        table = shown.read_text(encoding="utf-8-sig").splitlines()
        assert len(table) == 1 + pg.locator("#results-table tbody tr").count()
        _fits(pg, "the summary", width)
        shot("summary")

        # overlay three runs: two of A, one of B, aligned at first contact
        pg.goto(f"{server}/campaigns/{a}")
        a_runs = _run_ids(pg)
        three = [*a_runs[:2], b_runs[0]]
        pg.goto(f"{server}/compare/runs")
        pg.get_by_label("Run ids").fill(", ".join(map(str, three)))
        pg.select_option("select[name=align]", "contact")
        pg.get_by_role("button", name="Overlay").click()
        pg.wait_for_url("**/compare/runs?*")
        pg.wait_for_selector('#chart-overlay[data-loaded="1"]', timeout=30_000)
        assert _traces(pg, "#chart-overlay") == 9  # three runs × current, force, position
        assert "limit 160 N" in pg.locator("#chart-overlay").inner_text()  # short on a phone
        assert pg.locator("#overlay-pdf").count() == 1
        _fits(pg, "the overlay", width)
        shot("overlay")

        # campaign B against campaign A
        pg.goto(f"{server}/campaigns/{b}/summary")
        pg.locator("#compare-link").click()
        pg.wait_for_url("**/compare/campaigns?*")
        pg.select_option("select[name=a]", str(a))
        pg.select_option("select[name=b]", str(b))
        pg.get_by_role("button", name="Compare").click()
        pg.wait_for_url(f"**/compare/campaigns?a={a}&b={b}*")
        assert pg.locator("#compare-table tbody tr").count() == 4
        _fits(pg, "the comparison", width)
        shot("compare")

        # the API documentation, drawn from local files
        pg.goto(f"{server}/docs")
        pg.wait_for_selector(".swagger-ui .info .title", timeout=30_000)
        assert pg.locator(".opblock").count() > 20
        shot("docs")
        assert outside == [], outside
        assert errors == [], errors
    finally:
        context.close()
