"""Stored device JSON → typed configs: the validation helpers, with errors that name the field
(``config.limits.max_speed_rad_s: ...``). Shared by :mod:`app.devices.stored_config` and the
backends' own parsers (:mod:`app.devices.builtin_backends`)."""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping
from typing import Any

from pydantic import TypeAdapter, ValidationError


class DeviceConfigError(ValueError):
    """A stored device config that does not describe a usable device; the message names the
    field (``config.limits.max_speed_rad_s: ...``)."""


def loc(loc: tuple[Any, ...]) -> str:
    return ".".join(["config", *(str(p) for p in loc)])


def check_keys(config: Mapping[str, Any], allowed: set[str] | frozenset[str], where: str) -> None:
    unknown = sorted(set(config) - set(allowed))
    if unknown:
        raise DeviceConfigError(
            f"{where}: unknown key(s) {', '.join(map(repr, unknown))} "
            f"(allowed: {', '.join(sorted(allowed))})"
        )


def validate(
    cls: type, config: Mapping[str, Any], backend: str, under: tuple[str, ...] = ()
) -> Any:
    """``config`` as a ``cls``; errors name the field, below ``config.<under>``."""
    try:
        return TypeAdapter(cls).validate_python(dict(config))
    except ValidationError as exc:
        first = exc.errors()[0]
        more = f" (and {exc.error_count() - 1} more)" if exc.error_count() > 1 else ""
        raise DeviceConfigError(
            f"{backend} device {loc((*under, *first['loc']))}: {first['msg']}{more}"
        ) from exc


def fields_of(cls: type) -> set[str]:
    return {f.name for f in dataclasses.fields(cls)}
