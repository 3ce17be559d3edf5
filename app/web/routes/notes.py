"""Notes on runs and campaigns (app.services.notes): read by viewers, added by engineers."""

from __future__ import annotations

from fastapi import Request
from pydantic import BaseModel, Field

from app.services import notes as notes_service
from app.storage import repository as repo
from app.web.auth import client_address
from app.web.deps import CurrentUser, SessionDep
from app.web.problems import ApiProblem
from app.web.routing import one_hop_router
from app.web.timestamps import AtUtc

router = one_hop_router(tags=["notes"])


class NoteIn(BaseModel):
    """A note's text (1–2000 characters; line breaks and tabs kept)."""

    text: str = Field(min_length=1, max_length=notes_service.MAX_NOTE_CHARS)


class NoteOut(AtUtc):
    """A note: its audit entry ``id``, ``at_s`` (Unix s; ``at_utc`` the same as ISO 8601),
    ``author``, ``text``."""

    id: int
    at_s: float
    author: str
    text: str


def _add(request: Request, kind: str, subject_id: int, body: NoteIn, user) -> NoteOut:
    sf = request.app.state.runtime.session_factory
    try:
        note = notes_service.add_note(
            sf, kind, subject_id, user.name, body.text, client_address(request.scope)
        )
    except notes_service.NoteError as exc:
        raise ApiProblem(
            422, "invalid-note", "Invalid note", str(exc), field=f"body.{exc.field}"
        ) from None
    return NoteOut(**vars(note))


def _list(session, kind: str, subject_id: int) -> list[NoteOut]:
    (repo.get_run if kind == "run" else repo.get_campaign)(session, subject_id)  # 404
    return [NoteOut(**vars(n)) for n in notes_service.list_notes(session, kind, subject_id)]


@router.get("/runs/{run_id}/notes", response_model=list[NoteOut])
def run_notes(run_id: int, session: SessionDep, user: CurrentUser) -> list[NoteOut]:
    """The run's notes, oldest first."""
    return _list(session, "run", run_id)


@router.post("/runs/{run_id}/notes", response_model=NoteOut, status_code=201)
def add_run_note(request: Request, run_id: int, body: NoteIn, user: CurrentUser) -> NoteOut:
    """Add a note to a run (kept in the audit log: never edited or deleted)."""
    return _add(request, "run", run_id, body, user)


@router.get("/campaigns/{campaign_id}/notes", response_model=list[NoteOut])
def campaign_notes(campaign_id: int, session: SessionDep, user: CurrentUser) -> list[NoteOut]:
    """The campaign's notes, oldest first."""
    return _list(session, "campaign", campaign_id)


@router.post("/campaigns/{campaign_id}/notes", response_model=NoteOut, status_code=201)
def add_campaign_note(
    request: Request, campaign_id: int, body: NoteIn, user: CurrentUser
) -> NoteOut:
    """Add a note to a campaign (kept in the audit log: never edited or deleted)."""
    return _add(request, "campaign", campaign_id, body, user)
