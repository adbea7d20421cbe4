"""Control claims: the feeder's hour one request is solving, so that concurrent twins do not solve it again.

Revision ID: 0003_control_claims
Revises: 0002_api_key_expiry
Create Date: 2026-12-17
"""

from __future__ import annotations

import sqlalchemy as sa
from alembic import op

revision = "0003_control_claims"
down_revision = "0002_api_key_expiry"
branch_labels = None
depends_on = None


def upgrade() -> None:
    op.create_table(
        "control_claims",
        sa.Column("feeder_id", sa.String(64), sa.ForeignKey("feeders.feeder_id"), primary_key=True),
        sa.Column("interval_start", sa.DateTime(), primary_key=True),
        sa.Column("claim_id", sa.String(32), nullable=False),
        sa.Column("request_sha256", sa.String(64), nullable=False),
        sa.Column("expires_at", sa.DateTime(), nullable=False),
    )


def downgrade() -> None:
    op.drop_table("control_claims")
