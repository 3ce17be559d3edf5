"""The simulated devices the embedded worker offers (created once, at ``serve`` start)."""

from __future__ import annotations

from sqlalchemy.orm import Session

from app.core.params import twin_device_calibration
from app.storage import repository as repo
from app.storage.records import Device

SIM_ROBOT_NAME = "UR10 twin"
SIM_SENSOR_NAME = "Forearm surrogate twin (FDC2214)"


def ensure_sim_devices(session: Session) -> tuple[Device, Device]:
    """The simulated robot and sensor (backend ``"sim"``), created with the twin's default
    calibration if missing."""
    found: dict[str, Device] = {}
    for d in repo.list_devices(session, limit=repo.MAX_PAGE_SIZE).items:
        if d.backend == "sim" and d.kind not in found:
            found[d.kind] = d
    robot = found.get("robot") or repo.create_device(
        session, kind="robot", name=SIM_ROBOT_NAME, backend="sim", serial="twin"
    )
    sensor = found.get("sensor")
    if sensor is None:
        sensor = repo.create_device(
            session, kind="sensor", name=SIM_SENSOR_NAME, backend="sim", serial="twin"
        )
        repo.store_device_calibration(
            session, device_id=sensor.id, calibration=twin_device_calibration()
        )
    return robot, sensor
