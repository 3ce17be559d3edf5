"""Sweeps split into chunks of runs as queue tasks: ``sweeps`` (spec, state, merged summary) and
``sweep_chunks`` (each chunk's per-run peak force and stop time, float64 bytes).

Revision ID: 0006
Revises: 0005
Create Date: 2026-12-23
"""
from typing import Sequence, Union

from alembic import op
import sqlalchemy as sa


revision: str = '0006'
down_revision: Union[str, Sequence[str], None] = '0005'
branch_labels: Union[str, Sequence[str], None] = None
depends_on: Union[str, Sequence[str], None] = None


def upgrade() -> None:
    """Upgrade schema."""
    op.create_table('sweeps',
    sa.Column('id', sa.Integer(), nullable=False),
    sa.Column('spec', sa.JSON(), nullable=False),
    sa.Column('status', sa.String(length=16), nullable=False),
    sa.Column('n_runs', sa.Integer(), nullable=False),
    sa.Column('chunk_runs', sa.Integer(), nullable=False),
    sa.Column('summary', sa.JSON(), nullable=True),
    sa.Column('error', sa.Text(), nullable=True),
    sa.Column('queued_at', sa.Double(), nullable=False),
    sa.Column('finished_at', sa.Double(), nullable=True),
    sa.CheckConstraint("status IN ('queued', 'running', 'merging', 'done', 'failed')", name=op.f('ck_sweeps_status')),
    sa.PrimaryKeyConstraint('id', name=op.f('pk_sweeps'))
    )
    op.create_table('sweep_chunks',
    sa.Column('id', sa.Integer(), nullable=False),
    sa.Column('sweep_id', sa.Integer(), nullable=False),
    sa.Column('start', sa.Integer(), nullable=False),
    sa.Column('stop', sa.Integer(), nullable=False),
    sa.Column('status', sa.String(length=16), nullable=False),
    sa.Column('peak_force_n', sa.LargeBinary(), nullable=True),
    sa.Column('stop_time_s', sa.LargeBinary(), nullable=True),
    sa.Column('worker', sa.String(length=128), nullable=True),
    sa.Column('error', sa.Text(), nullable=True),
    sa.Column('finished_at', sa.Double(), nullable=True),
    sa.CheckConstraint("status IN ('queued', 'done', 'failed')", name=op.f('ck_sweep_chunks_status')),
    sa.ForeignKeyConstraint(['sweep_id'], ['sweeps.id'], name=op.f('fk_sweep_chunks_sweep_id_sweeps'), ondelete='CASCADE'),
    sa.PrimaryKeyConstraint('id', name=op.f('pk_sweep_chunks')),
    sa.UniqueConstraint('sweep_id', 'start', name=op.f('uq_sweep_chunks_sweep_id_start'))
    )


def downgrade() -> None:
    """Downgrade schema."""
    op.drop_table('sweep_chunks')
    op.drop_table('sweeps')
