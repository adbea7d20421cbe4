"""Storage per resource over the SQLAlchemy tables of :mod:`api.db` (never the API models).

Each store works inside the caller's session, so the caller decides what one transaction holds:
:mod:`api.store.feeders`, :mod:`api.store.prices`, :mod:`api.store.control_requests` (answers, replays,
plans), :mod:`api.store.commands` (the audit log of issued commands) and :mod:`api.store.api_keys` (listed
and revoked); :mod:`api.store.health` tells storage failures from other errors and checks the database for
readiness.
"""
