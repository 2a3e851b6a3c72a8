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
no-return range of the old-style lasers, and must be a positive, finite number of metres of
at most :data:`MAX_LASER_RANGE`).  Plain or gzip files (by content).

A known line that cannot be parsed, a damaged gzip stream (truncated, corrupt, bad CRC), a
known line that is not UTF-8, a line longer than :data:`MAX_LINE_BYTES`, a laser line with
more than :data:`MAX_BEAMS` beams, and sensor limits out of range (a ROBOTLASER1 resolution
that is not positive or makes the scan turn more than once, a start angle beyond ±2π, a
maximum range that is not positive and finite) raise :class:`CarmenFormatError` with the
file and line number.  Comments and unknown lines are skipped whatever bytes they hold.

A real log of FLASER lines covers only the half circle in front of the robot, so the
fingerprints made from it are laser-only and span 180°.
"""

from __future__ import annotations

import gzip
import math
import re
import zlib
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from bayesprog.errors import DomainError, FileFormatError
from fingerprint_slam.sensors import LaserScan

__all__ = [
    "MAX_BEAMS",
    "MAX_LASER_RANGE",
    "MAX_LINE_BYTES",
    "CarmenFormatError",
    "CarmenOdometry",
    "carmen_records",
    "flaser_bearings",
    "read_carmen_scans",
]

#: no-return range of old-style lasers when the log has no PARAM for it (metres)
DEFAULT_MAX_RANGE = 80.0
#: upper bound on the number of beams (and of remissions) of one laser line; a 360° laser
#: at 0.25° has 1,440
MAX_BEAMS = 65_536
#: upper bound on a laser's no-return range, metres
MAX_LASER_RANGE = 10_000.0
#: upper bound on the length of one line of a log, bytes (a line of MAX_BEAMS ranges with
#: 10 characters each is under 1 MiB)
MAX_LINE_BYTES = 4 * 1024 * 1024

_RANGE_PARAMS = ("robot_front_laser_max", "robot_rear_laser_max")
_KNOWN_BYTES = (b"FLASER", b"RLASER", b"ROBOTLASER1", b"ODOM")
_RANGE_BYTES = tuple(name.encode() for name in _RANGE_PARAMS)
_INTEGER = re.compile(r"[+-]?[0-9]+")


class CarmenFormatError(FileFormatError):
    """A CARMEN log that cannot be read: a known line that cannot be parsed, a damaged
    gzip stream, a sensor limit out of range.  The message names file and line, which are
    also kept as ``path`` (= ``source``) and ``line``."""

    def __init__(self, path: str, line: int, message: str) -> None:
        super().__init__(f"{path}:{line}: {message}", source=path, line=line)
        self.path = path
        self.problem = message

    def __reduce__(self):
        return (type(self), (self.path, self.line, self.problem))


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
        return gzip.open(path, "rb")
    return open(path, "rb")


def _lines(handle, name: str) -> Iterator[tuple[int, str | None, bytes]]:
    """(line number, decoded line or None when it is not UTF-8, raw bytes) of each line;
    a damaged gzip stream or an over-long line raises CarmenFormatError."""
    lineno = 0
    while True:
        try:
            raw = handle.readline(MAX_LINE_BYTES + 1)
        except (EOFError, zlib.error, gzip.BadGzipFile) as err:
            problem = "the file ends inside the compressed data" if isinstance(err, EOFError) \
                else "corrupt compressed data"
            kind = "zlib.error" if isinstance(err, zlib.error) else type(err).__name__
            raise CarmenFormatError(
                name, lineno + 1, f"damaged gzip stream: {problem} ({kind}: {err})"
            ) from None
        if not raw:
            return
        lineno += 1
        if len(raw) > MAX_LINE_BYTES:
            raise CarmenFormatError(
                name, lineno, f"line longer than {MAX_LINE_BYTES:,} bytes (MAX_LINE_BYTES)"
            )
        try:
            text = raw.decode("utf-8")
        except UnicodeDecodeError:
            text = None
        yield lineno, text, raw


def _not_utf8(where: tuple[str, int], raw: bytes) -> CarmenFormatError:
    try:
        raw.decode("utf-8")
    except UnicodeDecodeError as err:
        return CarmenFormatError(
            *where, f"not UTF-8 text ({err.reason} at column {err.start + 1})"
        )
    return CarmenFormatError(*where, "not UTF-8 text")  # pragma: no cover


def _range_limit(where: tuple[str, int], what: str, token: str) -> float:
    """A no-return range in metres: positive, finite, at most MAX_LASER_RANGE."""
    try:
        value = float(token)
    except ValueError:
        raise CarmenFormatError(
            *where, f"{what} {_shown(token)} is not a number of metres"
        ) from None
    if not 0.0 < value <= MAX_LASER_RANGE:  # also refuses NaN and inf
        raise CarmenFormatError(
            *where,
            f"{what} {_shown(token)} must be a positive, finite range of at most "
            f"{MAX_LASER_RANGE:g} m (MAX_LASER_RANGE)",
        )
    return value


def _scan(where: tuple[str, int], kind: str, **fields) -> LaserScan:
    try:
        return LaserScan(**fields)
    except DomainError as err:
        raise CarmenFormatError(*where, f"{kind}: {err}") from None


def _shown(token: str) -> str:
    return repr(token) if len(token) <= 40 else repr(token[:40]) + f"... ({len(token)} characters)"


def _floats(where: tuple[str, int], kind: str, tokens: list[str], what: str) -> np.ndarray:
    try:
        values = np.array(list(map(float, tokens)), dtype=float)
    except ValueError:
        bad = next((t for t in tokens if not _is_float(t)), "")
        raise CarmenFormatError(*where, f"{kind}: {what}: {_shown(bad)} is not a number") from None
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
    if not _INTEGER.fullmatch(token):
        raise CarmenFormatError(*where, f"{kind}: {what} {_shown(token)} is not an integer")
    digits = token.lstrip("+-").lstrip("0") or "0"
    if token.startswith("-") and digits != "0":
        shown = token if len(token) <= 30 else f"a {len(digits)}-digit number"
        raise CarmenFormatError(*where, f"{kind}: {what} {shown} is negative")
    if len(digits) > 9 or int(digits) > MAX_BEAMS:
        shown = digits if len(digits) <= 30 else f"a {len(digits)}-digit number"
        raise CarmenFormatError(
            *where, f"{kind}: {what} {shown} is above the limit of {MAX_BEAMS:,} (MAX_BEAMS)"
        )
    return int(digits)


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
    return _scan(
        where,
        kind,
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
    start, _fov, resolution, max_range = (float(v) for v in head[:4])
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
    if resolution * (n - 1) > 2.0 * math.pi + 1e-6:
        raise CarmenFormatError(
            *where,
            f"{kind}: {n} beams at a resolution of {resolution!r} rad span "
            f"{resolution * (n - 1):.6g} rad, more than one turn",
        )
    if not abs(start) <= 2.0 * math.pi:
        raise CarmenFormatError(
            *where, f"{kind}: start angle {start!r} rad lies beyond ±2π"
        )
    if not 0.0 < max_range <= MAX_LASER_RANGE:
        raise CarmenFormatError(
            *where,
            f"{kind}: max_range {max_range!r} must be a positive, finite range of at most "
            f"{MAX_LASER_RANGE:g} m (MAX_LASER_RANGE)",
        )
    return _scan(
        where,
        kind,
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

    Args:
        path: a plain or gzipped log.
        max_range: metres; overrides the no-return range of old-style lasers, which is
            otherwise taken from the log's PARAM lines, else DEFAULT_MAX_RANGE.

    Returns:
        An iterator over the records, in file order.  A malformed log raises
        :class:`CarmenFormatError` (naming the file and line) when the iteration reaches
        the line at fault; a bad ``max_range`` raises :class:`~bayesprog.errors.DomainError`.
    """
    path = Path(path)
    if max_range is not None and not (
        isinstance(max_range, int | float) and 0.0 < max_range <= MAX_LASER_RANGE
    ):
        raise DomainError(
            f"carmen_records: max_range {max_range!r} must be a positive, finite range of at "
            f"most {MAX_LASER_RANGE:g} m"
        )
    return _records(path, max_range)


