"""``driftguard bench perf``: every performance figure in one process, beside its target.

:data:`MEASURES` runs in order (:mod:`app.perf.core_figures`, :mod:`app.perf.service_figures`);
:data:`PENDING` lists the figures whose capability is not built yet (none at
present), so the table says what is missing.
:func:`app.perf.harness.run` writes ``perf.json`` and ``perf.md``.
"""

from __future__ import annotations

from app.perf import core_figures as core
from app.perf import mujoco_side
from app.perf import service_figures as svc
from app.perf.harness import AT_LEAST, AT_MOST, Figure, Measure, Target

_I13 = "issue 13"
_README = "README"

MEASURES: tuple[Measure, ...] = (
    Measure("twin", core.twin_throughput, (
        ("twin_runs_per_s", "twin throughput, 10,000 × 5 s runs, one batch on 2 workers",
         "runs/s", Target(5000, AT_LEAST, _I13)),
        ("twin_runs_per_s_one_process", "twin throughput, the same batch in one process",
         "runs/s", None),
        ("twin_run_steps_per_s", "twin physics steps × runs per second", "steps/s", None),
        ("twin_10k_wall_s", "twin, 10,000 × 5 s runs", "s", Target(2.0, AT_MOST, _I13)),
    )),
    Measure("mujoco", mujoco_side.perf_figures, (
        ("mujoco_looped_ratio", "twin ÷ MuJoCo looped (A: force law via qfrc_applied)", "×",
         Target(150.0, AT_LEAST, _I13)),
        ("mujoco_looped_ratio_one_process", "twin in one process ÷ MuJoCo looped (A)", "×",
         None),
        ("mujoco_native_looped_ratio", "twin ÷ MuJoCo looped (B: native soft contact)", "×",
         None),
        ("mujoco_rollout_ratio", "twin ÷ mujoco.rollout, 2 threads (open loop)", "×",
         Target(100.0, AT_LEAST, _I13)),
        ("mujoco_rollout_1thread_ratio", "twin ÷ mujoco.rollout, 1 thread", "×", None),
        ("mujoco_force_error_pct", "MuJoCo (A) steady-state force vs twin", "%",
         Target(2.0, AT_MOST, _I13)),
        ("mujoco_native_force_error_pct", "MuJoCo (B) steady-state force vs twin", "%", None),
    )),
    Measure("sweep", core.sweep_figures, (
        ("sweep_100k_s", "sweep of 100,000 runs, in process", "s", Target(60.0, AT_MOST, _I13)),
        ("sweep_two_worker_speedup", "sweep, two workers ÷ one", "×",
         Target(1.8, AT_LEAST, _I13)),
    )),
    Measure("control", core.control_step, (
        ("control_step_p50_us", "controller step p50", "µs", None),
        ("control_step_p99_us", "controller step p99", "µs", Target(100.0, AT_MOST, _README)),
        ("control_step_p999_us", "controller step p99.9", "µs", None),
    )),
    Measure("cli", svc.cli_startup, (
        ("cli_help_s", "`driftguard --help`", "s", Target(1.0, AT_MOST, _I13)),
    )),
    Measure("import", svc.import_recording, (
        ("import_10s_cpu_s", "`driftguard import` of a 10 s recording (CPU)", "s",
         Target(2.0, AT_MOST, _I13)),
    )),
    Measure("frontend", svc.plotly_bundle, (
        ("plotly_wire_kb", "plotly.js on the wire (basic bundle, brotli)", "KiB", None),
    )),
    Measure("browser", svc.server_and_run_page, (
        ("server_first_answer_s", "server start to first answer", "s",
         Target(3.0, AT_MOST, _I13)),
        ("run_page_cold_s", "run page, 1 M samples/channel, charts drawn, cold", "s",
         Target(1.5, AT_MOST, _I13)),
        ("run_page_warm_s", "run page, charts drawn, warm", "s", None),
    )),
    Measure("series", svc.series_endpoint, (
        ("series_1m_ms", "series endpoint, 1 M samples → 2,000 points", "ms",
         Target(300.0, AT_MOST, _README)),
    )),
    Measure("store", svc.store_ingest, (
        ("store_ingest_samples_per_s", "store ingest (SQLite)", "samples/s", None),
        ("store_bytes_per_sample", "stored bytes per sample", "B", None),
    )),
    Measure("training", core.net_training_cv, (
        ("net_cv5_wall_s", "velocity net: 5-fold CV + final fit", "s", None),
    )),
    Measure("pdf", svc.campaign_pdf, (
        ("campaign_pdf_s", "campaign PDF, 24 runs", "s", Target(5.0, AT_MOST, _I13)),
    )),
    Measure("campaign", svc.paper_campaign_queue, (
        ("paper_campaign_queue_s", "paper campaign through the queue (2 workers)", "s",
         Target(30.0, AT_MOST, _README)),
    )),
    Measure("executor", core.executor_vs_floor, (
        ("executor_jitter_p99_over_floor_ms", "executor jitter p99 − machine floor (read)", "ms",
         Target(0.1, AT_MOST, _I13)),
    )),
    Measure("mismatch", core.mismatch_per_case, (
        ("mismatch_cpu_s_per_case", "mismatch analysis per case (CPU)", "s",
         Target(10.0, AT_MOST, "issue 9")),
    )),
)  # fmt: skip

#: Figures whose capability is not built yet (``harness.not_built``): none at present.
PENDING: tuple[Figure, ...] = ()

__all__ = ["MEASURES", "PENDING"]
