"""Velocity-net models: list, get, download the artefact, train from a campaign."""

from __future__ import annotations

from fastapi.responses import Response

from app.storage import repository as repo
from app.storage.errors import NotFoundError
from app.web.deps import CurrentUser, JobsDep, PageDep, SessionDep
from app.web.problems import ApiProblem
from app.web.routing import one_hop_router
from app.web.schemas import AcceptedOut, ModelOut, PageOut, TrainModelIn

router = one_hop_router(prefix="/models", tags=["models"])


@router.get("", response_model=PageOut[ModelOut])
def list_models(session: SessionDep, page: PageDep, user: CurrentUser) -> PageOut[ModelOut]:
    """Models, newest first."""
    p = repo.list_velocity_models(session, limit=page.limit, offset=page.offset)
    return PageOut(
        items=[ModelOut.of(m) for m in p.items], total=p.total, limit=p.limit, offset=p.offset
    )


@router.get("/{model_id}", response_model=ModelOut)
def get_model(model_id: int, session: SessionDep, user: CurrentUser) -> ModelOut:
    """A model with its training metadata and CV scores (null until the CV task ran)."""
    return ModelOut.of(repo.get_velocity_model(session, model_id))


@router.get("/{model_id}/artefact", response_class=Response)
def download_artefact(model_id: int, session: SessionDep, user: CurrentUser) -> Response:
    """The safetensors file (SHA-256 checked; also in the ``X-Content-SHA256`` header)."""
    model = repo.get_velocity_model(session, model_id)
    blob = repo.load_velocity_model_artefact(session, model_id)
    return Response(
        blob,
        media_type="application/octet-stream",
        headers={
            "Content-Disposition": f'attachment; filename="velocity-net-{model_id}.safetensors"',
            "X-Content-SHA256": model.sha256,
        },
    )


@router.post("", response_model=AcceptedOut, status_code=202)
def train_model(body: TrainModelIn, session: SessionDep, jobs: JobsDep, user: CurrentUser):
    """Queue training a new model from a campaign's done, drift-free, uncompensated runs."""
    try:
        repo.get_campaign(session, body.campaign_id)
    except NotFoundError:
        raise ApiProblem(
            422,
            "validation-error",
            "Invalid request",
            f"body.campaign_id: campaign {body.campaign_id} does not exist",
            field="body.campaign_id",
        ) from None
    jobs.enqueue_train_from(body.campaign_id, body.name)
    return AcceptedOut(detail=f"training {body.name!r} from campaign {body.campaign_id} queued")
