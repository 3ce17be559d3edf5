"""Campaign search shared by the list page and ``GET /api/v1/campaigns``: by name, device and
creation date (UTC days)."""

from __future__ import annotations

import datetime as dt
from dataclasses import dataclass
from urllib.parse import urlencode

#: Longest name fragment searched for (characters).
MAX_QUERY_CHARS = 200


class SearchError(ValueError):
    """A search parameter that cannot be followed; ``field`` names it (``query.<name>``)."""

    def __init__(self, field: str, message: str):
        super().__init__(f"{field}: {message}")
        self.field = field


def _midnight_utc_s(day: dt.date) -> float:
    return dt.datetime(day.year, day.month, day.day, tzinfo=dt.UTC).timestamp()


@dataclass(frozen=True)
class CampaignSearch:
    """``q``: part of the name (case-insensitive); ``device_id``: the robot or the sensor;
    ``created_from`` / ``created_to``: first and last day of creation (UTC, both included)."""

    q: str | None = None
    device_id: int | None = None
    created_from: dt.date | None = None
    created_to: dt.date | None = None

    def __post_init__(self):
        if self.q is not None and len(self.q) > MAX_QUERY_CHARS:
            raise SearchError("query.q", f"at most {MAX_QUERY_CHARS} characters")
        if self.created_from and self.created_to and self.created_to < self.created_from:
            raise SearchError(
                "query.created_to",
                f"{self.created_to.isoformat()} is before created_from "
                f"{self.created_from.isoformat()}",
            )

    @property
    def active(self) -> bool:
        return any(
            v not in (None, "")
            for v in (self.q, self.device_id, self.created_from, self.created_to)
        )

    def repo_kwargs(self) -> dict:
        """Keyword arguments of :func:`app.storage.repository.list_campaigns`."""
        return {
            "name_contains": self.q or None,
            "device_id": self.device_id,
            "created_from_s": None
            if self.created_from is None
            else _midnight_utc_s(self.created_from),
            "created_before_s": None
            if self.created_to is None
            else _midnight_utc_s(self.created_to + dt.timedelta(days=1)),
        }

    def query(self) -> str:
        """The search as a query string (``&``-joined, no leading ``?``; empty when none)."""
        pairs = {
            "q": self.q or None,
            "device_id": self.device_id,
            "created_from": self.created_from.isoformat() if self.created_from else None,
            "created_to": self.created_to.isoformat() if self.created_to else None,
        }
        return urlencode({k: v for k, v in pairs.items() if v is not None})
