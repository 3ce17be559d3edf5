"""Sim-vs-real mismatch analysis of stored runs, as a queued job (issue 5).

The analysis (:class:`app.mismatch.analyse.MismatchAnalyser`) takes seconds to tens of seconds
per campaign, so it runs as a task with an integer-id payload: ``mismatch_campaign(cid)`` on
the campaign's done runs (latest attempts, or the ``run_ids`` chosen when it was requested) or
``mismatch_run(rid)`` on one done run. Stored runs, simulated or uploaded, go through the same
path as the CLI: :func:`app.jobs.recordings.run_to_bundle` → the bundle reader's
:class:`~app.bundles.RunBundle` → :func:`app.mismatch.replay.run_data_from_bundle`.

The state and result are a row of the ``analyses`` table (:mod:`app.storage.analyses`, kind
:data:`MISMATCH_KEY`, the campaign or run as subject, ``run_ids`` as its parameters, the packed
overlays as its overlay blob), read and written here as one *entry* dict::

    {"status": "queued" | "running" | "done" | "failed", "scope": "campaign" | "run",
     "run_ids": [...], "queued_at", "started_at", "finished_at" (epoch s), "error",
     "result": <the JSON of ``driftguard mismatch --json``>, "overlays": [...]}

(Until migration 0004 the entry lived in ``campaign.config["mismatch"]`` /
``run.conditions["mismatch"]``; the migration moved every stored one into the table.)

``result`` is :meth:`MismatchAnalyser.to_dict` with non-finite numbers as ``null`` (plus
``run_ids_by_name``: bundle name → stored run id); ``overlays`` holds, per run and channel,
:meth:`MismatchAnalyser.overlays` (every few samples) packed by :func:`pack_overlays` —
times, recording and the residuals before/after as zlib-compressed float32 in base64, about a
fifth of the JSON lists — so that the record stays small; :func:`unpack_overlays` gives lists
back (recording, baseline twin, final twin, both residuals) for the page and the PDF figure.
"""

from __future__ import annotations

import base64
import math
import time
import traceback
import zlib
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

from app.core.geometry import unmodelled_arm
from app.jobs import campaigns as cj
from app.jobs.recordings import run_to_bundle
from app.storage import analyses
from app.storage import repository as repo
from app.storage.records import Analysis, Run

MISMATCH_KEY = "mismatch"
#: An analysis queued or running for longer than this (s) is considered lost (e.g. the worker
#: died) and may be requested again.
STALE_AFTER_S = 1800.0
#: Most samples per run and channel kept in the stored overlays.
MAX_OVERLAY_POINTS = 600
#: Most runs in one campaign analysis (the fit's cost grows with the number of runs).
MAX_RUNS = 60


class MismatchRequestError(Exception):
    """A request the analysis cannot honour: ``slug`` names the reason (409 on the API)."""

    def __init__(self, slug: str, title: str, detail: str) -> None:
        super().__init__(detail)
        self.slug = slug
        self.title = title
        self.detail = detail


# --- JSON ------------------------------------------------------------------------------------


