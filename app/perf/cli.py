"""``driftguard bench perf --out DIR``: the performance harness (:mod:`app.perf`)."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer


def perf_command(
    out: Annotated[Path, typer.Option("--out", help="Folder for perf.json and perf.md.")],
    only: Annotated[
        list[str] | None,
        typer.Option("--only", help="Run only this measure (repeatable; see perf.json)."),
    ] = None,
    readme: Annotated[
        Path | None,
        typer.Option("--readme", help="Also write the table into this README's perf block."),
    ] = None,
) -> None:
    """Every performance figure in one process, each beside its target, pass/fail; writes
    OUT/perf.json and OUT/perf.md (the README's performance table). About 5 minutes on
    2 cores; exit 1 when a figure with a target fails."""
    from app.perf import MEASURES, PENDING
    from app.perf.harness import run, update_readme

    known = {m.name for m in MEASURES}
    unknown = sorted(set(only or ()) - known)
    if unknown:
        raise typer.BadParameter(
            f"unknown measure {unknown}; one of {sorted(known)}", param_hint="--only"
        )
    doc = run(MEASURES, out, only=only, pending=() if only else PENDING, log=typer.echo)
    table = (out / "perf.md").read_text()
    typer.echo(table)
    if readme is not None:
        update_readme(readme, table)
    s = doc["summary"]
    typer.echo(f"{s['passed']}/{s['with_target']} pass; perf.json in {out}")
    raise typer.Exit(1 if s["failed"] else 0)
