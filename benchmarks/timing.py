"""Timing shared by the benchmark scripts: medians of repeated runs, never one run."""

from __future__ import annotations

import time
from collections.abc import Callable

import numpy as np

__all__ = ["median_time"]


def median_time(fn: Callable[[], object], repeats: int) -> float:
    """The median wall-clock time of ``repeats`` calls of ``fn``, in seconds."""
    times = []
    for _ in range(repeats):
        start = time.perf_counter()
        fn()
        times.append(time.perf_counter() - start)
    return float(np.median(times))
