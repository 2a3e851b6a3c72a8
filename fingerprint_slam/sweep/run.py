"""Running a sweep's cells: on dask.distributed (a local cluster or an existing one) or
serially in this process, each result stored as it finishes.

Fault tolerance: every cell gets two attempts.  A job that raises, or whose worker
process dies while it runs (a crash, ``os._exit``, the out-of-memory killer), costs that
attempt; after the second the cell is recorded as failed and the sweep goes on.  The
retry is done here, around the futures, not by dask's ``retries``: the local cluster is
made with ``distributed.scheduler.allowed-failures = 0`` so that the first death of a
worker running a cell ends that task as ``KilledWorker`` at once, and the cell is
resubmitted under a new key; its second death fails it.  A task that was only waiting on
a dying worker (its start marker, :func:`~fingerprint_slam.sweep.jobs.started_marker`,
absent) is resubmitted without costing an attempt.  At most as many cells as the cluster
has threads are submitted at a time, so a worker holds no queue of cells that its death
would take down.  The local cluster's workers are pinned to cores of their own
(:mod:`~fingerprint_slam.sweep.pinning`).  An existing cluster (``scheduler``) keeps
its own allowed-failures: a worker death there costs an attempt once the scheduler gives
up on the task, and the sweep folder must be visible to its workers at the same path.

A rerun with the same folder skips the cells whose result file exists (failed cells run
again).  The serial mode runs the same attempts in this process (a job that kills its
process then kills the sweep).
"""

from __future__ import annotations

import contextlib
import logging
import os
import time
from collections import deque
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from fingerprint_slam.io.atomic import atomic_write_text
from fingerprint_slam.sweep.cells import Cell
from fingerprint_slam.sweep.jobs import CellError, execute_cell, started_marker
from fingerprint_slam.sweep.spec import SweepSpec
from fingerprint_slam.sweep.store import CellStore
from fingerprint_slam.sweep.summary import write_summary
from fingerprint_slam.threads import THREAD_VARIABLES, restored_environment, usable_cores

__all__ = ["ATTEMPTS", "SweepResult", "local_cluster", "run_sweep"]

#: attempts of a cell: the first and one retry
ATTEMPTS = 2

#: submissions of a cell whose workers keep dying before it starts, before it fails
_MAX_SUBMISSIONS = 6


@dataclass(frozen=True)
class SweepResult:
    """What a sweep did.

    out: its folder; records: one per cell of the grid with a result, in grid order;
    skipped: the cells finished by an earlier run; ran: the cells run now; failed: the
    records of the failed cells; files: the summary files written (by kind).
    """

    out: Path
    records: tuple[dict[str, Any], ...]
    skipped: int
    ran: int
    failed: tuple[dict[str, Any], ...] = ()
    files: dict[str, Path] = field(default_factory=dict)


class _Recorder:
    """Stores each outcome as it comes and keeps cells.csv and the progress bar current."""

    def __init__(self, store: CellStore, cells: Sequence[Cell], known: dict[str, dict],
                 bar) -> None:
        self.store, self.cells, self.records, self.bar = store, cells, known, bar

    def done(self, cell: Cell, result: dict[str, Any], attempts: int) -> None:
        self.records[cell.id] = self.store.write_done(cell, result["metrics"],
                                                      result["wall_s"], attempts)
        self._table()

    def failed(self, cell: Cell, error: str, details: str, attempts: int) -> None:
        self.records[cell.id] = self.store.write_failed(cell, error, details, attempts)
        self._table()

    def _table(self) -> None:
        self.store.write_table(self.ordered())
        self.bar.update(1)
        failed = sum(r["status"] == "failed" for r in self.records.values())
        if failed:
            self.bar.set_postfix(failed=failed)

    def ordered(self) -> list[dict[str, Any]]:
        return [self.records[c.id] for c in self.cells if c.id in self.records]


