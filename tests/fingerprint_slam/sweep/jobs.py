"""Job functions for the sweep tests, named ``tests.fingerprint_slam.sweep.jobs:NAME`` in
the specs (so that a LocalCluster's worker processes import them by name).

Each has the user-job signature of :mod:`fingerprint_slam.sweep.jobs`.  A job that must
know whether it ran before (the first attempt of a cell) leaves a marker file in its
``out`` folder, which the sweep keeps between the two attempts of a cell.
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any


def square(*, seed: int, world_or_log: str | None, overrides: dict[str, Any],
           out: Path) -> dict[str, Any]:
    """A small deterministic computation of the seed, the input and the overrides."""
    scale = float(overrides.get("scale", 1.0))
    offset = len(world_or_log or "")
    return {"value": scale * seed * seed + offset, "nested": {"half": seed / 2},
            "flag": True, "label": "not a metric", "seeds": [seed]}


def _first_attempt(out: Path) -> bool:
    marker = out / "attempted"
    if marker.exists():
        return False
    marker.write_text("1")
    return True


def exit_once(*, seed: int, world_or_log: str | None, overrides: dict[str, Any],
              out: Path) -> dict[str, Any]:
    """Kills its worker process on the cell's first attempt; succeeds on the second."""
    if _first_attempt(out):
        os._exit(1)
    return square(seed=seed, world_or_log=world_or_log, overrides=overrides, out=out)


def exit_always(*, seed: int, world_or_log: str | None, overrides: dict[str, Any],
                out: Path) -> dict[str, Any]:
    """Kills its worker process every time."""
    os._exit(1)


def raise_once(*, seed: int, world_or_log: str | None, overrides: dict[str, Any],
               out: Path) -> dict[str, Any]:
    """Raises on the cell's first attempt; succeeds on the second."""
    if _first_attempt(out):
        raise RuntimeError("a transient failure")
    return square(seed=seed, world_or_log=world_or_log, overrides=overrides, out=out)


def raise_always(*, seed: int, world_or_log: str | None, overrides: dict[str, Any],
                 out: Path) -> dict[str, Any]:
    """Raises every time, printing something first (kept in the failure file)."""
    print("about to fail")
    raise ValueError(f"seed {seed} cannot be used")


def raise_while(*, seed: int, world_or_log: str | None, overrides: dict[str, Any],
                out: Path) -> dict[str, Any]:
    """Raises while the file named by the override ``block`` exists."""
    if Path(overrides["block"]).exists():
        raise RuntimeError("blocked")
    return square(seed=seed, world_or_log=world_or_log, overrides=overrides, out=out)


def cores(*, seed: int, world_or_log: str | None, overrides: dict[str, Any],
          out: Path) -> dict[str, Any]:
    """The cores this process may run on: how many, and the first."""
    allowed = os.sched_getaffinity(0)
    return {"cores": len(allowed), "first": min(allowed)}
