"""Reproduction of the paper's results: tasks, runs, searches, sweeps, cache, engines, report.

Layout (arrows point down only)::

    report      results.json, report.md and the figures (the only module that writes files besides cache)
    pipeline    the whole study: which tasks, in which rounds, and the numbers derived from them
    sweeps      the task sets of each figure / table and the rows derived from their results
    hosting     k-section search for the highest penetration that passes a monotone test
    cache       on-disk results keyed by a hash of the task and the code version
    engine      where tasks run: serial, a local process pool, a Dask cluster (local or remote)
    runner      runs one task: an in-process closed loop or a power-flow-only study
    scenarios   task definitions, the variants (full / quick / smoke) and the content hash
"""
