"""The sweep spec: a TOML file naming a grid of jobs x inputs x overrides x seeds.

Format (``fpslam sweep --example`` prints a small one)::

    seeds = [0, 1]          # the seeds every job runs with (or a count: 3 = [0, 1, 2]);
                            # default [0]
    metrics = ["localization_success", "mean_step_ms"]
                            # optional: the metrics summary.md and summary.png show
                            # (default: each job's main ones); summary.csv has them all

    [[jobs]]                # one table per job; the grid is the union of the jobs' grids
    job = "mission"         # mission | experiment | evaluate-log | "package.module:function"
    worlds = ["office", "symmetric"]
                            # mission: built-in worlds or world files (default ["office"])
    quick = true            # mission, experiment: the small sizes (default: the
                            # configuration's; experiment: false)
    config = "base.toml"    # mission, evaluate-log: a configuration file the overrides
                            # apply to (default: the command's defaults)
    seeds = [0, 1, 2]       # optional: this job's seeds instead of the top-level ones

    [jobs.overrides]        # mission, evaluate-log, user jobs: dotted keys of the
                            # configuration tree, each with the array of values to sweep;
                            # the grid is their product.  A single value (not an array)
                            # is fixed; an array-valued setting is swept as [[...], [...]]
    "slam.localizer.reset.mix" = [0.25, 0.75]
    preset = ["thesis", "mission"]

    [[jobs]]
    job = "experiment"
    experiments = ["table5.1", "table5.3"]  # names of ``fpslam experiment``

    [[jobs]]
    job = "evaluate-log"
    logs = ["intel-corrected.log.gz"]       # CARMEN logs

    [[jobs]]
    job = "mypackage.jobs:measure"          # a user's job function
    worlds = ["a", "b"]                     # or logs = [...]; optional

Paths (world files, logs, config) are relative to the spec's folder.  The cells of the
grid are each job x each of its worlds / logs / experiments x each combination of
overrides x each seed.  Overrides are keys of the configuration tree of
``fpslam mission`` (:mod:`fingerprint_slam.mission.config`) or of ``fpslam evaluate-log``
(:class:`~fingerprint_slam.mission.log_eval.LogConfig`); seed, world and quick are axes
of the sweep, not overrides.  A user's job gets its overrides unchecked; its signature
is in :mod:`fingerprint_slam.sweep.jobs`.

An error in a spec is a :class:`SpecError` that names the file and the key at fault,
e.g. "jobs[0].overrides: unknown configuration key slam.localizer.reset.mixx (...)".
"""

from __future__ import annotations

import hashlib
import itertools
import tomllib
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from fingerprint_slam.mission.config import ConfigError
from fingerprint_slam.sweep.cells import Cell, make_cell
from fingerprint_slam.sweep.jobs import BUILTIN_JOBS, job_config, resolve_job_function

__all__ = ["EXAMPLE_SPEC", "JobSpec", "SpecError", "SweepSpec", "load_spec", "parse_spec"]


class SpecError(ConfigError):
    """A sweep spec that cannot be used; the message names the file and the key."""


EXAMPLE_SPEC = """\
# An fpslam sweep: the quick simulated mission on the office world with two values of
# sensor resetting's mix, two seeds each: a 2 x 2 grid of 4 cells (about a minute on 2
# cores).  Run:  fpslam sweep THIS.toml --out DIR
seeds = [0, 1]
metrics = ["localization_success", "localization_success_lenient", "kidnappings_recovered",
           "mean_step_ms"]

[[jobs]]
job = "mission"
worlds = ["office"]
quick = true

[jobs.overrides]
"slam.localizer.reset.mix" = [0.25, 0.75]
"""

#: the keys a job table may have besides ``job`` and ``seeds``, by job
_JOB_KEYS = {
    "mission": {"worlds", "quick", "config", "overrides"},
    "experiment": {"experiments", "quick"},
    "evaluate-log": {"logs", "config", "overrides"},
    "function": {"worlds", "logs", "overrides"},
}

#: the axes of the sweep, never overrides, and the job keys that set them
_AXES = {
    "mission": {"seed": "seeds = [...]", "world": "worlds = [...]", "quick": "quick = true"},
    "evaluate-log": {"seed": "seeds = [...]"},
}


@dataclass(frozen=True)
class JobSpec:
    """One job of a spec, validated.

    job: the job; inputs: its worlds, logs or experiments as written (``(None,)`` for a
    user's job without any); targets: the same resolved (files as absolute paths);
    seeds: its seeds; overrides: (dotted key, values swept) pairs; quick: its quick flag
    (None: the configuration's); config: a base configuration file (absolute path);
    config_digest: the SHA-256 of that file's text.
    """

    job: str
    inputs: tuple[str | None, ...]
    targets: tuple[str | None, ...]
    seeds: tuple[int, ...]
    overrides: tuple[tuple[str, tuple[Any, ...]], ...] = ()
    quick: bool | None = None
    config: str | None = None
    config_digest: str | None = None

    def combinations(self) -> list[tuple[tuple[str, Any], ...]]:
        """Every combination of override values, as (key, value) pairs."""
        keys = [key for key, _ in self.overrides]
        return [tuple(zip(keys, values, strict=True))
                for values in itertools.product(*(values for _, values in self.overrides))]

    def cells(self) -> list[Cell]:
        """The job's cells: inputs x override combinations x seeds, in that order."""
        return [make_cell(self.job, input_, target, seed, combination, self.quick,
                          self.config, self.config_digest)
                for input_, target in zip(self.inputs, self.targets, strict=True)
                for combination in self.combinations() for seed in self.seeds]


