"""Typer sub-app with the ``fake-ur`` command.

Mount it in the main CLI with ``main_app.add_typer(app)`` (Typer merges its single ``fake-ur``
command into the parent) or ``main_app.command("fake-ur")(fake_ur)``.
"""

from __future__ import annotations

import logging
from enum import StrEnum
from typing import Annotated

import typer

from app.devices.fake_ur.server import run_fake_ur
from app.devices.fake_ur.twin_plant import plant_factory

app = typer.Typer(help="Fake UR controller (RTDE + URScript) for tests without a robot.")


class PlantChoice(StrEnum):
    """Physics behind the fake controller."""

    twin = "twin"
    kinematic = "kinematic"


class ModelChoice(StrEnum):
    """Controller generation to emulate."""

    cb3 = "cb3"
    e_series = "e-series"


@app.command("fake-ur")
def fake_ur(
    host: Annotated[
        str, typer.Option(help="Interface to listen on (keep 127.0.0.1 unless you need remote).")
    ] = "127.0.0.1",
    rtde_port: Annotated[
        int, typer.Option(help="RTDE port (30004 on a real robot; ur-rtde only uses 30004).")
    ] = 30004,
    script_port: Annotated[
        int, typer.Option(help="URScript real-time port accepting speedj/stopj lines.")
    ] = 30003,
    model: Annotated[
        ModelChoice,
        typer.Option(help="cb3: 125 Hz, URControl 3.15; e-series: 500 Hz, URControl 5.12."),
    ] = ModelChoice.cb3,
    control_port: Annotated[
        int | None,
        typer.Option(
            help="Optional line-based fault-control port (e.g. 'fault drop', "
            "'fault delay 0.05', 'fault protective_stop', 'fault clear', 'state')."
        ),
    ] = None,
    plant: Annotated[
        PlantChoice,
        typer.Option(help="twin: the collision twin's joint-1 physics and contact; kinematic."),
    ] = PlantChoice.twin,
    fake_bridge: Annotated[
        bool,
        typer.Option(
            help="Also run the FDC2214 fake bridge on a pty, fed by the twin's contact force "
            "(its path is logged as bridge_port=... in the ready line)."
        ),
    ] = False,
    seed: Annotated[int, typer.Option(help="Noise seed of the twin plant.")] = 0,
    realtime: Annotated[
        bool,
        typer.Option(
            help="Run the controller clock with SCHED_FIFO (root or CAP_SYS_NICE; falls back "
            "with a warning) and a spinning final wait, for timing benchmarks."
        ),
    ] = False,
) -> None:
    """Run a fake UR10 controller until Ctrl-C: RTDE at the model's rate, speedj/stopj on the
    script port, the twin (or a kinematic plant) at the paper's pose. Port 0 picks a free port
    (logged)."""
    if not logging.getLogger().handlers:
        logging.basicConfig(
            level=logging.INFO, format="%(asctime)s %(levelname)s %(name)s: %(message)s"
        )
    kwargs = {"seed": seed} if plant is PlantChoice.twin else {}
    run_fake_ur(
        host,
        rtde_port,
        script_port,
        model.value,  # type: ignore[arg-type]
        control_port,
        plant_factory(plant.value, **kwargs),
        fake_bridge=fake_bridge,
        realtime=realtime,
    )
