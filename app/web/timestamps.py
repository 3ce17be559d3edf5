"""ISO 8601 companions of the API's Unix-second timestamps.

Every record's ``*_at`` field stays a float of Unix seconds (rigs already read it); beside
each one the JSON carries ``*_at_utc``: the same instant as ISO 8601 in UTC with its offset
(``2026-12-23T12:52:35.123456+00:00``), or ``null`` where the float is ``null``. The mixins
below add those companions as Pydantic computed fields, so they are in the OpenAPI schema too.
"""

from __future__ import annotations

import math
from datetime import UTC, datetime

from pydantic import BaseModel, computed_field


def utc_iso(epoch_s: float | None) -> str | None:
    """Unix seconds → ISO 8601 UTC with offset (microseconds); ``None`` (or a non-finite
    value) → ``None``."""
    if epoch_s is None or not math.isfinite(float(epoch_s)):
        return None
    return datetime.fromtimestamp(float(epoch_s), tz=UTC).isoformat(timespec="microseconds")


_DOC = "{field} as ISO 8601 UTC with offset, e.g. 2026-12-23T12:52:35.123456+00:00"


class CreatedUtc(BaseModel):
    """Adds ``created_at_utc`` to a model with ``created_at`` (Unix s)."""

    @computed_field(description=_DOC.format(field="created_at"))  # type: ignore[prop-decorator]
    @property
    def created_at_utc(self) -> str | None:
        return utc_iso(self.created_at)  # type: ignore[attr-defined]


class UpdatedUtc(BaseModel):
    """Adds ``updated_at_utc`` to a model with ``updated_at`` (Unix s)."""

    @computed_field(description=_DOC.format(field="updated_at"))  # type: ignore[prop-decorator]
    @property
    def updated_at_utc(self) -> str | None:
        return utc_iso(self.updated_at)  # type: ignore[attr-defined]


class LifecycleUtc(BaseModel):
    """Adds ``queued_at_utc``, ``started_at_utc``, ``finished_at_utc`` (Unix s → ISO 8601)."""

    @computed_field(description=_DOC.format(field="queued_at"))  # type: ignore[prop-decorator]
    @property
    def queued_at_utc(self) -> str | None:
        return utc_iso(self.queued_at)  # type: ignore[attr-defined]

    @computed_field(description=_DOC.format(field="started_at"))  # type: ignore[prop-decorator]
    @property
    def started_at_utc(self) -> str | None:
        return utc_iso(self.started_at)  # type: ignore[attr-defined]

    @computed_field(description=_DOC.format(field="finished_at"))  # type: ignore[prop-decorator]
    @property
    def finished_at_utc(self) -> str | None:
        return utc_iso(self.finished_at)  # type: ignore[attr-defined]


class AtUtc(BaseModel):
    """Adds ``at_utc`` to a model whose instant is ``at`` or ``at_s`` (Unix s)."""

    @computed_field(description=_DOC.format(field="at / at_s"))  # type: ignore[prop-decorator]
    @property
    def at_utc(self) -> str | None:
        at = getattr(self, "at", None)
        return utc_iso(getattr(self, "at_s", None) if at is None else at)
