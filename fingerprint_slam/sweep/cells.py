"""One cell of a sweep: a job run on one world, log or experiment, with one seed and one
combination of configuration overrides; its stable id.

A cell's id is a readable prefix and a short hash, e.g. ``mission-office-s0-3f9c01a2b4``:
the prefix names the job, the input and the seed; the hash is the SHA-256 of the cell's
parameters written as canonical JSON (job, input as written in the spec, seed, overrides,
quick, and the SHA-256 of a base configuration file's text, not its path).  The same
parameters give the same id in every run, so a rerun finds the cells it has finished;
changing any of them, or the text of the configuration file, makes a new cell.  The
*grid point* of a cell (its id without the seed) groups the seeds in the summary.
"""

from __future__ import annotations

import hashlib
import json
import re
from dataclasses import dataclass
from typing import Any

__all__ = ["Cell", "make_cell"]

#: at most this many characters of the input in a cell id (the hash keeps ids distinct)
_SLUG_LENGTH = 32


@dataclass(frozen=True)
class Cell:
    """One run of a job: what it runs on and with which seed and overrides.

    id: the stable id (module docstring); point: the grid point (the id without the seed);
    job: ``"mission"``, ``"experiment"``, ``"evaluate-log"`` or ``"package.module:function"``;
    input: the world, log or experiment as written in the spec (None: a user's job without
    one); target: what the job runs on (a log or world file as an absolute path, else the
    name); seed: the seed; overrides: (dotted key, value) pairs in the spec's order;
    quick: the job's quick flag (None: the configuration's own); config: the absolute path
    of a base configuration file, or None; config_digest: the SHA-256 of its text.
    """

    id: str
    point: str
    job: str
    input: str | None
    target: str | None
    seed: int
    overrides: tuple[tuple[str, Any], ...] = ()
    quick: bool | None = None
    config: str | None = None
    config_digest: str | None = None

    def override_dict(self) -> dict[str, Any]:
        """The overrides as a dict of dotted keys (a copy, lists as lists)."""
        return {key: _plain(value) for key, value in self.overrides}

    def params(self) -> dict[str, Any]:
        """The cell's parameters as JSON-ready values (what its result file repeats)."""
        return {"id": self.id, "point": self.point, "job": self.job, "input": self.input,
                "seed": self.seed, "overrides": self.override_dict(), "quick": self.quick,
                "config": self.config}


def _plain(value: Any) -> Any:
    """A TOML value with its tuples as lists (JSON's and the configuration loader's view)."""
    if isinstance(value, tuple | list):
        return [_plain(v) for v in value]
    if isinstance(value, dict):
        return {k: _plain(v) for k, v in value.items()}
    return value


def _frozen(value: Any) -> Any:
    """A TOML value with its lists as tuples, so that a cell holds no mutable list."""
    if isinstance(value, tuple | list):
        return tuple(_frozen(v) for v in value)
    if isinstance(value, dict):
        return {k: _frozen(v) for k, v in value.items()}
    return value


def _slug(text: str) -> str:
    """``text`` reduced to the characters that are safe in a file name."""
    name = text.rsplit("/", 1)[-1]
    for suffix in (".gz", ".log", ".json", ".toml"):
        name = name.removesuffix(suffix)
    name = re.sub(r"[^A-Za-z0-9_.-]+", "-", name).strip("-.")
    return name[:_SLUG_LENGTH] or "x"


def _digest(payload: dict[str, Any]) -> str:
    text = json.dumps(payload, sort_keys=True, separators=(",", ":"), ensure_ascii=True,
                      default=str)
    return hashlib.sha256(text.encode("ascii")).hexdigest()[:10]


def make_cell(job: str, input: str | None, target: str | None, seed: int,
              overrides: tuple[tuple[str, Any], ...] = (), quick: bool | None = None,
              config: str | None = None, config_digest: str | None = None) -> Cell:
    """The cell of these parameters, with its id and grid point (module docstring).

    Args:
        job: the job (``"mission"``, ``"experiment"``, ``"evaluate-log"`` or
            ``"package.module:function"``).
        input: the world, log or experiment name as written in the spec, or None.
        target: what the job runs on (absolute path of a file, else the name).
        seed: the seed, an integer >= 0.
        overrides: (dotted key, value) pairs.
        quick: the job's quick flag, None for the configuration's own.
        config: the absolute path of a base configuration file, or None.
        config_digest: the SHA-256 of that file's text (part of the id, the path is not).

    Returns:
        The :class:`Cell`.
    """
    overrides = tuple((key, _frozen(value)) for key, value in overrides)
    point_params = {"job": job, "input": input, "quick": quick, "config": config_digest,
                    "overrides": [[key, _plain(value)] for key, value in overrides]}
    job_name = job.rsplit(":", 1)[-1]
    prefix = _slug(job_name) + (f"-{_slug(input)}" if input is not None else "")
    point = f"{prefix}-{_digest(point_params)}"
    cell_id = f"{prefix}-s{seed}-{_digest({**point_params, 'seed': seed})}"
    return Cell(id=cell_id, point=point, job=job, input=input, target=target, seed=seed,
                overrides=overrides, quick=quick, config=config, config_digest=config_digest)
