"""The jobs a sweep runs and how one cell of a job is run (in a worker or in-process).

Built-in jobs, each writing its usual report under the cell's folder
``DIR/runs/<cell-id>/`` and returning the numbers of that report:

* ``mission``: :func:`~fingerprint_slam.mission.run.run_mission` on a world, its
  :class:`~fingerprint_slam.mission.config.MissionConfig` made like ``fpslam mission``'s:
  the defaults (or the ``config`` file), then the overrides, then world, seed and quick;
  metrics from ``report.json``;
* ``experiment``: :func:`~fingerprint_slam.experiments.run_experiment` of a named table
  with the seed and quick; metrics from ``NAME.json``;
* ``evaluate-log``: :func:`~fingerprint_slam.mission.log_eval.evaluate_log` on a CARMEN log,
  its :class:`~fingerprint_slam.mission.log_eval.LogConfig` from the defaults (or the
  ``config`` file), the overrides and the seed; metrics from ``report.json``.

A user's job is ``"package.module:function"``, called as::

    function(*, seed: int, world_or_log: str | None, overrides: dict[str, Any],
             out: pathlib.Path) -> Mapping[str, Any]

``world_or_log``: the cell's world name as written, or its log as an absolute path (None
when the job has neither axis); ``overrides``: the cell's overrides as a flat dict of
dotted keys, e.g. ``{"alpha": 0.5}``; ``out``: the cell's own folder (it exists, and is
kept between the two attempts of a cell); the function returns its metrics.

A job's metrics are the numeric leaves of its report (ints and floats; booleans,
strings and lists are left out), nested tables flattened with dots (``comparison.noise.
pomdp.success``); a number that is not finite is kept as None (missing).  The reports'
``seed`` and ``config`` entries repeat the cell's parameters and are not metrics.
"""

from __future__ import annotations

import contextlib
import importlib
import io
import json
import math
import numbers
import re
import time
import traceback
from collections.abc import Callable, Mapping
from dataclasses import replace
from pathlib import Path
from typing import Any

from bayesprog.errors import BayesProgError
from fingerprint_slam.mission.config import ConfigError
from fingerprint_slam.sweep.cells import Cell

__all__ = [
    "BUILTIN_JOBS",
    "CellError",
    "execute_cell",
    "job_config",
    "nest",
    "numeric_leaves",
    "resolve_job_function",
    "run_job",
    "started_marker",
]

#: the built-in jobs; any other job is a ``"package.module:function"``
BUILTIN_JOBS = ("mission", "experiment", "evaluate-log")

#: report entries that repeat the cell's parameters rather than measure anything
_NOT_METRICS = ("seed", "config")

#: how much of a failed cell's captured output its failure file keeps (characters)
_OUTPUT_TAIL = 4000

_FUNCTION = re.compile(r"[A-Za-z_][A-Za-z0-9_]*(\.[A-Za-z_][A-Za-z0-9_]*)*:[A-Za-z_][A-Za-z0-9_]*")


class CellError(BayesProgError):
    """A cell's job raised: ``summary`` is its one-line error, ``details`` the traceback and
    the tail of what the job printed.  (Both live in ``args`` so that the error crosses a
    process boundary intact.)"""

    def __init__(self, summary: str, details: str = "") -> None:
        super().__init__(summary, details)

    @property
    def summary(self) -> str:
        """The one-line error."""
        return str(self.args[0])

    @property
    def details(self) -> str:
        """The traceback and the tail of the job's output."""
        return str(self.args[1])

    def __str__(self) -> str:
        return self.summary


def nest(overrides: Mapping[str, Any]) -> dict[str, Any]:
    """Dotted keys as the nested tables of the configuration loader
    (``{"slam.loops.enabled": False}`` → ``{"slam": {"loops": {"enabled": False}}}``)."""
    for shorter in overrides:
        for longer in overrides:
            if longer.startswith(shorter + "."):
                raise ConfigError(f"override {shorter} and override {longer} set the same "
                                  "branch")
    tree: dict[str, Any] = {}
    for key, value in overrides.items():
        parts = key.split(".")
        if not all(parts):
            raise ConfigError(f"override {key!r}: not a dotted key")
        node = tree
        for part in parts[:-1]:
            node = node.setdefault(part, {})
        node[parts[-1]] = value
    return tree


def job_config(job: str, seed: int, target: str | None, overrides: Mapping[str, Any],
               quick: bool | None = None, config: str | None = None) -> Any:
    """The configuration tree a built-in job runs with (None for ``experiment``).

    Args:
        job: ``"mission"`` or ``"evaluate-log"`` (``"experiment"`` has no tree).
        seed: the cell's seed.
        target: the world (mission) the job runs on.
        overrides: dotted keys of the tree and their values.
        quick: the mission's quick flag (None: the configuration's own).
        config: a base configuration file (TOML) instead of the defaults.

    Returns:
        The :class:`~fingerprint_slam.mission.config.MissionConfig` or
        :class:`~fingerprint_slam.mission.log_eval.LogConfig`.

    Raises:
        ConfigError: naming the key at fault.
    """
    from fingerprint_slam.mission.config import MissionConfig, config_from_dict, load_config

    if job == "mission":
        base = load_config(config) if config else MissionConfig()
        tree = config_from_dict(nest(overrides), base)
        changes = {"seed": seed, "world": target}
        if quick is not None:
            changes["quick"] = quick
        return replace(tree, **changes)
    if job == "evaluate-log":
        from fingerprint_slam.mission.log_eval import LogConfig

        base = load_config(config, cls=LogConfig) if config else LogConfig()
        return replace(config_from_dict(nest(overrides), base, cls=LogConfig), seed=seed)
    return None


