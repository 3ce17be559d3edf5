"""Notes on runs and campaigns: free text by a signed-in user, kept as entries of the audit log
(action ``note``, subject ``run:<id>`` or ``campaign:<id>``, the text in ``detail``).

So a note is hash-chained and append-only like the rest of the evidence — it can be added to,
never edited or deleted — ``driftguard verify`` covers it, and the PDF's audit entries about a
campaign include its notes.
"""

from __future__ import annotations

import unicodedata
from dataclasses import dataclass

from sqlalchemy.orm import Session

from app.storage import audit
from app.storage import repository as repo

#: Longest note (characters).
MAX_NOTE_CHARS = 2000
#: What a note can be about.
SUBJECT_KINDS = ("run", "campaign")
NOTE_ACTION = "note"


class NoteError(ValueError):
    """A note that cannot be kept; ``field`` names what is wrong."""

    def __init__(self, field: str, message: str) -> None:
        super().__init__(f"{field}: {message}")
        self.field = field


@dataclass(frozen=True)
class Note:
    """One note: its audit entry id, when (Unix s), who, what."""

    id: int
    at_s: float
    author: str
    text: str


def clean_text(text: str) -> str:
    """The note's text, stripped; NoteError when empty, too long or with control characters
    other than line breaks and tabs."""
    text = (text or "").strip()
    if not text:
        raise NoteError("text", "a note needs some text")
    if len(text) > MAX_NOTE_CHARS:
        raise NoteError("text", f"{len(text)} characters; at most {MAX_NOTE_CHARS}")
    bad = [c for c in text if unicodedata.category(c) == "Cc" and c not in "\n\t"]
    if bad:
        raise NoteError("text", f"control character U+{ord(bad[0]):04X} is not allowed")
    return text


def subject_of(kind: str, subject_id: int) -> str:
    if kind not in SUBJECT_KINDS:
        raise NoteError("kind", f"{kind!r} is not one of {', '.join(SUBJECT_KINDS)}")
    return f"{kind}:{int(subject_id)}"


def add_note(
    session_factory, kind: str, subject_id: int, author: str, text: str, source: str = ""
) -> Note:
    """Keep a note on run or campaign ``subject_id`` (NotFoundError when there is none)."""
    subject = subject_of(kind, subject_id)
    text = clean_text(text)
    with session_factory() as s:
        (repo.get_run if kind == "run" else repo.get_campaign)(s, subject_id)
    row = audit.record(session_factory, author, NOTE_ACTION, subject, source, {"text": text})
    if row is None:
        raise RuntimeError(f"the note on {subject} could not be written to the audit log")
    return Note(id=row.id, at_s=row.at, author=row.actor, text=text)


def list_notes(session: Session, kind: str, subject_id: int) -> list[Note]:
    """The notes on a run or campaign, oldest first."""
    rows = audit.entries_with_action(session, NOTE_ACTION, [subject_of(kind, subject_id)], 10_000)
    return [
        Note(id=r.id, at_s=r.at, author=r.actor, text=str((r.detail or {}).get("text", "")))
        for r in rows
    ]
