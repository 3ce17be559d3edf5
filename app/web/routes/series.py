"""Time series of a run: channel list, JSON (downsampled per x-range) and CSV."""

from __future__ import annotations

from collections.abc import Iterator
from typing import Annotated

import numpy as np
from fastapi import Path, Query
from fastapi.responses import StreamingResponse
from sqlalchemy.orm import Session

from app.jobs import recordings
from app.services.downsample import downsample
from app.storage import repository as repo
from app.storage.errors import NotFoundError
from app.storage.records import Run
from app.vocabulary import CHANNELS
from app.web.deps import CurrentUser, SessionDep
from app.web.problems import ApiProblem
from app.web.routing import one_hop_router
from app.web.schemas import SeriesInfoOut, SeriesOut

router = one_hop_router(prefix="/runs/{run_id}/series", tags=["series"])

#: The ``channel`` path parameter's description: every named channel with its words and SI unit
#: (app/vocabulary.py, the same words as the pages and the PDF).
CHANNEL_DOC = "a stored or derived channel: " + "; ".join(
    f"`{name}` — {c.label} ({c.unit_si}): {c.meaning}" for name, c in CHANNELS.items()
)
ChannelPath = Annotated[str, Path(description=CHANNEL_DOC)]

#: Largest point budget a client may ask for.
MAX_POINTS_LIMIT = 100_000
_CSV_CHUNK_ROWS = 50_000


def load_channel(session: Session, run: Run, channel: str) -> tuple[np.ndarray, np.ndarray, str]:
    """(t_s, values, units) of a stored or derived channel of ``run``."""
    if channel in recordings.DERIVED_CHANNELS:
        try:
            t, v = recordings.derived_channel(session, run, channel)
        except (NotFoundError, ValueError) as exc:
            raise NotFoundError(f"run {run.id}: channel {channel!r} unavailable ({exc})") from exc
        return t, v, recordings.DERIVED_CHANNELS[channel]
    loaded = repo.load_series(session, run.id, channel)
    t = loaded.t_s if loaded.t_s is not None else np.arange(loaded.values.size, dtype=float)
    return t, loaded.values, loaded.units


@router.get("", response_model=list[SeriesInfoOut])
def list_channels(run_id: int, session: SessionDep, user: CurrentUser) -> list[SeriesInfoOut]:
    """Stored channels (with SHA-256) plus the derived force/deformation channels, each with
    its ``label`` and ``meaning`` from the vocabulary the pages and the PDF use."""
    run = repo.get_run(session, run_id)
    infos = [SeriesInfoOut.of(s) for s in repo.list_series(session, run_id)]
    raw = next((s for s in infos if s.channel == recordings.SENSOR_RAW), None)
    if raw is not None and run.conditions.get("calibration"):
        for name, units in recordings.DERIVED_CHANNELS.items():
            infos.append(
                SeriesInfoOut.model_validate(
                    raw.model_dump()
                    | {
                        "channel": name,
                        "units": units,
                        "dtype": "float64",
                        "codec": "derived",
                        "sha256": None,
                        "stored_bytes": 0,
                        "derived": True,
                    }
                )
            )
    return infos


def _csv_rows(t: np.ndarray, v: np.ndarray, header: str) -> Iterator[str]:
    yield header + "\n"
    for a in range(0, t.size, _CSV_CHUNK_ROWS):
        tt = t[a : a + _CSV_CHUNK_ROWS].tolist()
        vv = v[a : a + _CSV_CHUNK_ROWS].tolist()
        yield "".join(f"{x!r},{y!r}\n" for x, y in zip(tt, vv, strict=True))


@router.get("/{channel}.csv", response_class=StreamingResponse)
def channel_csv(run_id: int, channel: ChannelPath, session: SessionDep, user: CurrentUser):
    """Every sample of a channel as CSV: ``t_s,<channel> [units]``."""
    run = repo.get_run(session, run_id)
    t, v, units = load_channel(session, run, channel)
    name = f"run-{run_id:05d}-{channel}.csv"
    return StreamingResponse(
        _csv_rows(t, v, f"t_s,{channel} [{units}]" if units else f"t_s,{channel}"),
        media_type="text/csv",
        headers={"Content-Disposition": f'attachment; filename="{name}"'},
    )


@router.get("/{channel}", response_model=SeriesOut)
def channel_json(
    run_id: int,
    channel: ChannelPath,
    session: SessionDep,
    user: CurrentUser,
    max_points: Annotated[int, Query(ge=2, le=MAX_POINTS_LIMIT)] = 2000,
    t0_s: Annotated[float | None, Query(allow_inf_nan=False, description="range start, s")] = None,
    t1_s: Annotated[float | None, Query(allow_inf_nan=False, description="range end, s")] = None,
) -> SeriesOut:
    """Samples in ``[t0_s, t1_s]``, MinMaxLTTB-downsampled to ``max_points``, gap breaks as
    ``null``. Stateless: the client asks again for each visible x-range."""
    if t0_s is not None and t1_s is not None and t1_s < t0_s:
        raise ApiProblem(
            422,
            "validation-error",
            "Invalid request",
            f"query.t1_s: must be ≥ t0_s ({t1_s} < {t0_s})",
            field="query.t1_s",
        )
    run = repo.get_run(session, run_id)
    t, v, units = load_channel(session, run, channel)
    d = downsample(t, v, max_points=max_points, t0_s=t0_s, t1_s=t1_s)
    values = [None if not np.isfinite(x) else x for x in d.values.tolist()]
    return SeriesOut(
        run_id=run_id,
        channel=channel,
        units=units,
        n_samples=int(t.size),
        n_in_range=d.n_in_range,
        n_points=int(d.t_s.size),
        max_points=max_points,
        t0_s=t0_s,
        t1_s=t1_s,
        downsampled=d.downsampled,
        t_s=d.t_s.tolist(),
        values=values,
    )
