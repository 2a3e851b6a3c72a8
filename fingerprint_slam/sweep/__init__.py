"""Experiment sweeps: a grid of jobs x worlds or logs x configuration overrides x seeds,
run as dask.distributed tasks, each cell stored as it finishes, summarised over seeds
(``fpslam sweep SPEC.toml --out DIR``).

The spec's format is in :mod:`fingerprint_slam.sweep.spec`, the jobs and the signature
of a user's job function in :mod:`fingerprint_slam.sweep.jobs`, the files of a sweep
folder in :mod:`fingerprint_slam.sweep.store` and :mod:`fingerprint_slam.sweep.summary`,
retries and the cluster in :mod:`fingerprint_slam.sweep.run` (its workers pinned to
cores by :mod:`fingerprint_slam.sweep.pinning`).  Dask is imported only when a sweep runs
on it.
"""

from fingerprint_slam.sweep.cells import Cell, make_cell
from fingerprint_slam.sweep.jobs import (
    BUILTIN_JOBS,
    CellError,
    execute_cell,
    job_config,
    numeric_leaves,
    resolve_job_function,
    run_job,
)
from fingerprint_slam.sweep.run import ATTEMPTS, SweepResult, local_cluster, run_sweep
from fingerprint_slam.sweep.spec import (
    EXAMPLE_SPEC,
    JobSpec,
    SpecError,
    SweepSpec,
    load_spec,
    parse_spec,
)
from fingerprint_slam.sweep.store import CellStore
from fingerprint_slam.sweep.summary import (
    DEFAULT_METRICS,
    main_metrics,
    seed_statistics,
    summarize,
    write_summary,
)

__all__ = [
    "ATTEMPTS",
    "BUILTIN_JOBS",
    "DEFAULT_METRICS",
    "EXAMPLE_SPEC",
    "Cell",
    "CellError",
    "CellStore",
    "JobSpec",
    "SpecError",
    "SweepResult",
    "SweepSpec",
    "execute_cell",
    "job_config",
    "load_spec",
    "local_cluster",
    "main_metrics",
    "make_cell",
    "numeric_leaves",
    "parse_spec",
    "resolve_job_function",
    "run_job",
    "run_sweep",
    "seed_statistics",
    "summarize",
    "write_summary",
]