@dataclass(frozen=True)
class SweepSpec:
    """A validated spec: its jobs, the metrics its summary shows (empty: the jobs'
    defaults), the file it came from and its text."""

    jobs: tuple[JobSpec, ...]
    metrics: tuple[str, ...] = ()
    source: str = "<spec>"
    text: str = ""

    def cells(self) -> list[Cell]:
        """Every cell of the grid once, in the spec's order."""
        seen: dict[str, Cell] = {}
        for job in self.jobs:
            for cell in job.cells():
                seen.setdefault(cell.id, cell)  # two equal jobs are the same cells
        return list(seen.values())


def _seeds(value: Any, where: str) -> tuple[int, ...]:
    if isinstance(value, int) and not isinstance(value, bool):
        if value < 1:
            raise SpecError(f"{where} = {value!r}: a count of seeds must be >= 1")
        return tuple(range(value))
    if not isinstance(value, list) or not value:
        raise SpecError(f"{where} = {value!r}: expected a non-empty array of seeds or a count")
    for seed in value:
        if isinstance(seed, bool) or not isinstance(seed, int) or seed < 0:
            raise SpecError(f"{where}: seed {seed!r} must be an integer >= 0")
    if len(set(value)) != len(value):
        raise SpecError(f"{where} = {value!r}: a seed is repeated")
    return tuple(value)


def _strings(value: Any, where: str) -> list[str]:
    if not isinstance(value, list) or not value or not all(isinstance(v, str) for v in value):
        raise SpecError(f"{where} = {value!r}: expected a non-empty array of strings")
    if len(set(value)) != len(value):
        raise SpecError(f"{where} = {value!r}: an entry is repeated")
    return value


def _file(base: Path, name: str, where: str, what: str) -> str:
    path = (base / name).resolve()
    if not path.is_file():
        raise SpecError(f"{where} = {name!r}: no such {what} ({path})")
    return str(path)


def _flat_overrides(raw: Any, where: str, prefix: str = "") -> list[tuple[str, tuple]]:
    """Dotted keys and their values to sweep; tables nest keys, an array lists values."""
    if not isinstance(raw, Mapping):
        raise SpecError(f"{where} = {raw!r}: expected a table of dotted keys")
    out: list[tuple[str, tuple]] = []
    for key, value in raw.items():
        name = f"{prefix}{key}"
        if isinstance(value, Mapping):
            out += _flat_overrides(value, where, name + ".")
        elif isinstance(value, list):
            if not value:
                raise SpecError(f"{where}.{name} = []: no value to sweep")
            out.append((name, tuple(value)))
        else:
            out.append((name, (value,)))
    return out


def _inputs(kind: str, raw: Mapping[str, Any], base: Path, where: str):
    """(inputs as written, targets) of a job."""
    if kind == "mission":
        from fingerprint_slam.sim.world import BUILTIN_WORLDS

        worlds = _strings(raw.get("worlds", ["office"]), f"{where}.worlds")
        targets = []
        for i, world in enumerate(worlds):
            if world in BUILTIN_WORLDS:
                targets.append(world)
            elif (base / world).is_file():
                targets.append(str((base / world).resolve()))
            else:
                raise SpecError(f"{where}.worlds[{i}] = {world!r}: neither a built-in world "
                                f"({', '.join(BUILTIN_WORLDS)}) nor a world file")
        return worlds, targets
    if kind == "experiment":
        from fingerprint_slam.experiments import EXPERIMENTS

        if "experiments" not in raw:
            raise SpecError(f"{where}: an experiment job needs experiments = [...] (of "
                            f"{', '.join(EXPERIMENTS)})")
        names = _strings(raw["experiments"], f"{where}.experiments")
        for i, name in enumerate(names):
            if name not in EXPERIMENTS:
                raise SpecError(f"{where}.experiments[{i}] = {name!r}: unknown experiment; "
                                f"choose one of {', '.join(EXPERIMENTS)}")
        return names, list(names)
    if kind == "evaluate-log" and "logs" not in raw:
        raise SpecError(f"{where}: an evaluate-log job needs logs = [...]")
    if "logs" in raw and "worlds" in raw:
        raise SpecError(f"{where}: give worlds or logs, not both")
    if "logs" in raw:
        logs = _strings(raw["logs"], f"{where}.logs")
        return logs, [_file(base, log, f"{where}.logs[{i}]", "log") for i, log in
                      enumerate(logs)]
    if "worlds" in raw:
        worlds = _strings(raw["worlds"], f"{where}.worlds")
        return worlds, list(worlds)
    return [None], [None]


