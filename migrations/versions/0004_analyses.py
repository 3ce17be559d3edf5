"""Analyses table: background analyses move out of the analysed record's JSON into rows with a
status CHECK constraint — the sim-vs-real mismatch (``campaigns.config["mismatch"]``,
``runs.conditions["mismatch"]``), the headline D* (``campaigns.config["headline"]``) and the twin
breach search (``campaigns.config["breach"]``); the downgrade moves them back.

Revision ID: 0004
Revises: 0003
Create Date: 2026-12-23

Neither key is part of a seal (campaign seals cover the identity and the runs' seals, run seals
leave the post-run ``mismatch`` key out), so moving them changes no seal. A headline or
breach state is stored as status + error + the rest of its keys as the result JSON. The
``artefact`` column holds a job's binary output (a campaign report's PDF).
"""
import json
import zlib
from typing import Any, Sequence, Union

from alembic import op
import sqlalchemy as sa


revision: str = '0004'
down_revision: Union[str, Sequence[str], None] = '0003'
branch_labels: Union[str, Sequence[str], None] = None
depends_on: Union[str, Sequence[str], None] = None

_KEY = 'mismatch'
_STATUSES = ('queued', 'running', 'done', 'failed')

_analyses = sa.table(
    'analyses',
    sa.column('id', sa.Integer),
    sa.column('kind', sa.String),
    sa.column('subject_kind', sa.String),
    sa.column('subject_id', sa.Integer),
    sa.column('status', sa.String),
    sa.column('parameters', sa.JSON),
    sa.column('result', sa.JSON),
    sa.column('overlay', sa.LargeBinary),
    sa.column('error', sa.Text),
    sa.column('queued_at', sa.Double),
    sa.column('started_at', sa.Double),
    sa.column('finished_at', sa.Double),
)
_subjects = {
    'campaign': sa.table('campaigns', sa.column('id', sa.Integer), sa.column('config', sa.JSON)),
    'run': sa.table('runs', sa.column('id', sa.Integer), sa.column('conditions', sa.JSON)),
}
_JSON_COLUMN = {'campaign': 'config', 'run': 'conditions'}
#: Campaign job states stored as {"status", "error", ...rest} (app.jobs.analysis_state)
_STATE_KINDS = ('headline', 'breach')


def _pack(value: Any) -> bytes | None:
    if value is None:
        return None
    return zlib.compress(json.dumps(value, separators=(',', ':')).encode(), 6)


