"""The performance harness (#13 item 1): every figure beside its target with pass/fail, a
measure that raises is recorded as failed (the harness goes on), figures not built yet are
listed, and perf.json / perf.md are written. Speed targets are judged by the harness when it is
run by hand (``driftguard bench perf``), never asserted here."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
from typer.testing import CliRunner

from app.cli import app as cli_app
from app.perf import MEASURES, PENDING
from app.perf.harness import (
    AT_LEAST,
    AT_MOST,
    README_END,
    README_START,
    Measure,
    Target,
    not_built,
    run,
    update_readme,
)


def test_figures_are_judged_a_failing_measure_is_recorded_and_pending_ones_listed(
    tmp_path: Path,
) -> None:
    calls: list[str] = []

    def fast(work: Path) -> dict:
        calls.append("fast")
        return {"a_s": 0.5, "a_s.reference": {"ref": 2.0}, "b_per_s": 10.0, "c": 3.0}

    def broken(work: Path) -> dict:
        calls.append("broken")
        raise RuntimeError("no chromium here")

    measures = [
        Measure("fast", fast, (
            ("a_s", "figure a", "s", Target(1.0, AT_MOST)),
            ("b_per_s", "figure b", "1/s", Target(100.0, AT_LEAST)),
            ("c", "figure c", "", None),
        )),
        Measure("broken", broken, (("d_s", "figure d", "s", Target(2.0, AT_MOST)),)),
    ]  # fmt: skip
    pending = [not_built("e", "figure e", "×", Target(150.0, AT_LEAST), "MuJoCo not built")]
    doc = run(measures, tmp_path, pending=pending, log=lambda _m: None)
    assert calls == ["fast", "broken"]  # the failure did not stop the harness
    f = doc["figures"]
    assert (f["a_s"]["passed"], f["b_per_s"]["passed"], f["c"]["passed"]) == (True, False, None)
    assert f["a_s"]["reference"] == {"ref": 2.0} and f["a_s"]["target_text"] == "≤ 1 s"
    assert f["d_s"]["status"] == "failed" and f["d_s"]["passed"] is False
    assert "no chromium here" in f["d_s"]["note"]
    assert f["e"]["status"] == "not built" and f["e"]["passed"] is None
    assert doc["summary"] == {
        "figures": 5, "with_target": 3, "passed": 1, "failed": 2, "not_built": 1,
    }  # fmt: skip
    assert json.loads((tmp_path / "perf.json").read_text()) == doc
    md = (tmp_path / "perf.md").read_text()
    assert "| figure b | 10 1/s | ≥ 100 1/s | **no** |" in md
    assert "| figure d | failed | ≤ 2 s | **no** |" in md
    assert "| figure e | not built | ≥ 150 × | — |" in md
    only = run(measures, tmp_path / "only", only=["fast"], log=lambda _m: None)
    assert set(only["figures"]) == {"a_s", "b_per_s", "c"} and calls[-1] == "fast"


def test_the_registered_figures_are_complete_and_named_once() -> None:
    keys = [k for m in MEASURES for k, *_ in m.figures] + [p.key for p in PENDING]
    assert len(keys) == len(set(keys))
    # the figures are all there, measured or listed as not built
    for key in ("twin_runs_per_s", "control_step_p999_us", "net_cv5_wall_s",
                "paper_campaign_queue_s", "store_ingest_samples_per_s", "series_1m_ms",
                "mismatch_cpu_s_per_case", "sweep_100k_s", "cli_help_s", "import_10s_cpu_s",
                "server_first_answer_s", "run_page_cold_s", "run_page_warm_s",
                "campaign_pdf_s", "mujoco_looped_ratio", "mujoco_rollout_ratio"):  # fmt: skip
        assert key in keys, key
    assert all(m.name and m.figures for m in MEASURES)


def test_bench_perf_runs_from_the_command_line(tmp_path: Path) -> None:
    r = CliRunner().invoke(cli_app, ["bench", "perf", "--out", str(tmp_path), "--only", "cli"])
    assert r.exit_code in (0, 1), r.output  # 1: a target failed on this machine; still written
    doc = json.loads((tmp_path / "perf.json").read_text())
    assert doc["figures"]["cli_help_s"]["status"] == "measured"
    assert doc["figures"]["cli_help_s"]["value"] > 0
    bad = CliRunner().invoke(cli_app, ["bench", "perf", "--out", str(tmp_path), "--only", "x"])
    assert bad.exit_code == 2 and "unknown measure" in bad.output


def test_the_readme_block_is_replaced_and_nothing_else(tmp_path: Path) -> None:
    readme = tmp_path / "README.md"
    readme.write_text(f"# x\n\nbefore\n{README_START}\nold table\n{README_END}\nafter\n")
    update_readme(readme, "| new | table |\n")
    assert readme.read_text() == (
        f"# x\n\nbefore\n{README_START}\n| new | table |\n{README_END}\nafter\n"
    )
    bare = tmp_path / "bare.md"
    bare.write_text("no markers\n")
    with pytest.raises(ValueError, match="no perf-table markers"):
        update_readme(bare, "| t |")
    assert bare.read_text() == "no markers\n"


def test_starting_the_server_or_the_cli_loads_no_heavy_library() -> None:
    """Server start and ``driftguard --help`` import neither torch (training), scipy.signal /
    scipy.stats (analyses), matplotlib nor fpdf2 (figures and PDFs): each loads where it is
    first used (#13 item 5: the server answers within seconds of its start)."""
    import subprocess
    import sys

    code = (
        "import sys, app.cli, app.web.app; app.web.app.create_app(embedded_workers=0); "
        "print(sorted(m for m in ('torch', 'scipy.signal', 'scipy.stats', 'matplotlib', "
        "'fpdf') if m in sys.modules))"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         check=True, timeout=120)  # fmt: skip
    assert out.stdout.strip() == "[]", out.stdout + out.stderr