def resolve_job_function(text: str) -> Callable[..., Mapping[str, Any]]:
    """The function named by ``"package.module:function"`` (imported here).

    Raises:
        ConfigError: the text is not of that form, the module cannot be imported, or it
            has no such callable.
    """
    if not _FUNCTION.fullmatch(text):
        raise ConfigError(f"{text!r} is not 'package.module:function'")
    module_name, name = text.split(":")
    try:
        module = importlib.import_module(module_name)
    except ImportError as exc:
        raise ConfigError(f"{text!r}: cannot import {module_name} ({exc})") from None
    function = getattr(module, name, None)
    if not callable(function):
        raise ConfigError(f"{text!r}: {module_name} has no function {name}")
    return function


def numeric_leaves(tree: Mapping[str, Any], prefix: str = "") -> dict[str, float | int | None]:
    """The numbers of a nested mapping, keys joined with dots (module docstring)."""
    out: dict[str, float | int | None] = {}
    for key, value in tree.items():
        name = f"{prefix}{key}"
        if isinstance(value, Mapping):
            out.update(numeric_leaves(value, name + "."))
        elif isinstance(value, bool) or not isinstance(value, numbers.Real):
            continue
        elif isinstance(value, numbers.Integral):
            out[name] = int(value)
        else:
            out[name] = float(value) if math.isfinite(value) else None
    return out


def _report_metrics(path: Path) -> dict[str, float | int | None]:
    report = json.loads(path.read_text(encoding="utf-8"))
    return numeric_leaves({k: v for k, v in report.items() if k not in _NOT_METRICS})


def run_job(cell: Cell, out: Path) -> dict[str, float | int | None]:
    """Run ``cell``'s job with its outputs under ``out``; returns its metrics."""
    overrides = cell.override_dict()
    if cell.job == "mission":
        from fingerprint_slam.mission.run import run_mission

        config = job_config("mission", cell.seed, cell.target, overrides, cell.quick,
                            cell.config)
        run_mission(config, out, progress=False)
        return _report_metrics(out / "report.json")
    if cell.job == "evaluate-log":
        from fingerprint_slam.mission.log_eval import evaluate_log

        config = job_config("evaluate-log", cell.seed, cell.target, overrides,
                            config=cell.config)
        evaluate_log(cell.target, out, config, progress=False)
        return _report_metrics(out / "report.json")
    if cell.job == "experiment":
        from fingerprint_slam.experiments import run_experiment

        paths = run_experiment(cell.target, seed=cell.seed, out=out, quick=bool(cell.quick))
        return _report_metrics(Path(paths["json"]))
    function = resolve_job_function(cell.job)
    result = function(seed=cell.seed, world_or_log=cell.target, overrides=overrides, out=out)
    if not isinstance(result, Mapping):
        raise TypeError(f"{cell.job} returned {type(result).__name__}, not a dict of metrics")
    return numeric_leaves(result)


def started_marker(out: str | Path, cell: Cell, submission: int) -> Path:
    """The file :func:`execute_cell` creates when submission ``submission`` of ``cell``
    starts: it tells a worker that died running the cell from one that died before."""
    return Path(out) / "runs" / cell.id / f".started-{submission}"


def execute_cell(cell: Cell, out: str, submission: int = 1) -> dict[str, Any]:
    """Run one attempt of ``cell`` (the task a worker runs; also the serial mode's step).

    Args:
        cell: the cell.
        out: the sweep's output folder; the job writes under ``out/runs/<cell-id>/``.
        submission: the number of this submission of the cell (names its start marker).

    Returns:
        ``{"metrics": {...}, "wall_s": seconds}``.

    Raises:
        CellError: the job raised (its output, captured, goes into the error's details).
    """
    run_dir = Path(out) / "runs" / cell.id
    run_dir.mkdir(parents=True, exist_ok=True)
    started_marker(out, cell, submission).touch()
    captured = io.StringIO()
    clock = time.perf_counter()
    try:
        # the jobs print protocols and progress bars; in a sweep they would interleave
        with contextlib.redirect_stdout(captured), contextlib.redirect_stderr(captured):
            metrics = run_job(cell, run_dir)
    except Exception as exc:
        details = traceback.format_exc()
        output = captured.getvalue()[-_OUTPUT_TAIL:]
        if output:
            details += "\n--- output (tail) ---\n" + output
        summary = " ".join(f"{type(exc).__name__}: {exc}".split())
        raise CellError(summary, details) from None
    return {"metrics": metrics, "wall_s": time.perf_counter() - clock}
