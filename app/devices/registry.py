"""One registry of the stored device backends: what a backend name in the store means.

A stored device is a kind (robot or sensor), a backend name and a JSON config. Each backend
name has one :class:`BackendSpec` here, and every place that needs to know a backend reads it:
the device API's validation (:func:`app.devices.stored_config.validate_device`), the typed
configs (:func:`~app.devices.stored_config.robot_device`, ``sensor_config``), the robot/sensor
pairing of a cell (:func:`~app.devices.stored_config.check_pairing`), the job system's executors
(:func:`app.jobs.system.default_executors` maps :attr:`BackendSpec.executor` to an executor),
whether a campaign's runs are physical, and the device check (:mod:`app.devices.check`).

The built-in backends (:mod:`app.devices.builtin_backends`) are registered when the package
``app.devices`` is first imported. A new arm is a module that defines its config class, its
:class:`~app.devices.base.Robot` (registered with :func:`~app.devices.base.register_backend`)
and calls :func:`register` with its spec — no existing module changes
(``tests/test_backend_registry.py`` registers a toy 7-joint arm that way). The driver class
is looked up by config class through :data:`app.devices.base.ROBOT_BACKENDS`; this registry
is about stored names.
"""

from __future__ import annotations

import threading
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from typing import Any, Literal

Kind = Literal["robot", "sensor"]
#: How the job system executes a robot's runs: ``"twin"`` batched in-process simulation,
#: ``"cell"`` one run at a time in real time through the run executor (a robot and a sensor).
ExecutorKind = Literal["twin", "cell"]


@dataclass(frozen=True)
class BackendSpec:
    """What a stored backend name means.

    Attributes:
        name: the stored backend name (``"ur"``).
        kind: ``"robot"`` or ``"sensor"``.
        label: a short human name for drop-downs and reports.
        config_cls: the typed driver config the stored JSON becomes; ``None``: the backend
            takes no config (the twin: it runs batched, not through a driver).
        hardware: it drives real hardware: stricter rules (a robot needs a joint window and a
            state timeout of at most 3 cycles; a sensor may stand in a real robot's cell).
        executor: robots only: how the job system runs this robot's runs (``None``: its runs
            cannot be executed, the device is a record only). Runs of a ``"cell"`` robot are
            *physical* runs (real time, through the run executor), a fake one's included.
        pairs_with: robots only: the sensor backends a cell of this robot accepts; ``None``:
            any sensor backend that is :attr:`hardware`.
        own_sensor: robots only: the sensor the robot brings itself, named (the fake UR's
            ``"fake FDC2214 bridge"``), so a cell may name no sensor device; ``""``: none.
        parse: stored JSON config → typed config, raising
            :class:`~app.devices.stored_config.DeviceConfigError` naming the field; ``None``:
            validate the JSON straight into :attr:`config_cls`.
        n_joints: robots only: joints reported per state.
        model: robots only: the arm and controller said in reports (``"UR10 CB3"``).
        arm: robots only: the arm whose rating the limits are checked against (``"UR10"``);
            ``""``: :attr:`model`.
        rated_speed_deg_s: robots only: each joint's rated speed (°/s); a stored speed limit
            above it is refused. ``None``: not stated (a hardware robot then still needs a
            joint window).
        joint_range_rad: robots only: the joints' range ±rad a stored joint window must lie in.
    """

    name: str
    kind: Kind
    label: str
    config_cls: type | None = None
    hardware: bool = False
    executor: ExecutorKind | None = None
    pairs_with: frozenset[str] | None = None
    own_sensor: str = ""
    parse: Callable[[Mapping[str, Any]], Any] | None = None
    n_joints: int = 6
    model: str = ""
    arm: str = ""
    rated_speed_deg_s: tuple[float, ...] | None = None
    joint_range_rad: float | None = None

    def __post_init__(self) -> None:
        if self.kind not in ("robot", "sensor"):
            raise ValueError(f"backend {self.name!r}: kind must be robot or sensor")
        if self.kind == "sensor" and (self.executor or self.pairs_with or self.own_sensor):
            raise ValueError(f"sensor backend {self.name!r}: executor/pairing are robot fields")
        if self.n_joints < 1:
            raise ValueError(f"backend {self.name!r}: n_joints must be positive")
        if self.rated_speed_deg_s is not None and len(self.rated_speed_deg_s) != self.n_joints:
            raise ValueError(f"backend {self.name!r}: rated_speed_deg_s needs n_joints values")
        if self.rated_speed_deg_s is not None and self.joint_range_rad is None:
            raise ValueError(f"backend {self.name!r}: a rating needs joint_range_rad too")

    @property
    def driven(self) -> bool:
        """Whether its runs go through a driver (a typed config and the cell executor)."""
        return self.config_cls is not None and self.executor == "cell"

    def accepts_sensor(self, sensor: BackendSpec | None, sensor_name: str | None) -> bool:
        """Whether a cell of this robot may use the sensor backend ``sensor_name`` (its spec,
        ``None`` when unknown); ``sensor_name`` ``None``: the cell names no sensor device."""
        if sensor_name is None:
            return bool(self.own_sensor)
        if self.pairs_with is not None:
            return sensor_name in self.pairs_with
        return sensor is not None and sensor.hardware


_LOCK = threading.Lock()
_SPECS: dict[tuple[Kind, str], BackendSpec] = {}


def register(spec: BackendSpec, *, replace: bool = False) -> BackendSpec:
    """Add ``spec``; a second spec of the same kind and name is refused unless ``replace``."""
    with _LOCK:
        key = (spec.kind, spec.name)
        if key in _SPECS and not replace and _SPECS[key] != spec:
            raise ValueError(f"a {spec.kind} backend named {spec.name!r} is registered")
        _SPECS[key] = spec
    return spec


def unregister(kind: Kind, name: str) -> None:
    """Remove a backend (tests that register a toy one clean up with this)."""
    with _LOCK:
        _SPECS.pop((kind, name), None)


def specs(kind: Kind | None = None) -> list[BackendSpec]:
    """Every registered backend (of ``kind``), by name."""
    with _LOCK:
        found = [s for (k, _), s in _SPECS.items() if kind is None or k == kind]
    return sorted(found, key=lambda s: (s.kind, s.name))


def spec(kind: Kind, name: str) -> BackendSpec | None:
    """The spec of backend ``name`` of ``kind``, or ``None`` when no such backend is known."""
    with _LOCK:
        return _SPECS.get((kind, name))


def names(kind: Kind, where: Callable[[BackendSpec], bool] = lambda s: True) -> list[str]:
    """Names of the registered ``kind`` backends for which ``where`` holds, sorted."""
    return [s.name for s in specs(kind) if where(s)]


def physical_runs(robot_backend: str) -> bool:
    """Whether a campaign on this robot backend makes physical runs (real time, through the run
    executor); an unknown name counts as physical (a device no driver claims is not the twin)."""
    s = spec("robot", robot_backend)
    return True if s is None else s.executor != "twin"
