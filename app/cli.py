"""The ``driftguard`` command line."""

from __future__ import annotations

from contextlib import contextmanager
from pathlib import Path
from typing import Annotated

import typer

app = typer.Typer(
    name="driftguard",
    help="DriftGuard: collision-test validation of collaborative robots (ISO/TS 15066).",
    no_args_is_help=True,
    add_completion=False,
)


@app.callback()
def _root() -> None:
    """DriftGuard: collision-test validation of collaborative robots (ISO/TS 15066)."""


@app.command()
def replicate(
    out: Annotated[Path, typer.Option("--out", help="Output folder for JSON, model and plots.")],
    seed: Annotated[int, typer.Option("--seed", help="Seed of every noise stream.")] = 0,
    preset: Annotated[
        str,
        typer.Option("--preset", help="Baseline preset of the twin: paper-fit or ur10-identified."),
    ] = "paper-fit",
) -> None:
    """Replicate the paper on the twin: calibration, net + CV, evaluation, analyses."""
    from rich.console import Console
    from rich.progress import Progress, SpinnerColumn, TextColumn, TimeElapsedColumn
    from rich.table import Table

    from .replication import compensator_table, paper_table, write_outputs
    from .replication import replicate as run_replication

    console = Console()
    with Progress(
        SpinnerColumn(),
        TextColumn("{task.description}"),
        TimeElapsedColumn(),
        console=console,
        transient=False,
    ) as bar:
        task = bar.add_task("replication", total=5)

        def step(msg: str) -> None:
            bar.update(task, description=msg, advance=1)

        from .core.params import BASELINE_PRESETS

        if preset not in BASELINE_PRESETS:
            raise typer.BadParameter(
                f"{preset!r}: choose {', '.join(BASELINE_PRESETS)}", param_hint="--preset"
            )
        rep = run_replication(seed=seed, progress=step, preset=preset)
        step("writing outputs")
        paths = write_outputs(rep, out)

    t = Table(title="Fig. 10 — steady state at 4 °/s (mean ± SD over repetitions)")
    for col in (
        "drift (mA/s)",
        "compensation",
        "force (N)",
        "deformation (mm)",
        "I_ss (A)",
        "verdict",
    ):
        t.add_column(col)
    for c in rep.conditions:
        t.add_row(
            f"{c['drift_ma_s']:.0f}",
            "on" if c["compensation"] else "off",
            f"{c['force_mean_n']:.1f} ± {c['force_sd_n']:.1f}",
            f"{c['deformation_mean_mm']:.2f} ± {c['deformation_sd_mm']:.2f}",
            f"{c['current_ss_mean_a']:.3f}",
            c["verdict"],
        )
    console.print(t)
    p = Table(title="Paper vs twin")
    for col in ("quantity", "paper", "twin", "check"):
        p.add_column(col)
    for row in paper_table(rep):
        p.add_row(*row)
    console.print(p)
    g = rep.gains
    ct = Table(
        title=f"Compensators at 4 °/s, 0–90 mA/s (nn-pid gains: kp {g.kp:g}, ki {g.ki:g} 1/s)"
    )
    for col in ("compensator", "runs", "force on (N)", "spread", "F_on(0)/F_off(0)"):
        ct.add_column(col)
    for row in compensator_table(rep):
        ct.add_row(*row)
    console.print(ct)
    bp = rep.extra["baseline_presets"]
    pt = Table(title=f"Baseline presets on the paper's numbers (this run: {preset})")
    for col in ("preset", "k_t (N·m/A)", "I_f at 1/4/7 °/s (A)", "F at 1.21 A", "I for 47 N"):
        pt.add_column(col)
    for name in BASELINE_PRESETS:
        d = bp[name]
        fr = "/".join(f"{v:.2f}" for v in d["friction_current_a_at_deg_s"].values())
        pt.add_row(
            name,
            f"{d['torque_constant_nm_per_a']:.2f}",
            fr,
            f"{d['force_at_paper_hold_current_n']:.1f} N",
            f"{d['current_for_paper_force_a']:.2f} A",
        )
    console.print(pt)
    for mode, h in rep.headline.items():
        if h.get("d_star_ma_s") is None:
            console.print(f"allowable drift D* ({mode}): not computed: {h.get('reason')}")
            continue
        cum = h.get("cumulative_a")
        console.print(
            f"allowable drift D* (compensation {mode}): "
            f"{'>= ' if h.get('at_search_cap') else ''}{h['d_star_ma_s']:.0f} mA/s"
            + ("" if cum is None else f" = {cum:.2f} A over {h['run_duration_s']:.1f} s")
            + f" (P(F > {h['limit_n']:.0f} N) <= {100 * h['probability']:g} % at "
            f"{100 * h['confidence']:g} % confidence, {h['n_monte_carlo']} twin runs"
            + (", extrapolated beyond the tested drifts" if h.get("extrapolated") else "")
            + (
                f"; lowered by {len(h['contradictions'])} failing run(s)"
                if h.get("contradictions")
                else ""
            )
            + ")"
        )
    a = rep.allowable
    console.print(
        f"{a.get('label', 'paper method')} (secondary): "
        f"I_ss = {a['slope_a_per_n']:.4f}·F + {a['intercept_a']:.3f} "
        f"(R² {a['r2']:.3f}); I at limit {a['current_at_limit_a']:.2f} A; cumulative drift "
        f"{a['cumulative_drift_a']:.2f} A "
        f"(conservative {a['conservative_cumulative_drift_a']:.2f} A)"
    )
    for name, path in paths.items():
        console.print(f"{name}: {path}")