def jsonable(value: Any) -> Any:
    """A plain-JSON copy: numpy scalars/arrays → Python, non-finite floats → None."""
    if isinstance(value, Mapping):
        return {str(k): jsonable(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [jsonable(v) for v in value]
    if isinstance(value, np.ndarray):
        return jsonable(value.tolist())
    if isinstance(value, np.generic):
        return jsonable(value.item())
    if isinstance(value, float) and not math.isfinite(value):
        return None
    return value


# --- overlays ----------------------------------------------------------------------------------

_PACKED = "f32-zlib-b64"


def _pack(values: Sequence[float] | np.ndarray) -> str:
    raw = np.asarray(values, dtype="<f4").tobytes()
    return base64.b64encode(zlib.compress(raw, 6)).decode("ascii")


def _unpack(text: str) -> list[float | None]:
    a = np.frombuffer(zlib.decompress(base64.b64decode(text)), dtype="<f4").astype(float)
    return [float(v) if math.isfinite(v) else None for v in a]


def pack_overlays(overlays: Sequence[Mapping[str, Any]]) -> list[dict[str, Any]]:
    """Compact stored form of :meth:`MismatchAnalyser.overlays` (see the module docstring).

    The residuals are packed themselves (not recomputed from the float32 traces), so they
    keep their precision where the signal is large (e.g. joint position in rad)."""
    out = []
    for ov in overlays:
        channels = {}
        for ch, d in ov.items():
            if not isinstance(d, Mapping):
                continue
            rec = np.asarray(d["recorded"], float)
            channels[ch] = {
                "t_s": _pack(d["t_s"]),
                "recorded": _pack(rec),
                "residual_baseline": _pack(rec - np.asarray(d["baseline"], float)),
                "residual_final": _pack(rec - np.asarray(d["final"], float)),
            }
        out.append(
            {"run": ov.get("run"), "run_id": ov.get("run_id"), "encoding": _PACKED, **channels}
        )
    return out


def unpack_overlays(packed: Sequence[Mapping[str, Any]] | None) -> list[dict[str, Any]]:
    """Per run: ``{"run", "run_id", <channel>: {"t_s", "recorded", "baseline", "final",
    "residual_baseline", "residual_final"}}`` as plain lists (None for a gap)."""
    out = []
    for ov in packed or ():
        run: dict[str, Any] = {"run": ov.get("run"), "run_id": ov.get("run_id")}
        for ch, d in ov.items():
            if not isinstance(d, Mapping):
                continue
            rec = _unpack(d["recorded"])
            rb = _unpack(d["residual_baseline"])
            rf = _unpack(d["residual_final"])
            run[ch] = {
                "t_s": _unpack(d["t_s"]),
                "recorded": rec,
                "baseline": _minus(rec, rb),
                "final": _minus(rec, rf),
                "residual_baseline": rb,
                "residual_final": rf,
            }
        out.append(run)
    return out


def _minus(a: Sequence[float | None], b: Sequence[float | None]) -> list[float | None]:
    return [None if x is None or y is None else x - y for x, y in zip(a, b, strict=True)]


# --- state -----------------------------------------------------------------------------------


def _entry(row: Analysis | None) -> dict[str, Any] | None:
    if row is None:
        return None
    return {
        "status": row.status,
        "scope": row.subject_kind,
        "run_ids": [int(i) for i in row.parameters.get("run_ids") or []],
        "queued_at": row.queued_at,
        "started_at": row.started_at,
        "finished_at": row.finished_at,
        "error": row.error,
        "result": row.result,
        "overlays": row.overlay,
    }


def campaign_analysis(session, campaign_id: int) -> dict[str, Any] | None:
    """The stored analysis entry of a campaign (None if never requested)."""
    return _entry(analyses.get(session, MISMATCH_KEY, "campaign", campaign_id))


def run_analysis(session, run_id: int) -> dict[str, Any] | None:
    """The stored analysis entry of a run (None if never requested)."""
    return _entry(analyses.get(session, MISMATCH_KEY, "run", run_id))


def store_entry(session, scope: str, target_id: int, entry: Mapping[str, Any]) -> None:
    analyses.put(
        session,
        MISMATCH_KEY,
        scope,
        target_id,
        status=str(entry["status"]),
        parameters={"run_ids": [int(i) for i in entry.get("run_ids") or []]},
        result=entry.get("result"),
        overlay=entry.get("overlays"),
        error=entry.get("error"),
        queued_at=float(entry.get("queued_at") or time.time()),
        started_at=entry.get("started_at"),
        finished_at=entry.get("finished_at"),
    )


def _load_entry(session, scope: str, target_id: int) -> dict[str, Any] | None:
    if scope == "campaign":
        repo.get_campaign(session, target_id)  # NotFoundError for an unknown id
        return campaign_analysis(session, target_id)
    repo.get_run(session, target_id)
    return run_analysis(session, target_id)


def analysis_entry(session, scope: str, target_id: int) -> dict[str, Any] | None:
    """The stored entry of ``scope`` (``"campaign"``/``"run"``) ``target_id`` (NotFoundError
    for an unknown id; None when no analysis was requested)."""
    return _load_entry(session, scope, target_id)


def in_progress(entry: Mapping[str, Any] | None) -> bool:
    if not entry or entry.get("status") not in ("queued", "running"):
        return False
    since = entry.get("started_at") or entry.get("queued_at") or 0.0
    return time.time() - float(since) < STALE_AFTER_S


# --- selection of runs -----------------------------------------------------------------------


def campaign_done_runs(session, campaign_id: int) -> list[Run]:
    """The campaign's done runs (latest attempts), in campaign order."""
    return [r for r in cj.latest_attempts(cj.all_runs(session, campaign_id)) if r.status == "done"]


def run_joint_count(run: Run) -> int:
    """The joints of the arm a stored run recorded (an imported bundle states them; a run
    DriftGuard made has one pose angle per joint)."""
    stored = run.conditions.get("bundle")
    if isinstance(stored, Mapping) and isinstance(stored.get("meta"), Mapping):
        stated = stored["meta"].get("n_joints")
        return int(stated) if isinstance(stated, int) and not isinstance(stated, bool) else 6
    pose = run.conditions.get("pose_deg")
    return len(pose) if isinstance(pose, list | tuple) and pose else 6


def check_modelled(runs: Sequence[Run]) -> None:
    """Refuse (``not-analysable``) runs of an arm the analysis's twin does not model."""
    for run in runs:
        if (why := unmodelled_arm(run_joint_count(run))) is not None:
            raise MismatchRequestError("not-analysable", "Arm not modelled", f"run {run.id}: {why}")


def choose_runs(session, campaign_id: int, run_ids: Sequence[int] | None) -> list[int]:
    done = campaign_done_runs(session, campaign_id)
    if run_ids:
        by_id = {r.id: r for r in cj.all_runs(session, campaign_id)}
        missing = [i for i in run_ids if i not in by_id]
        if missing:
            raise MismatchRequestError(
                "not-analysable",
                "Runs not in this campaign",
                f"run_ids: runs {missing} are not runs of campaign {campaign_id}",
            )
        not_done = [i for i in run_ids if by_id[i].status != "done"]
        if not_done:
            raise MismatchRequestError(
                "not-analysable",
                "Runs not done",
                f"run_ids: runs {not_done} are not done; only done runs have a recording",
            )
        chosen = list(dict.fromkeys(int(i) for i in run_ids))
    else:
        chosen = [r.id for r in done]
    if not chosen:
        raise MismatchRequestError(
            "not-analysable",
            "No recording to analyse",
            f"campaign {campaign_id} has no done run",
        )
    if len(chosen) > MAX_RUNS:
        raise MismatchRequestError(
            "not-analysable",
            "Too many runs",
            f"campaign {campaign_id}: {len(chosen)} done runs, at most {MAX_RUNS} per analysis; "
            "choose a subset with run_ids",
        )
    by_id = {r.id: r for r in cj.all_runs(session, campaign_id)}
    check_modelled([by_id[i] for i in chosen])
    return chosen


# --- requesting (the use case is app.services.analyses) ----------------------------------


def queued_entry(scope: str, run_ids: Sequence[int]) -> dict[str, Any]:
    return {
        "status": "queued",
        "scope": scope,
        "run_ids": [int(i) for i in run_ids],
        "queued_at": time.time(),
        "started_at": None,
        "finished_at": None,
        "error": None,
        "result": None,
        "overlays": None,
    }


# --- the tasks' work -------------------------------------------------------------------------


def analyse_campaign(system, campaign_id: int) -> None:
    """Task body: analyse the runs named in the campaign's queued entry."""
    _execute(system, "campaign", campaign_id)


def analyse_run(system, run_id: int) -> None:
    """Task body: analyse one run."""
    _execute(system, "run", run_id)


def _execute(system, scope: str, target_id: int) -> None:
    with system.session_factory() as session:
        entry = _load_entry(session, scope, target_id)
        if not entry or entry.get("status") != "queued":
            return  # superseded or already handled
        entry = {**entry, "status": "running", "started_at": time.time()}
        store_entry(session, scope, target_id, entry)
    try:
        with system.session_factory() as session:
            result, overlays = run_analysis_now(session, entry["run_ids"])
        entry = {
            **entry,
            "status": "done",
            "result": result,
            "overlays": overlays,
            "error": None,
        }
    except Exception as exc:  # stored for the user; the task itself never retries
        detail = "".join(traceback.format_exception_only(type(exc), exc)).strip()
        entry = {**entry, "status": "failed", "error": detail, "result": None, "overlays": None}
    entry["finished_at"] = time.time()
    with system.session_factory() as session:
        store_entry(session, scope, target_id, entry)


def run_analysis_now(
    session, run_ids: Sequence[int], **thresholds: Any
) -> tuple[dict[str, Any], list[dict[str, Any]]]:
    """Analyse stored runs now: (the ``--json`` result, the packed overlays), plain JSON."""
    from app.mismatch.analyse import MismatchAnalyser
    from app.mismatch.replay import run_data_from_bundle

    runs = [repo.get_run(session, int(i)) for i in run_ids]
    regions: dict[int, str] = {}
    data = []
    names: set[str] = set()
    for r in runs:
        if r.campaign_id not in regions:
            regions[r.campaign_id] = repo.get_campaign(session, r.campaign_id).body_region or ""
        bundle = run_to_bundle(session, r, body_region=regions[r.campaign_id])
        if bundle.name in names or not bundle.name:
            bundle.name = f"run-{r.id:05d}"
        names.add(bundle.name)
        data.append(run_data_from_bundle(bundle))
    analyser = MismatchAnalyser(**thresholds).fit(data)
    result = jsonable(analyser.to_dict())
    result["run_ids_by_name"] = {d.name: r.id for d, r in zip(data, runs, strict=True)}
    longest = max(max(d.t_s.size, d.sensor_t_s.size) for d in data)
    step = max(1, math.ceil(longest / MAX_OVERLAY_POINTS))
    overlays = analyser.overlays(step=step)
    for ov, r in zip(overlays, runs, strict=True):
        ov["run_id"] = r.id
    return result, pack_overlays(overlays)
