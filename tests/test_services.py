"""The application layer (#11 item 3): a use case is one transaction, and it queues only after
that transaction committed, through the :class:`~app.services.enqueuer.Enqueuer` protocol."""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pytest
from huey import MemoryHuey
from sqlalchemy import func, select
from sqlalchemy.orm import Session, sessionmaker
from typer.testing import CliRunner

from app.bundles import read_case
from app.cli import app as cli_app
from app.jobs import campaigns as cj
from app.jobs import mismatch as mj
from app.jobs.campaigns import CampaignRequest
from app.jobs.system import make_job_system
from app.services import analyses as requests_
from app.services import imports
from app.services.compare import OverlayError
from app.services.enqueuer import Enqueuer
from app.storage import repository as repo
from app.storage.models import AnalysisRow, AuditRow, CampaignRow, RunRow, SeriesRow


def _counts(factory) -> dict[str, int]:
    with factory() as s:
        return {
            m.__tablename__: s.scalar(select(func.count()).select_from(m))
            for m in (CampaignRow, RunRow, SeriesRow, AnalysisRow, AuditRow)
        }


@dataclass
class RecordingEnqueuer:
    """An Enqueuer that runs nothing: it records each call and what the store held then."""

    session_factory: sessionmaker[Session]
    calls: list[tuple[str, int, str | None]] = field(default_factory=list)

    def _seen(self, name: str, kind: str, subject: str, subject_id: int) -> None:
        # a fresh session sees only committed rows
        with self.session_factory() as s:
            row = s.scalar(
                select(AnalysisRow).where(
                    AnalysisRow.kind == kind,
                    AnalysisRow.subject_kind == subject,
                    AnalysisRow.subject_id == subject_id,
                )
            )
        self.calls.append((name, subject_id, None if row is None else row.status))

    def enqueue_runs(self, run_ids: list[int]) -> None:
        self.calls.append(("runs", run_ids[0], None))

    def enqueue_training(self, campaign_id: int) -> None:
        self.calls.append(("training", campaign_id, None))

    def enqueue_train_from(self, campaign_id: int, name: str) -> None:
        self.calls.append(("train_from", campaign_id, None))

    def enqueue_mismatch_campaign(self, campaign_id: int) -> None:
        self._seen("mismatch_campaign", "mismatch", "campaign", campaign_id)

    def enqueue_mismatch_run(self, run_id: int) -> None:
        self._seen("mismatch_run", "mismatch", "run", run_id)

    def enqueue_allowable_drift(self, campaign_id: int, *, n_runs: int | None = None) -> None:
        self._seen("allowable_drift", "headline", "campaign", campaign_id)

    def enqueue_breach_search(self, campaign_id: int) -> None:
        self._seen("breach_search", "breach", "campaign", campaign_id)

    def enqueue_campaign_report(self, campaign_id: int) -> None:
        self._seen("campaign_report", "report", "campaign", campaign_id)


def test_the_job_system_and_a_test_double_are_enqueuers(factory) -> None:
    assert isinstance(make_job_system(MemoryHuey(immediate=True), factory), Enqueuer)
    assert isinstance(RecordingEnqueuer(factory), Enqueuer)
    assert not isinstance(object(), Enqueuer)


def test_writes_inside_a_transaction_commit_together_or_not_at_all(factory) -> None:
    before = _counts(factory)
    with factory() as s:

        def work() -> None:
            a = repo.create_campaign(s, name="a", preset="custom", config={})
            repo.create_campaign(s, name="b", preset="custom", config={})
            # a read inside the unit of work sees its own (flushed) writes
            assert repo.get_campaign(s, a.id).name == "a"
            assert repo.in_transaction(s)
            raise RuntimeError("the use case fails after two writes")

        with pytest.raises(RuntimeError, match="after two writes"):
            repo.transaction(s, work)
        assert not repo.in_transaction(s)
    assert _counts(factory) == before  # neither campaign nor its audit entry is stored
    with factory() as s:
        ids = repo.transaction(
            s,
            lambda: [repo.create_campaign(s, name=n, preset="custom", config={}).id for n in "xy"],
        )
    with factory() as s:
        assert [repo.get_campaign(s, i).name for i in ids] == ["x", "y"]