def _run_serial(cells: Sequence[Cell], out: Path, recorder: _Recorder) -> None:
    for cell in cells:
        for attempt in range(1, ATTEMPTS + 1):
            try:
                result = execute_cell(cell, str(out), attempt)
            except CellError as exc:
                if attempt == ATTEMPTS:
                    recorder.failed(cell, exc.summary, exc.details, attempt)
                continue
            recorder.done(cell, result, attempt)
            break


@contextlib.contextmanager
def local_cluster(workers: int) -> Iterator[Any]:
    """A dask ``LocalCluster`` of ``workers`` processes with 1 thread each, set up for
    sweeps (module docstring): a worker death ends its task at once, the workers show no
    progress bars, dask logs only what is critical, and no dashboard.  The numeric
    libraries of a worker (OpenMP, BLAS, numba's parallel kernels) get the cores divided
    among the workers, so that together they use every core and no more (unless the
    environment sets their thread counts already)."""
    import dask
    from distributed import LocalCluster

    cores = str(max(1, len(usable_cores()) // workers))
    # set in a worker's environment before it starts, so that its first imports see them
    spawn_env = {**dask.config.get("distributed.nanny.pre-spawn-environ", {}),
                 "DASK_LOGGING__DISTRIBUTED": "critical", "TQDM_DISABLE": "1",
                 **dict.fromkeys(THREAD_VARIABLES, cores)}
    settings = {"distributed.scheduler.allowed-failures": 0,
                # a worker gets a cell only when it has a free thread (no queue to lose)
                "distributed.scheduler.worker-saturation": 1.0,
                # the statistical profiler samples the running cell's stack every 10 ms, for
                # a dashboard a sweep does not open
                "distributed.worker.profile.enabled": False,
                "distributed.nanny.pre-spawn-environ": spawn_env}
    # the nannies leave those variables in this process's environment
    with restored_environment(spawn_env), dask.config.set(settings), LocalCluster(
            n_workers=workers, threads_per_worker=1, processes=True,
            dashboard_address=None, silence_logs=logging.CRITICAL) as cluster:
        yield cluster


@contextlib.contextmanager
def _client(workers: int, scheduler: str | None) -> Iterator[Any]:
    from distributed import Client

    with contextlib.ExitStack() as stack:
        if scheduler is None:
            cluster = stack.enter_context(local_cluster(workers))
            client = stack.enter_context(Client(cluster))
            if hasattr(os, "sched_setaffinity"):
                from fingerprint_slam.sweep.pinning import PinWorkers

                client.register_plugin(PinWorkers(workers, usable_cores()))
        else:
            client = stack.enter_context(Client(scheduler))
            if not client.nthreads():
                client.wait_for_workers(1, timeout=120)
        yield client


class _Submissions:
    """The cells in flight on a dask client, each with its submissions and attempts."""

    def __init__(self, client, out: Path) -> None:
        from distributed import as_completed

        self.client, self.out = client, out
        self.futures: dict[str, Cell] = {}
        self.submissions: dict[str, int] = {}
        self.attempts: dict[str, int] = {}
        self.completed = as_completed()

    def submit(self, cell: Cell) -> None:
        number = self.submissions[cell.id] = self.submissions.get(cell.id, 0) + 1
        future = self.client.submit(execute_cell, cell, str(self.out), number,
                                    key=f"sweep-{cell.id}-{number}", pure=False)
        self.futures[future.key] = cell
        self.completed.add(future)

    def settle(self, future, recorder: _Recorder) -> bool:
        """Record a finished future's outcome; True when its cell is settled (done or
        failed), False when it was resubmitted."""
        from distributed import KilledWorker

        cell = self.futures.pop(future.key)
        number = self.submissions[cell.id]
        try:
            result = future.result()
            error = None
        except CellError as exc:
            error = exc
        except KilledWorker as exc:
            error = exc
        except Exception as exc:  # e.g. a task that cannot be unpickled on the worker
            error = CellError(" ".join(f"{type(exc).__name__}: {exc}".split()))
        finally:
            future.release()
        if error is None:
            recorder.done(cell, result, self.attempts.get(cell.id, 0) + 1)
            return True
        started = started_marker(self.out, cell, number).exists()
        if isinstance(error, KilledWorker) and not started:
            # it was waiting on a worker that died running another task: not its attempt
            if number < _MAX_SUBMISSIONS:
                self.submit(cell)
                return False
        attempts = self.attempts[cell.id] = self.attempts.get(cell.id, 0) + 1
        if attempts < ATTEMPTS:
            self.submit(cell)
            return False
        if isinstance(error, KilledWorker):
            summary = (f"KilledWorker: the worker process died running the cell, "
                       f"{attempts} times")
            recorder.failed(cell, summary, repr(error), attempts)
        else:
            recorder.failed(cell, error.summary, error.details, attempts)
        return True


def _run_dask(cells: Sequence[Cell], out: Path, recorder: _Recorder, workers: int,
              scheduler: str | None) -> None:
    with _client(workers, scheduler) as client:
        limit = max(1, sum(client.nthreads().values()))
        waiting = deque(cells)
        flight = _Submissions(client, out)
        while waiting and len(flight.futures) < limit:
            flight.submit(waiting.popleft())
        for future in flight.completed:
            flight.settle(future, recorder)
            while waiting and len(flight.futures) < limit:
                flight.submit(waiting.popleft())


def run_sweep(spec: SweepSpec, out: str | Path, *, workers: int | None = None,
              scheduler: str | None = None, serial: bool = False, progress: bool = True,
              echo: Callable[[str], None] | None = None) -> SweepResult:
    """Run the cells of ``spec`` not finished under ``out``, then write the summary.

    Args:
        spec: the sweep.
        out: its folder (created): ``spec.toml``, ``cells/``, ``cells.csv``, ``runs/``,
            ``summary.csv``, ``summary.md``, ``summary.png``.
        workers: worker processes of the local cluster (default: the cores this process
            may use; never more than the cells to run).
        scheduler: the address of an existing dask scheduler instead of a local cluster.
        serial: run in this process, without dask.
        progress: show a progress bar (tqdm, on stderr).
        echo: where to say what runs (e.g. ``print``); None: silent.

    Returns:
        The :class:`SweepResult`.
    """
    from tqdm.auto import tqdm

    out = Path(out)
    cells = spec.cells()
    store = CellStore(out)
    known = {c.id: r for c in cells if (r := store.finished(c)) is not None}
    pending = [c for c in cells if c.id not in known]
    workers = max(1, min(workers or len(usable_cores()), len(pending) or 1))
    where = ("in this process" if serial else f"on {scheduler}" if scheduler
             else f"on a local cluster of {workers} worker{'s' * (workers > 1)}")
    if echo is not None:
        echo(f"sweep: {len(cells)} cell{'s' * (len(cells) != 1)}, {len(known)} done before, "
             f"{len(pending)} to run"
             + (f" {where}" if pending else ""))
    out.mkdir(parents=True, exist_ok=True)
    atomic_write_text(out / "spec.toml", spec.text)
    for cell in pending:
        # an earlier run's start markers would pass a death before the start for an attempt
        for marker in (out / "runs" / cell.id).glob(".started-*"):
            marker.unlink()
    clock = time.perf_counter()
    with tqdm(total=len(pending), desc="sweep", unit="cell",
              disable=not (progress and pending)) as bar:
        recorder = _Recorder(store, cells, dict(known), bar)
        if pending:
            if serial:
                _run_serial(pending, out, recorder)
            else:
                _run_dask(pending, out, recorder, workers, scheduler)
        else:
            store.write_table(recorder.ordered())
    records = recorder.ordered()
    files = write_summary(out, records, spec.metrics)
    failed = tuple(r for r in records if r["status"] == "failed")
    if echo is not None and pending:
        echo(f"sweep: {len(pending) - len(failed)} done, {len(failed)} failed in "
             f"{time.perf_counter() - clock:.1f} s")
    return SweepResult(out=out, records=tuple(records), skipped=len(known), ran=len(pending),
                       failed=failed, files={"cells": out / "cells.csv", **files})
