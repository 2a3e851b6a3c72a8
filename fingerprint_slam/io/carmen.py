"""Reader for robot logs in the CARMEN text format (old-style and ROBOTLASER1 lines).

Known lines (fields separated by white space):

* ``FLASER n r1 .. rn x y θ odom_x odom_y odom_θ timestamp [host logger_timestamp]`` --
  the front laser: n ranges in metres over 180° in front of the robot; beam i looks at
  −90° + i·180°/n for even n (360 beams: −90° .. +89.5°), −90° + i·180°/(n − 1) for odd
  n (181 beams: −90° .. +90°); (x, y, θ) is the laser's logged pose (metres, radians);
* ``RLASER`` -- the same for the rear laser, whose bearings are turned by 180°;
* ``ROBOTLASER1 type start_angle fov resolution max_range accuracy remission_mode n
  r1..rn m e1..em laser_x laser_y laser_θ robot_x robot_y robot_θ tv rv forward_safety
  side_safety turn_axis timestamp [host logger_timestamp]``;
* ``ODOM x y θ tv rv accel timestamp [host logger_timestamp]``.

Anything else -- ``#`` comments, ``PARAM``, ``NEFF``, ``SYNC``, unknown types, blank
lines -- is skipped (``PARAM robot_front_laser_max`` / ``robot_rear_laser_max`` set the
no-return range of the old-style lasers).  A known line that cannot be parsed raises
:class:`CarmenFormatError` with the file and line number.  Plain or gzip files (by content).

A real log of FLASER lines covers only the half circle in front of the robot, so the
fingerprints made from it are laser-only and span 180°.
"""

from __future__ import annotations

import gzip
import math
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from fingerprint_slam.sensors import LaserScan

__all__ = [
    "CarmenFormatError",
    "CarmenOdometry",
    "carmen_records",
    "flaser_bearings",
    "read_carmen_scans",
]

#: no-return range of old-style lasers when the log has no PARAM for it (metres)
DEFAULT_MAX_RANGE = 80.0


class CarmenFormatError(ValueError):
    """A known CARMEN line that cannot be parsed; the message names file and line."""

    def __init__(self, path: str, line: int, message: str) -> None:
        super().__init__(f"{path}:{line}: {message}")
        self.path = path
        self.line = line


@dataclass(frozen=True)
class CarmenOdometry:
    """An ODOM line: pose (x, y metres, θ radians), speeds (m/s, rad/s), acceleration,
    timestamp (seconds)."""

    x: float
    y: float
    theta: float
    tv: float
    rv: float
    accel: float
    timestamp: float


def flaser_bearings(n: int) -> np.ndarray:
    """Bearings (radians, robot frame) of the n beams of an old-style front laser."""
    step = math.pi / (n - 1 if n % 2 else n)
    return -0.5 * math.pi + step * np.arange(n)


def _open(path: Path):
    with open(path, "rb") as probe:
        magic = probe.read(2)
    if magic == b"\x1f\x8b":
        return gzip.open(path, "rt", encoding="utf-8", errors="replace")
    return open(path, encoding="utf-8", errors="replace")


def _floats(where: tuple[str, int], kind: str, tokens: list[str], what: str) -> np.ndarray:
    try:
        values = np.asarray(tokens, dtype=float)
    except ValueError:
        bad = next(t for t in tokens if not _is_float(t))
        raise CarmenFormatError(*where, f"{kind}: {what}: {bad!r} is not a number") from None
    if not np.all(np.isfinite(values)):
        raise CarmenFormatError(*where, f"{kind}: {what}: not finite")
    return values


def _is_float(token: str) -> bool:
    try:
        float(token)
    except ValueError:
        return False
    return True


def _count(where: tuple[str, int], kind: str, token: str, what: str) -> int:
    try:
        n = int(token)
    except ValueError:
        raise CarmenFormatError(*where, f"{kind}: {what} {token!r} is not an integer") from None
    if n < 0:
        raise CarmenFormatError(*where, f"{kind}: {what} {n} is negative")
    return n