@pytest.fixture(scope="module")
def bundle_dir(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("svc") / "run"
    r = CliRunner().invoke(
        cli_app,
        ["simulate", "--speed", "8", "--drift", "30", "--duration", "2.5", "--out", str(out)],
    )
    assert r.exit_code == 0, r.output
    return out


def test_an_import_that_fails_late_stores_nothing_and_deletes_nothing(
    factory, bundle_dir, monkeypatch
) -> None:
    bundles = read_case(bundle_dir)
    before = _counts(factory)

    def no_delete(*_a, **_k):  # the old import created the campaign, then deleted it on error
        raise AssertionError("a compensating delete ran")

    def late_failure(session, campaign_id):  # after the campaign, runs and series were written
        with session.no_autoflush:
            assert session.get(CampaignRow, campaign_id) is not None
        raise RuntimeError("the re-assessment failed")

    monkeypatch.setattr(repo, "delete_campaign", no_delete)
    monkeypatch.setattr(imports, "refresh_uncertainty", late_failure)
    with factory() as s, pytest.raises(RuntimeError, match="re-assessment failed"):
        imports.import_bundles(s, bundles, source_file="run", name="late")
    assert _counts(factory) == before
    monkeypatch.undo()
    with factory() as s:
        campaign, runs = imports.import_bundles(s, bundles, source_file="run", name="ok")
    after = _counts(factory)
    assert after["runs"] == before["runs"] + 1 and after["campaigns"] == before["campaigns"] + 1
    assert after["series"] > before["series"]
    assert campaign.status == "done" and runs[0].status == "done" and runs[0].verdict


def test_requests_commit_their_row_before_they_enqueue(factory) -> None:
    req = CampaignRequest(name="r", preset="custom", speeds_deg_s=(8.0,), drifts_ma_s=(0.0,),
                          repetitions=1, hold_s=1.0)  # fmt: skip
    huey = MemoryHuey(immediate=True)
    system = make_job_system(huey, factory, headline_mc_runs=0)
    with factory() as s:
        cid = cj.create_campaign(s, req).id
    cj.queue_campaign(system, cid)  # immediate: the campaign runs and is done
    with factory() as s:
        campaign = repo.get_campaign(s, cid)
        run_id = cj.all_runs(s, cid)[0].id
    assert campaign.status == "done"

    enq = RecordingEnqueuer(factory)
    requests_.request_run_mismatch(enq, run_id)
    requests_.request_campaign_mismatch(enq, cid)
    requests_.request_headline(enq, cid, n_runs=10)
    assert requests_.request_breach_search(enq, cid) is True
    assert requests_.request_breach_search(enq, cid) is False  # already queued: not twice
    state = requests_.request_campaign_report(enq, cid)
    assert state["status"] == "queued"
    assert enq.calls == [
        ("mismatch_run", run_id, "queued"),
        ("mismatch_campaign", cid, "queued"),
        ("allowable_drift", cid, "queued"),
        ("breach_search", cid, "queued"),
        ("campaign_report", cid, "queued"),
    ]

    # refused requests write nothing and queue nothing
    n = len(enq.calls)
    with pytest.raises(mj.MismatchRequestError, match="already queued"):
        requests_.request_run_mismatch(enq, run_id)
    with pytest.raises(requests_.ReportBusyError):
        requests_.request_campaign_report(enq, cid)
    with factory() as s:
        s.execute(AnalysisRow.__table__.delete().where(AnalysisRow.kind == "report"))
        s.commit()
    before = _counts(factory)
    with pytest.raises(OverlayError, match="overlay_runs"):
        requests_.request_campaign_report(enq, cid, overlay_runs=[run_id, 10**9])
    with pytest.raises(ValueError, match="needs a done campaign"):
        with factory() as s:
            other = cj.create_campaign(s, req).id
        requests_.request_headline(enq, other)
    assert len(enq.calls) == n
    after = _counts(factory)
    assert after["analyses"] == before["analyses"]


def test_a_seven_joint_arms_bundle_is_imported_and_exported_as_it_was(factory, tmp_path) -> None:
    """A bundle stating ``n_joints: 7`` goes into the store and comes back out bit for bit
    (the analysis reads joint 0, the collision axis, as for a UR)."""
    from app.bundles import read_bundle, write_bundle
    from app.jobs.recordings import run_to_bundle
    from tests.test_bundles_format import assert_same, make_bundle

    seven = make_bundle(5, n_joints=7)
    seven.robot["actual_q_0"] = np.linspace(-1.0, -0.9, seven.t_s.size)  # plausible motion
    path = write_bundle(seven, tmp_path / "seven")
    with factory() as s:
        _campaign, (run,) = imports.import_bundles(
            s, [read_bundle(path)], source_file="seven", name="7-joint arm"
        )
        assert {f"robot.actual_current_{j}" for j in range(7)} <= {
            i.channel for i in repo.list_series(s, run.id)
        }
        back = run_to_bundle(s, repo.get_run(s, run.id))
    assert back.meta.n_joints == 7
    assert_same(read_bundle(path), back)
    # the mismatch analysis models the UR10: it refuses the run, saying why, and stores nothing
    enq = RecordingEnqueuer(factory)
    with pytest.raises(mj.MismatchRequestError, match="7-joint arm"):
        requests_.request_run_mismatch(enq, run.id)
    with pytest.raises(mj.MismatchRequestError, match="7-joint arm"):
        requests_.request_campaign_mismatch(enq, run.campaign_id)
    assert enq.calls == [] and _counts(factory)["analyses"] == 0
