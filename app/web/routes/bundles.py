"""Recording bundles (``driftguard-run/1``): download a run or a campaign, upload a bundle."""

from __future__ import annotations

import tempfile
from pathlib import Path
from typing import Annotated

from fastapi import File, Form, UploadFile
from fastapi.responses import Response

from app.bundles import read_case, write_bundle, write_case
from app.jobs import campaigns as cj
from app.jobs.headline import stored as stored_headline
from app.jobs.recordings import run_to_bundle
from app.services.imports import import_bundles
from app.storage import repository as repo
from app.web.deps import CurrentUser, SessionDep
from app.web.problems import ApiProblem
from app.web.routing import one_hop_router
from app.web.schemas import CampaignOut, RunOut, UploadOut

router = one_hop_router(tags=["bundles"])

#: Largest bundle upload (the zip as sent), bytes.
MAX_UPLOAD_BYTES = 256 * 1024 * 1024
#: Largest file inside an uploaded bundle, and the most its files may inflate to in all, bytes
#: (a 10 min recording at 500 Hz is ≈ 60 MB of robot.csv).
MAX_UPLOAD_FILE_BYTES = 256 * 1024 * 1024
MAX_UPLOAD_INFLATED_BYTES = 1024 * 1024 * 1024


ZIP = "application/zip"


def _zip_response(data: bytes, filename: str) -> Response:
    return Response(
        data, media_type=ZIP, headers={"Content-Disposition": f'attachment; filename="{filename}"'}
    )


@router.get("/runs/{run_id}/bundle.zip", response_class=Response)
def download_run_bundle(run_id: int, session: SessionDep, user: CurrentUser) -> Response:
    """One run as a bundle zip (run.json, robot.csv, sensor.csv, controller.csv)."""
    run = repo.get_run(session, run_id)
    if run.status != "done":
        raise ApiProblem(409, "no-data", "No recording", f"run {run_id} is {run.status!r}")
    campaign = repo.get_campaign(session, run.campaign_id)
    bundle = run_to_bundle(session, run, body_region=campaign.body_region or "")
    with tempfile.TemporaryDirectory() as tmp:
        path = write_bundle(bundle, Path(tmp) / "run.zip")
        data = path.read_bytes()
    return _zip_response(data, f"run-{run_id:05d}.zip")


@router.get("/campaigns/{campaign_id}/bundle.zip", response_class=Response)
def download_campaign_bundle(campaign_id: int, session: SessionDep, user: CurrentUser) -> Response:
    """Every done run of a campaign (latest attempts) as a case zip, one folder per run."""
    campaign = repo.get_campaign(session, campaign_id)
    runs = [r for r in cj.latest_attempts(cj.all_runs(session, campaign_id)) if r.status == "done"]
    if not runs:
        raise ApiProblem(409, "no-data", "No recording", f"campaign {campaign_id} has no done run")
    bundles = [run_to_bundle(session, r, body_region=campaign.body_region or "") for r in runs]
    names = [b.name for b in bundles]
    if len(set(names)) != len(names):
        for b, r in zip(bundles, runs, strict=True):
            b.name = f"run-{r.id:05d}"
    with tempfile.TemporaryDirectory() as tmp:
        data = write_case(bundles, Path(tmp) / "case.zip").read_bytes()
    return _zip_response(data, f"campaign-{campaign_id:05d}.zip")


@router.post("/bundles", response_model=UploadOut, status_code=201)
def upload_bundle(
    session: SessionDep,
    user: CurrentUser,
    file: Annotated[UploadFile, File(description="a run or case as .zip")],
    campaign_id: Annotated[int | None, Form(ge=1)] = None,
    name: Annotated[str | None, Form(max_length=200)] = None,
) -> UploadOut:
    """Validate and store a bundle (a run or a case of runs) as done runs, atomically.

    Without ``campaign_id`` a new campaign (preset ``upload``) is created. Any problem answers
    422 problem+json naming the file, line and column; nothing is stored then.
    """
    filename = file.filename or "upload.zip"
    if not filename.lower().endswith(".zip"):
        raise ApiProblem(
            422,
            "invalid-bundle",
            "Invalid recording bundle",
            f"file: {filename!r} is not a .zip",
            field="body.file",
            file=filename,
        )
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "upload.zip"
        with path.open("wb") as out:
            copied = 0
            while chunk := file.file.read(1 << 20):
                copied += len(chunk)
                if copied > MAX_UPLOAD_BYTES:
                    raise ApiProblem(
                        413,
                        "too-large",
                        "File too large",
                        f"file: {filename} is larger than {MAX_UPLOAD_BYTES} bytes",
                        field="body.file",
                    )
                out.write(chunk)
        bundles = read_case(
            path,
            max_bytes=MAX_UPLOAD_FILE_BYTES,
            max_total_bytes=MAX_UPLOAD_INFLATED_BYTES,
            display=Path(filename).name,
        )
    campaign, runs = import_bundles(
        session,
        bundles,
        source_file=filename,
        campaign_id=campaign_id,
        name=name or Path(filename).stem,
    )
    return UploadOut(
        campaign=CampaignOut.of(campaign, stored_headline(session, campaign.id)),
        runs=[RunOut.of(r) for r in runs],
    )
