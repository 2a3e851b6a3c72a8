"""Suite-wide test settings.

x64 is switched on for the whole suite so that oracle comparisons can hold to 1e-9; the
library itself works in both precisions.  ``shared_file`` resolves a file of
``../shared/data`` and skips, with the reason, when a user's checkout has no ``../shared``.
Under pytest-xdist every worker runs its numeric libraries on its share of the cores.
"""

from __future__ import annotations

import importlib.util
import os
from pathlib import Path


def _split_cores_between_workers() -> None:
    """Each pytest-xdist worker gets its share of the cores for numba, XLA and BLAS
    (:mod:`fingerprint_slam.threads`, loaded from its file: importing the package would
    start the libraries before the variables are set)."""
    workers = int(os.environ.get("PYTEST_XDIST_WORKER_COUNT", "1"))
    if workers < 2:
        return
    path = Path(__file__).resolve().parent.parent / "fingerprint_slam" / "threads.py"
    spec = importlib.util.spec_from_file_location("_fpslam_threads", path)
    threads = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(threads)
    os.environ.update(threads.thread_environment(threads.threads_per_worker(workers)))


_split_cores_between_workers()

import jax  # noqa: E402  (after the thread counts are set)
import pytest  # noqa: E402

jax.config.update("jax_enable_x64", True)

SHARED_DATA = Path(__file__).resolve().parent.parent.parent / "shared" / "data"


def shared_path(relative: str) -> Path:
    """The path of ``../shared/data/<relative>``; skips the calling test when it is absent."""
    path = SHARED_DATA / relative
    if not path.exists():
        pytest.skip(f"data file {path} is absent (../shared/data is not beside this checkout)")
    return path


@pytest.fixture
def shared_file():
    """Fixture form of :func:`shared_path`: ``shared_file("bif/asia.bif")``."""
    return shared_path