def _old_laser(where, kind: str, fields: list[str], max_range: float, rear: bool) -> LaserScan:
    if len(fields) < 2:
        raise CarmenFormatError(*where, f"{kind}: missing the number of beams")
    n = _count(where, kind, fields[1], "number of beams")
    if n < 2:
        raise CarmenFormatError(*where, f"{kind}: {n} beams; a scan needs at least 2")
    needed = 2 + n + 7
    if not needed <= len(fields) <= needed + 2:
        raise CarmenFormatError(
            *where,
            f"{kind}: {len(fields)} fields for {n} beams; expected {needed} to {needed + 2} "
            "(type, n, ranges, x y theta, odom x y theta, timestamp [host logger_timestamp])",
        )
    ranges = _floats(where, kind, fields[2 : 2 + n], "ranges")
    tail = _floats(where, kind, fields[2 + n : 2 + n + 7], "pose and timestamp")
    bearings = flaser_bearings(n) + (math.pi if rear else 0.0)
    return LaserScan(
        angles=bearings,
        ranges=ranges,
        max_range=max_range,
        min_range=0.0,
        pose=tail[0:3],
        timestamp=float(tail[6]),
    )


def _robot_laser(where, fields: list[str]) -> LaserScan:
    kind = "ROBOTLASER1"
    if len(fields) < 9:
        raise CarmenFormatError(*where, f"{kind}: {len(fields)} fields, too few for the header")
    head = _floats(where, kind, fields[2:8], "header")
    start, _fov, resolution, max_range = head[0], head[1], head[2], head[3]
    n = _count(where, kind, fields[8], "number of beams")
    k = 9 + n
    if len(fields) <= k:
        raise CarmenFormatError(*where, f"{kind}: line ends inside the {n} ranges")
    ranges = _floats(where, kind, fields[9:k], "ranges")
    m = _count(where, kind, fields[k], "number of remissions")
    rest = fields[k + 1 + m :]
    if not 12 <= len(rest) <= 14:
        raise CarmenFormatError(
            *where, f"{kind}: {len(rest)} fields after the remissions; expected 12 to 14"
        )
    tail = _floats(where, kind, rest[:12], "poses, speeds and timestamp")
    if n < 2 or not resolution > 0:
        raise CarmenFormatError(*where, f"{kind}: needs >= 2 beams and a positive resolution")
    return LaserScan(
        angles=start + resolution * np.arange(n),
        ranges=ranges,
        max_range=float(max_range),
        min_range=0.0,
        pose=tail[0:3],
        timestamp=float(tail[11]),
    )


def _odometry(where, fields: list[str]) -> CarmenOdometry:
    if not 8 <= len(fields) <= 10:
        raise CarmenFormatError(
            *where,
            f"ODOM: {len(fields)} fields; expected 8 to 10 (x y theta tv rv accel timestamp ...)",
        )
    v = _floats(where, "ODOM", fields[1:8], "values")
    return CarmenOdometry(*(float(x) for x in v))


def carmen_records(
    path: str | Path, max_range: float | None = None
) -> Iterator[tuple[int, str, LaserScan | CarmenOdometry]]:
    """(line number, line type, record) for each laser line (a :class:`LaserScan` with the logged
    pose and timestamp) and each ODOM line (:class:`CarmenOdometry`) of a log.

    ``max_range`` (metres) overrides the no-return range of old-style lasers, which is
    otherwise taken from the log's PARAM lines, else DEFAULT_MAX_RANGE.
    """
    path = Path(path)
    front = rear = None
    with _open(path) as handle:
        for lineno, line in enumerate(handle, start=1):
            fields = line.split()
            if not fields or fields[0].startswith("#"):
                continue
            kind = fields[0]
            where = (str(path), lineno)
            if kind == "PARAM" and len(fields) >= 3 and _is_float(fields[2]):
                if fields[1] == "robot_front_laser_max":
                    front = float(fields[2])
                elif fields[1] == "robot_rear_laser_max":
                    rear = float(fields[2])
            elif kind in ("FLASER", "RLASER"):
                limit = front if kind == "FLASER" else rear
                limit = max_range or limit or DEFAULT_MAX_RANGE
                yield lineno, kind, _old_laser(where, kind, fields, limit, kind == "RLASER")
            elif kind == "ROBOTLASER1":
                yield lineno, kind, _robot_laser(where, fields)
            elif kind == "ODOM":
                yield lineno, kind, _odometry(where, fields)


def read_carmen_scans(
    path: str | Path,
    lasers: tuple[str, ...] = ("FLASER", "ROBOTLASER1"),
    max_range: float | None = None,
) -> Iterator[LaserScan]:
    """The laser scans of a CARMEN log in file order (only lines of the ``lasers`` kinds:
    "FLASER", "RLASER", "ROBOTLASER1"); see :func:`carmen_records`."""
    unknown = set(lasers) - {"FLASER", "RLASER", "ROBOTLASER1"}
    if unknown:
        raise ValueError(f"unknown laser line types {sorted(unknown)}")
    for _, kind, record in carmen_records(path, max_range):
        if kind in lasers:
            yield record  # type: ignore[misc]
