"""``driftguard verify``: re-hash the whole store and the audit chain
(:func:`app.storage.evidence.verify_store`); exit 1 naming every mismatch."""

from __future__ import annotations

import json
from typing import Annotated

import typer


def verify_command(
    as_json: Annotated[bool, typer.Option("--json", help="Print the report as JSON.")] = False,
) -> None:
    """Re-hash every series, run, campaign and calibration and walk the audit chain; exit 1
    naming each one that no longer matches its seal."""
    from app.settings import get_settings
    from app.storage.db import make_engine, make_session_factory, upgrade_database
    from app.storage.evidence import verify_store

    settings = get_settings()
    upgrade_database(settings.database_url)
    engine = make_engine(settings.database_url)
    try:
        with make_session_factory(engine)() as session:
            rep = verify_store(session)
    finally:
        engine.dispose()
    if as_json:
        typer.echo(json.dumps(rep.to_dict(), indent=1))
    else:
        d = rep.to_dict()["checked"]
        typer.echo(
            f"checked {d['series']} series, {d['runs']} finished runs, {d['campaigns']} "
            f"sealed campaigns, {d['calibrations']} calibrations, {d['audit_entries']} audit "
            f"entries; chain head {rep.chain_head or '(empty)'}"
        )
        if rep.unsealed_runs:
            ids = ", ".join(map(str, rep.unsealed_runs[:20]))
            more = " …" if len(rep.unsealed_runs) > 20 else ""
            typer.echo(
                f"{len(rep.unsealed_runs)} runs finished before seals existed (not covered): "
                f"{ids}{more}"
            )
        for p in rep.problems:
            typer.echo(f"MISMATCH {p}")
        typer.echo("ok: nothing altered" if rep.ok else f"{len(rep.problems)} mismatches")
    if not rep.ok:
        raise typer.Exit(1)