def _records(
    path: Path, max_range: float | None
) -> Iterator[tuple[int, str, LaserScan | CarmenOdometry]]:
    front = rear = None
    with _open(path) as handle:
        for lineno, line, raw in _lines(handle, str(path)):
            where = (str(path), lineno)
            if line is None:
                head = raw.split(maxsplit=2)
                if head and (head[0] in _KNOWN_BYTES or (
                        head[0] == b"PARAM" and len(head) > 1 and head[1] in _RANGE_BYTES)):
                    raise _not_utf8(where, raw)
                continue  # a comment, another PARAM, an unknown line: its bytes do not matter
            fields = line.split()
            if not fields or fields[0].startswith("#"):
                continue
            kind = fields[0]
            if kind == "PARAM" and len(fields) >= 2 and fields[1] in _RANGE_PARAMS:
                if len(fields) < 3:
                    raise CarmenFormatError(*where, f"PARAM {fields[1]}: missing the value")
                value = _range_limit(where, f"PARAM {fields[1]}", fields[2])
                if fields[1] == "robot_front_laser_max":
                    front = value
                else:
                    rear = value
            elif kind in ("FLASER", "RLASER"):
                limit = front if kind == "FLASER" else rear
                if max_range is not None:
                    limit = float(max_range)
                elif limit is None:
                    limit = DEFAULT_MAX_RANGE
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
    "FLASER", "RLASER", "ROBOTLASER1"); see :func:`carmen_records`.

    Raises :class:`~bayesprog.errors.DomainError` for an unknown line type in ``lasers``
    and :class:`CarmenFormatError` for a malformed log.
    """
    lasers = tuple(lasers)
    unknown = set(lasers) - {"FLASER", "RLASER", "ROBOTLASER1"}
    if unknown:
        raise DomainError(f"unknown laser line types {sorted(unknown)}")
    records = carmen_records(path, max_range)
    return (record for _, kind, record in records if kind in lasers)  # type: ignore[misc]
