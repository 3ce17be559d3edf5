"""``driftguard devices check ID``: the device check (:func:`app.devices.check.check_cell`) on a
stored robot device and its sensor, as a lab runs it before a campaign; exit 1 when a check
fails, 2 when the cell cannot be opened or is not a driven cell."""

from __future__ import annotations

import json
from typing import Annotated

import typer

devices_cli = typer.Typer(help="Robots and sensors of the store.", no_args_is_help=True)


@devices_cli.command("check")
def check_command(
    robot_id: Annotated[int, typer.Argument(help="the stored robot device's id")],
    sensor_id: Annotated[
        int | None,
        typer.Option("--sensor", help="the sensor device of the cell (a fake-ur needs none)"),
    ] = None,
    move_deg_s: Annotated[
        float | None,
        typer.Option(
            "--move-deg-s",
            help="also move joint 1 at this speed (°/s, 0.1–10) for 0.4 s and stop it: clear "
            "the workspace first",
        ),
    ] = None,
    as_json: Annotated[bool, typer.Option("--json", help="Print the report as JSON.")] = False,
) -> None:
    """Refuse a cell with a running run or whose lock a worker holds (held for the whole check
    so no run starts meanwhile); open the cell, check its state stream, fault state, driver
    limits, sensor stream (and, with --move-deg-s, a slow joint-1 motion and its stop), close
    it; exit 1 if a check fails."""
    import numpy as np
    from huey.exceptions import TaskLockedException

    from app.devices.base import DeviceError
    from app.devices.check import STOP_DECEL_RAD_S2, check_cell
    from app.devices.stored_config import DeviceConfigError, robot_device
    from app.jobs.device_executor import open_device_cell
    from app.jobs.queue import make_huey
    from app.settings import get_settings
    from app.storage import repository as repo
    from app.storage.db import make_engine, make_session_factory, upgrade_database
    from app.storage.errors import NotFoundError

    if move_deg_s is not None and not 0.1 <= abs(move_deg_s) <= 10.0:
        typer.echo("error: --move-deg-s: between 0.1 and 10 °/s", err=True)
        raise typer.Exit(2)
    settings = get_settings()
    upgrade_database(settings.database_url)
    engine = make_engine(settings.database_url)
    try:
        with make_session_factory(engine)() as session:
            robot = repo.get_device(session, robot_id)
            sensor = None if sensor_id is None else repo.get_device(session, sensor_id)
            running = running_on_robot(session, robot_id)
    except NotFoundError as exc:
        typer.echo(f"error: {exc}", err=True)
        raise typer.Exit(2) from None
    finally:
        engine.dispose()
    try:
        if robot.kind != "robot" or (sensor is not None and sensor.kind != "sensor"):
            raise DeviceConfigError("give a robot device's id, and --sensor a sensor's")
        cell = robot_device(robot.backend, robot.config)
    except DeviceConfigError as exc:
        typer.echo(f"error: device {robot_id}: {exc}", err=True)
        raise typer.Exit(2) from None
    if running:
        typer.echo(
            f"error: device {robot_id}: cell busy — run(s) {', '.join(map(str, running))} "
            "are running on it; check it when they are done",
            err=True,
        )
        raise typer.Exit(2)
    speed = None if move_deg_s is None else float(np.deg2rad(move_deg_s))
    decel = float(cell.executor.get("fault_decel_rad_s2", STOP_DECEL_RAD_S2))
    # the runner drives a cell only under this lock: hold it, so no run starts meanwhile
    lock = make_huey(settings).lock_task(f"cell:robot-{robot_id}")
    try:
        lock.acquire()
    except TaskLockedException:
        typer.echo(f"error: device {robot_id}: cell busy — a worker holds its lock", err=True)
        raise typer.Exit(2) from None
    try:
        with open_device_cell(cell, sensor) as (r, s):
            report = check_cell(r, s, move_rad_s=speed, stop_decel_rad_s2=decel)
    except (DeviceConfigError, DeviceError, OSError) as exc:
        typer.echo(f"error: device {robot_id}: {exc}", err=True)
        raise typer.Exit(2) from None
    finally:
        lock.release()
    if as_json:
        typer.echo(json.dumps({"robot_device_id": robot_id, **report.as_json()}, indent=1))
    else:
        typer.echo(
            f"robot {robot_id} ({robot.backend}, {report.n_joints} joints, cycle "
            f"{report.cycle_s * 1e3:g} ms)"
        )
        for c in report.checks:
            typer.echo(f"  {'PASS' if c.passed else 'FAIL'}  {c.name:<14} {c.detail}")
        typer.echo("cell OK" if report.ok else "cell NOT OK: do not run a campaign on it")
    raise typer.Exit(0 if report.ok else 1)


def running_on_robot(session, robot_id: int) -> list[int]:
    """Ids of the runs now ``running`` in campaigns on robot device ``robot_id``."""
    from app.storage import repository as repo

    out, offset = [], 0
    while True:
        page = repo.list_runs(session, status="running", limit=500, offset=offset)
        for run in page.items:
            if repo.get_campaign(session, run.campaign_id).robot_device_id == robot_id:
                out.append(run.id)
        offset += len(page.items)
        if not page.items or offset >= page.total:
            return out