def _job(raw: Any, where: str, seeds: tuple[int, ...], base: Path) -> JobSpec:
    if not isinstance(raw, Mapping):
        raise SpecError(f"{where}: expected a table, got {raw!r}")
    job = raw.get("job")
    if not isinstance(job, str):
        raise SpecError(f"{where}.job: missing or not a string; choose "
                        f"{', '.join(BUILTIN_JOBS)} or 'package.module:function'")
    kind = job if job in BUILTIN_JOBS else "function"
    if kind == "function":
        if ":" not in job:
            raise SpecError(f"{where}.job = {job!r}: choose {', '.join(BUILTIN_JOBS)} or "
                            "'package.module:function'")
        try:
            resolve_job_function(job)
        except ConfigError as exc:
            raise SpecError(f"{where}.job: {exc}") from None
    allowed = _JOB_KEYS[kind] | {"job", "seeds"}
    unknown = sorted(set(raw) - allowed)
    if unknown:
        raise SpecError(f"{where}: unknown key {unknown[0]!r} (a {job} job takes: "
                        f"{', '.join(sorted(allowed))})")
    if "seeds" in raw:
        seeds = _seeds(raw["seeds"], f"{where}.seeds")
    quick = raw.get("quick")
    if quick is not None and not isinstance(quick, bool):
        raise SpecError(f"{where}.quick = {quick!r}: expected true or false")
    if kind == "experiment":
        quick = bool(quick)
    config = digest = None
    if "config" in raw:
        if not isinstance(raw["config"], str):
            raise SpecError(f"{where}.config = {raw['config']!r}: expected a file name")
        config = _file(base, raw["config"], f"{where}.config", "configuration file")
        digest = hashlib.sha256(Path(config).read_bytes()).hexdigest()
    overrides = _flat_overrides(raw.get("overrides", {}), f"{where}.overrides")
    for key, _ in overrides:
        if key in _AXES.get(kind, ()):
            raise SpecError(f"{where}.overrides.{key}: {key} is an axis of the sweep (give "
                            f"{_AXES[kind][key]} instead)")
    inputs, targets = _inputs(kind, raw, base, where)
    spec = JobSpec(job=job, inputs=tuple(inputs), targets=tuple(targets), seeds=seeds,
                   overrides=tuple(overrides), quick=quick, config=config,
                   config_digest=digest)
    if kind in _AXES:
        if config is not None:
            try:
                job_config(kind, seeds[0], targets[0], {}, quick, config)
            except ConfigError as exc:
                raise SpecError(f"{where}.config: {exc}") from None
        # build every combination's tree once here, so that a bad key stops the sweep
        # before anything runs
        for combination in spec.combinations():
            try:
                job_config(kind, seeds[0], targets[0], dict(combination), quick, config)
            except ConfigError as exc:
                raise SpecError(f"{where}.overrides: {exc}") from None
    return spec


def parse_spec(text: str, source: str = "<spec>", base: str | Path = ".") -> SweepSpec:
    """The spec in TOML ``text`` (format: module docstring).

    Args:
        text: the TOML text.
        source: the file name messages name.
        base: the folder relative paths in the spec are taken from.

    Returns:
        The validated :class:`SweepSpec`.

    Raises:
        SpecError: naming ``source`` and the key at fault.
    """
    try:
        raw = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise SpecError(f"{source}: not valid TOML ({exc})") from None
    try:
        unknown = sorted(set(raw) - {"seeds", "metrics", "jobs"})
        if unknown:
            raise SpecError(f"unknown key {unknown[0]!r} (the keys of a spec: jobs, metrics, "
                            "seeds)")
        seeds = _seeds(raw.get("seeds", [0]), "seeds")
        metrics = raw.get("metrics", [])
        if metrics:
            metrics = _strings(metrics, "metrics")
        jobs = raw.get("jobs")
        if not isinstance(jobs, list) or not jobs:
            raise SpecError("jobs: no job; add a [[jobs]] table with job = \"mission\" (or "
                            "experiment, evaluate-log, 'package.module:function')")
        specs = tuple(_job(job, f"jobs[{i}]", seeds, Path(base)) for i, job in enumerate(jobs))
    except SpecError as exc:
        raise SpecError(f"{source}: {exc}") from None
    return SweepSpec(jobs=specs, metrics=tuple(metrics), source=source, text=text)


def load_spec(path: str | Path) -> SweepSpec:
    """The spec in the TOML file ``path``; paths in it are relative to its folder.

    Raises:
        SpecError: the file cannot be read, or naming the key at fault.
    """
    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise SpecError(f"{path}: no such sweep spec") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise SpecError(f"{path}: cannot be read ({exc})") from None
    return parse_spec(text, str(path), path.parent)
