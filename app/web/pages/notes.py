"""The notes forms of the run and campaign pages (app.services.notes)."""

from __future__ import annotations

from typing import Annotated

from fastapi import APIRouter, Form, Request

from app.services import notes as notes_service
from app.web.auth import client_address
from app.web.deps import CurrentUser
from app.web.pages.common import PageRoute, render, see_other

router = APIRouter(route_class=PageRoute)


def _add(request: Request, kind: str, subject_id: int, text: str, user, back: str):
    sf = request.app.state.runtime.session_factory
    try:
        notes_service.add_note(sf, kind, subject_id, user.name, text, client_address(request.scope))
    except notes_service.NoteError as exc:
        detail = f"The note was not kept: {exc}"
        return render(request, "error.html", {"detail": detail}, status_code=422)
    return see_other(f"{back}#notes")


@router.post("/runs/{run_id}/notes")
def run_note(
    request: Request,
    run_id: int,
    user: CurrentUser,
    text: Annotated[str, Form(max_length=notes_service.MAX_NOTE_CHARS * 2)] = "",
):
    """Add a note to a run, back to its page."""
    return _add(request, "run", run_id, text, user, f"/runs/{run_id}")


@router.post("/campaigns/{campaign_id}/notes")
def campaign_note(
    request: Request,
    campaign_id: int,
    user: CurrentUser,
    text: Annotated[str, Form(max_length=notes_service.MAX_NOTE_CHARS * 2)] = "",
):
    """Add a note to a campaign, back to its page."""
    return _add(request, "campaign", campaign_id, text, user, f"/campaigns/{campaign_id}")