def upgrade() -> None:
    """Upgrade schema."""
    op.create_table('analyses',
    sa.Column('id', sa.Integer(), nullable=False),
    sa.Column('kind', sa.String(length=32), nullable=False),
    sa.Column('subject_kind', sa.String(length=16), nullable=False),
    sa.Column('subject_id', sa.Integer(), nullable=False),
    sa.Column('status', sa.String(length=16), nullable=False),
    sa.Column('parameters', sa.JSON(), nullable=False),
    sa.Column('result', sa.JSON(), nullable=True),
    sa.Column('overlay', sa.LargeBinary(), nullable=True),
    sa.Column('artefact', sa.LargeBinary(), nullable=True),
    sa.Column('error', sa.Text(), nullable=True),
    sa.Column('queued_at', sa.Double(), nullable=False),
    sa.Column('started_at', sa.Double(), nullable=True),
    sa.Column('finished_at', sa.Double(), nullable=True),
    sa.CheckConstraint("status IN ('queued', 'running', 'done', 'failed')", name=op.f('ck_analyses_status')),
    sa.CheckConstraint("subject_kind IN ('campaign', 'run')", name=op.f('ck_analyses_subject_kind')),
    sa.PrimaryKeyConstraint('id', name=op.f('pk_analyses')),
    sa.UniqueConstraint('kind', 'subject_kind', 'subject_id', name=op.f('uq_analyses_kind_subject_kind_subject_id'))
    )
    with op.batch_alter_table('analyses', schema=None) as batch_op:
        batch_op.create_index('ix_analyses_status', ['status'], unique=False)
    bind = op.get_bind()
    for subject_kind, table in _subjects.items():
        column = table.c[_JSON_COLUMN[subject_kind]]
        for row_id, doc in bind.execute(sa.select(table.c.id, column)).all():
            entry = (doc or {}).get(_KEY)
            if not isinstance(entry, dict):
                continue
            status = entry.get('status')
            bind.execute(
                _analyses.insert().values(
                    kind=_KEY,
                    subject_kind=subject_kind,
                    subject_id=row_id,
                    # an entry of an unknown state cannot have finished: say so
                    status=status if status in _STATUSES else 'failed',
                    parameters={'run_ids': [int(i) for i in entry.get('run_ids') or []]},
                    result=entry.get('result'),
                    overlay=_pack(entry.get('overlays')),
                    error=entry.get('error') if status in _STATUSES else
                    f'moved from an entry with status {status!r}',
                    queued_at=float(entry.get('queued_at') or 0.0),
                    started_at=entry.get('started_at'),
                    finished_at=entry.get('finished_at'),
                )
            )
            rest = {k: v for k, v in doc.items() if k != _KEY}
            bind.execute(table.update().where(table.c.id == row_id).values({column.name: rest}))
    campaigns = _subjects['campaign']
    for row_id, doc in bind.execute(sa.select(campaigns.c.id, campaigns.c.config)).all():
        doc = doc or {}
        moved = [k for k in _STATE_KINDS if isinstance(doc.get(k), dict)]
        for kind in moved:
            state = doc[kind]
            status = state.get('status')
            known = status in _STATUSES
            bind.execute(
                _analyses.insert().values(
                    kind=kind,
                    subject_kind='campaign',
                    subject_id=row_id,
                    status=status if known else 'failed',
                    parameters={},
                    result={k: v for k, v in state.items() if k not in ('status', 'error')},
                    overlay=None,
                    error=state.get('error') if known else
                    f'moved from a state with status {status!r}',
                    queued_at=0.0,
                    started_at=None,
                    finished_at=None,
                )
            )
        if moved:
            rest = {k: v for k, v in doc.items() if k not in moved}
            bind.execute(
                campaigns.update().where(campaigns.c.id == row_id).values(config=rest)
            )


def downgrade() -> None:
    """Downgrade schema."""
    bind = op.get_bind()
    campaigns = _subjects['campaign']
    states = bind.execute(
        sa.select(_analyses).where(_analyses.c.kind.in_(_STATE_KINDS))
    ).mappings().all()
    for a in states:
        doc = bind.execute(
            sa.select(campaigns.c.config).where(campaigns.c.id == a['subject_id'])
        ).scalar()
        state = {**(a['result'] or {}), 'status': a['status']}
        if a['error'] is not None:
            state['error'] = a['error']
        bind.execute(
            campaigns.update()
            .where(campaigns.c.id == a['subject_id'])
            .values(config={**(doc or {}), a['kind']: state})
        )
    rows = bind.execute(sa.select(_analyses).where(_analyses.c.kind == _KEY)).mappings().all()
    for a in rows:
        table = _subjects[a['subject_kind']]
        column = table.c[_JSON_COLUMN[a['subject_kind']]]
        doc = bind.execute(sa.select(column).where(table.c.id == a['subject_id'])).scalar()
        if doc is None and bind.execute(
            sa.select(table.c.id).where(table.c.id == a['subject_id'])
        ).first() is None:
            continue
        overlay = None if a['overlay'] is None else json.loads(zlib.decompress(a['overlay']))
        entry = {
            'status': a['status'],
            'scope': a['subject_kind'],
            'run_ids': list((a['parameters'] or {}).get('run_ids') or []),
            'queued_at': a['queued_at'],
            'started_at': a['started_at'],
            'finished_at': a['finished_at'],
            'error': a['error'],
            'result': a['result'],
            'overlays': overlay,
        }
        bind.execute(
            table.update()
            .where(table.c.id == a['subject_id'])
            .values({column.name: {**(doc or {}), _KEY: entry}})
        )
    with op.batch_alter_table('analyses', schema=None) as batch_op:
        batch_op.drop_index('ix_analyses_status')
    op.drop_table('analyses')