@app.command()
def simulate(
    out: Annotated[Path, typer.Option("--out", help="Bundle folder (or .zip) to write.")],
    speed: Annotated[float, typer.Option("--speed", help="Joint-1 set speed (°/s).")] = 4.0,
    drift: Annotated[float, typer.Option("--drift", help="Injected drift rate (mA/s).")] = 0.0,
    model: Annotated[
        Path | None,
        typer.Option("--model", help="Velocity-net artefact: run with compensation."),
    ] = None,
    stop_signal: Annotated[
        str, typer.Option("--stop-signal", help="measured | filtered")
    ] = "measured",
    seed: Annotated[int, typer.Option("--seed", help="Noise seed.")] = 0,
    duration: Annotated[
        float | None, typer.Option("--duration", help="Run length (s); default: approach + hold.")
    ] = None,
) -> None:
    """Simulate one run on the twin and write it as a driftguard-run/1 bundle."""
    from .bundles import write_bundle
    from .bundles.convert import recording_to_bundle
    from .campaigns import run_duration_s
    from .core.params import PlantParams
    from .core.twin import Conditions
    from .core.twin import simulate as run_twin

    plant = PlantParams()
    predictor = None
    if model is not None:
        from .nn.artefact import load_model

        predictor, _meta = load_model(model)
    try:
        cond = Conditions.paper_units(
            speed,
            drift,
            compensation=predictor is not None,
            stop_signal=stop_signal,
            duration_s=duration or run_duration_s(speed, plant),
        )
        rec = run_twin(plant, cond, seed=seed, predictor=predictor).run(0)
    except ValueError as exc:
        raise typer.BadParameter(str(exc)) from exc
    bundle = recording_to_bundle(
        rec, name=out.stem, notes=f"driftguard simulate, seed {seed}", body_region="lower_arm_wrist"
    )
    typer.echo(write_bundle(bundle, out, overwrite=True))


@app.command("export")
def export_run(
    run_id: Annotated[int, typer.Argument(metavar="RUN_ID", help="Stored run id.")],
    out: Annotated[Path, typer.Argument(metavar="DIR", help="Bundle folder (or .zip) to write.")],
) -> None:
    """Export a stored run as a driftguard-run/1 bundle."""
    from .bundles import write_bundle
    from .jobs.recordings import run_to_bundle
    from .storage import repository as repo
    from .storage.errors import NotFoundError

    with _session() as session:
        try:
            run = repo.get_run(session, run_id)
        except NotFoundError as exc:
            raise typer.BadParameter(str(exc), param_hint="RUN_ID") from exc
        if run.status != "done":
            raise typer.BadParameter(f"run {run_id} is {run.status!r}", param_hint="RUN_ID")
        campaign = repo.get_campaign(session, run.campaign_id)
        bundle = run_to_bundle(session, run, body_region=campaign.body_region or "")
    typer.echo(write_bundle(bundle, out, overwrite=True))


@app.command("import")
def import_bundle(
    path: Annotated[Path, typer.Argument(metavar="PATH", help="A run or case: folder or .zip.")],
    campaign_id: Annotated[
        int | None, typer.Option("--campaign", help="Add the runs to this campaign.")
    ] = None,
) -> None:
    """Validate a bundle (or case) and store its runs; nothing is stored on any error."""
    from .bundles import BundleError, read_case
    from .jobs.campaigns import PlanError
    from .services.imports import import_bundles

    try:
        bundles = read_case(path)
        with _session() as session:
            campaign, runs = import_bundles(
                session, bundles, source_file=path.name, campaign_id=campaign_id, name=path.stem
            )
            _audit_cli(
                session,
                "cli.import",
                f"campaign:{campaign.id}",
                {"file": path.name, "runs": [r.id for r in runs]},
            )
    except (BundleError, PlanError) as exc:
        typer.echo(f"error: {exc}", err=True)
        raise typer.Exit(2) from exc
    typer.echo(f"campaign {campaign.id}: runs {', '.join(str(r.id) for r in runs)}")


def _audit_cli(session, action: str, subject: str, detail: dict | None = None) -> None:
    """An audit entry for a command run on this machine (actor ``cli:<login name>``)."""
    from .storage import audit

    audit.append(session, audit.cli_actor(), action, subject, "cli", detail or {})
    session.commit()


@contextmanager
def _session():
    """A session on the configured store, migrated to the latest schema."""
    from .settings import get_settings
    from .storage.db import make_engine, make_session_factory, upgrade_database

    settings = get_settings()
    upgrade_database(settings.database_url)
    engine = make_engine(settings.database_url)
    try:
        with make_session_factory(engine)() as session:
            yield session
    finally:
        engine.dispose()


def _mount_subcommands() -> None:
    from .devices.fake_ur.cli import app as fake_ur_app
    from .devices_cli import devices_cli
    from .mismatch.cli import bench_app, mismatch_command
    from .web.accounts_cli import register as register_accounts
    from .web.cli import register as register_web

    app.add_typer(fake_ur_app)
    app.add_typer(devices_cli, name="devices")
    register_web(app)
    register_accounts(app)
    app.command("mismatch")(mismatch_command)
    from .perf.cli import perf_command

    bench_app.command("perf")(perf_command)
    app.add_typer(bench_app, name="bench")
    from .verify_cli import verify_command

    app.command("verify")(verify_command)
    from .sweep_cli import sweep_command

    app.command("sweep")(sweep_command)


_mount_subcommands()


def main() -> None:  # console-script entry point
    app()


if __name__ == "__main__":
    main()
