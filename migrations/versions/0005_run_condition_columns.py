"""Run condition columns: the stop rule, hold, seed and phase of every run as columns beside
its ``conditions`` JSON, so a store can be queried by them (``GET …/runs?phase=``) without
reading every run's JSON.

Revision ID: 0005
Revises: 0004
Create Date: 2026-12-23

The columns are derived from ``conditions`` (the record stays the truth and keeps every key);
the repository writes both in the same transaction (``app.core.conditions.RunConditions``).
This migration fills them from each stored run's JSON with the defaults of this revision (the
paper's rule: 1.75 A on the measured current, median window 40, hold 7 s); a value that is not
a finite number (or an integer where one is due) is left NULL rather than guessed. No seal
covers the columns (a run's seal hashes its ``conditions``, unchanged here).
"""
import math
import numbers
from typing import Any, Sequence, Union

from alembic import op
import sqlalchemy as sa


revision: str = '0005'
down_revision: Union[str, Sequence[str], None] = '0004'
branch_labels: Union[str, Sequence[str], None] = None
depends_on: Union[str, Sequence[str], None] = None

_runs = sa.table(
    'runs',
    sa.column('id', sa.Integer),
    sa.column('conditions', sa.JSON),
    sa.column('stop_current_a', sa.Double),
    sa.column('stop_signal', sa.String),
    sa.column('median_window', sa.Integer),
    sa.column('hold_s', sa.Double),
    sa.column('seed', sa.BigInteger),
    sa.column('phase', sa.String),
)


def _number(value: Any, default: float | None) -> float | None:
    if value is None:
        return default
    if isinstance(value, bool) or not isinstance(value, numbers.Real):
        return None
    value = float(value)
    return value if math.isfinite(value) else None


def _integer(value: Any, default: int | None) -> int | None:
    if value is None:
        return default
    if isinstance(value, numbers.Integral) and not isinstance(value, bool):
        return int(value) if abs(int(value)) < 2**63 - 1 else None  # exact, whatever its size
    v = _number(value, None)
    return None if v is None or v != int(v) else int(v)


def _text(value: Any, default: str | None) -> str | None:
    if value is None:
        return default
    return value if isinstance(value, str) and len(value) <= 32 else None  # as the repository


def columns_of(conditions: Any) -> dict[str, Any]:
    c = conditions if isinstance(conditions, dict) else {}
    return {
        'stop_current_a': _number(c.get('stop_current_a'), 1.75),
        'stop_signal': _text(c.get('stop_signal'), 'measured'),
        'median_window': _integer(c.get('median_window'), 40),
        'hold_s': _number(c.get('hold_s'), 7.0),
        'seed': _integer(c.get('seed'), None),
        'phase': _text(c.get('phase'), None),
    }


def upgrade() -> None:
    with op.batch_alter_table('runs') as batch:
        batch.add_column(sa.Column('stop_current_a', sa.Double(), nullable=True))
        batch.add_column(sa.Column('stop_signal', sa.String(length=32), nullable=True))
        batch.add_column(sa.Column('median_window', sa.Integer(), nullable=True))
        batch.add_column(sa.Column('hold_s', sa.Double(), nullable=True))
        batch.add_column(sa.Column('seed', sa.BigInteger(), nullable=True))
        batch.add_column(sa.Column('phase', sa.String(length=32), nullable=True))
        batch.create_index('ix_runs_campaign_id_phase', ['campaign_id', 'phase'])
    bind = op.get_bind()
    for row_id, conditions in bind.execute(sa.select(_runs.c.id, _runs.c.conditions)).all():
        bind.execute(_runs.update().where(_runs.c.id == row_id).values(columns_of(conditions)))


def downgrade() -> None:
    with op.batch_alter_table('runs') as batch:
        batch.drop_index('ix_runs_campaign_id_phase')
        for name in ('phase', 'seed', 'hold_s', 'median_window', 'stop_signal', 'stop_current_a'):
            batch.drop_column(name)
