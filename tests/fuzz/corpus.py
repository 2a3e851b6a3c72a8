"""Mutated copies of real input files, and what each parser must do with them.

Shared by the property tests of this folder and by ``benchmarks/fuzz_parsers.py``.

A *mutation* is a short list of operations ``(kind, position, choice)`` applied to the bytes
of a seed file: ``position`` in [0, 1) says where (a byte, a line or a number token, scaled
to what the file holds), ``choice`` picks the payload.  The kinds are those of the
reliability audit: bit flips, truncation, deleted, duplicated, moved and swapped lines,
numbers replaced by NaN, inf, -1, 1e308, 10⁴⁰⁰, a 5,000-digit integer, huge counts, stray
unicode and invalid UTF-8 bytes, and deep nesting.

A *target* is one parser: its seeds (real files: the .pomdp problems, the first lines of
CARMEN logs, plain and gzipped, the built-in worlds, saved maps, fingerprint strings), how
it is called on a file, and the checks an accepted input must pass (:class:`Invalid` when
it does not).  A parser meets its contract on an input when it either returns a result that
passes the checks or raises a :class:`~bayesprog.errors.BayesProgError`.
"""

from __future__ import annotations

import gzip
import importlib
import json
import math
import random
import re
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from functools import cache
from pathlib import Path
from typing import Any

import numpy as np

REPO = Path(__file__).resolve().parent.parent.parent
SHARED_DATA = REPO.parent / "shared" / "data"

#: replacements for a number token
NUMBERS = (
    b"nan", b"NaN", b"inf", b"-inf", b"Infinity", b"-1", b"0", b"1e308", b"-1e308",
    b"1e400", b"1" + b"0" * 400, b"9" * 5000, b"100000", b"99999999999999999999", b"-0",
    b"4e-324", b"2147483648", b"0.5", b"1.5", b"-0.25",
)
#: stray text inserted somewhere: unicode, NUL, invalid UTF-8 (lone continuation byte,
#: truncated sequence, encoded surrogate), non-ASCII digits and spaces
UNICODE = (
    "é".encode(), "\u2028".encode(), "\ufeff".encode(), "😀".encode(), b"\x00", b"\xff",
    b"\xc3(", b"\xed\xa0\x80", "\u0663".encode(), "\u00a0".encode(), "ℵ".encode(), b"\x80",
)
#: deep nesting and other structure
NESTING = (b"[" * 100_000, b"{" * 5_000, b"[" * 150 + b"]" * 150, b'{"a":' * 200, b"]", b"}")
KINDS = (
    "flip", "truncate", "delete_line", "duplicate_line", "move_line", "swap_lines",
    "number", "number", "number", "unicode", "nest",
)
_NUMBER = re.compile(rb"-?[0-9]+(?:\.[0-9]+)?(?:[eE][-+]?[0-9]+)?")

Op = tuple[str, float, int]


class Invalid(AssertionError):
    """A parser accepted an input and returned a result that breaks its contract."""


def mutate(data: bytes, ops: Sequence[Op]) -> bytes:
    """``data`` after the operations ``ops`` (see the module doc), applied in order."""
    buf = bytes(data)
    for kind, where, choice in ops:
        buf = _apply(buf, kind, min(max(where, 0.0), 1.0 - 1e-12), choice)
    return buf


def _apply(buf: bytes, kind: str, where: float, choice: int) -> bytes:
    if kind == "flip":
        if not buf:
            return buf
        i = int(where * len(buf))
        return buf[:i] + bytes([buf[i] ^ (1 << (choice % 8))]) + buf[i + 1 :]
    if kind == "truncate":
        return buf[: int(where * len(buf))]
    if kind == "unicode":
        i = int(where * (len(buf) + 1))
        return buf[:i] + UNICODE[choice % len(UNICODE)] + buf[i:]
    if kind == "nest":
        i = int(where * (len(buf) + 1))
        return buf[:i] + NESTING[choice % len(NESTING)] + buf[i:]
    if kind == "number":
        found = list(_NUMBER.finditer(buf))
        if not found:
            return buf
        m = found[int(where * len(found))]
        return buf[: m.start()] + NUMBERS[choice % len(NUMBERS)] + buf[m.end() :]
    lines = buf.splitlines(keepends=True)
    if not lines:
        return buf
    i = int(where * len(lines))
    j = choice % len(lines)
    if kind == "delete_line":
        del lines[i]
    elif kind == "duplicate_line":
        lines[i:i] = [lines[i]] * (1 + choice % 3)
    elif kind == "move_line":
        lines.insert(j, lines.pop(i))
    elif kind == "swap_lines":
        lines[i], lines[j] = lines[j], lines[i]
    else:
        raise ValueError(f"unknown mutation kind {kind!r}")
    return b"".join(lines)


def random_ops(rng: random.Random) -> list[Op]:
    """One to four random operations."""
    return [
        (rng.choice(KINDS), rng.random(), rng.randrange(1_000_000))
        for _ in range(rng.randint(1, 4))
    ]


# --------------------------------------------------------------------------- seeds


@dataclass(frozen=True)
class Seed:
    """A seed file: ``data`` is mutated; ``finish`` (e.g. gzip) is applied after mutating."""

    name: str
    data: bytes
    finish: Callable[[bytes], bytes] | None = None

    def make(self, ops: Sequence[Op]) -> bytes:
        out = mutate(self.data, ops)
        return out if self.finish is None else self.finish(out)


class MissingData(Exception):
    """The shared sample data this target needs is absent."""


def _shared(relative: str) -> Path:
    path = SHARED_DATA / relative
    if not path.exists():
        raise MissingData(
            f"data file {path} is absent (../shared/data is not beside this checkout)"
        )
    return path


POMDP_SEEDS = ("tiger.95", "4x3.95", "mini-hall2", "shuttle.95", "network", "tiger-grid", "hallway")
BIF_SEEDS = ("asia", "cancer", "earthquake", "survey", "sachs", "child")
CARMEN_SEEDS = ("freiburg-079", "intel", "orebro")
CARMEN_LINES = 200


def _gzip(data: bytes) -> bytes:
    return gzip.compress(data, compresslevel=6, mtime=0)


@cache
def pomdp_seeds() -> tuple[Seed, ...]:
    return tuple(
        Seed(name, _shared(f"pomdp/{name}.pomdp").read_bytes()) for name in POMDP_SEEDS
    )


@cache
def bif_seeds() -> tuple[Seed, ...]:
    return tuple(Seed(name, _shared(f"bif/{name}.bif").read_bytes()) for name in BIF_SEEDS)


def _head(path: Path, lines: int) -> bytes:
    out = []
    with gzip.open(path, "rb") as handle:
        for _ in range(lines):
            line = handle.readline()
            if not line:
                break
            out.append(line)
    return b"".join(out)


_ROBOTLASER = (
    b"PARAM robot_front_laser_max 50 host 1\n"
    b"PARAM robot_rear_laser_max 40 host 1\n"
    b"ROBOTLASER1 0 -1.5708 3.1416 0.0174533 8.0 0.01 0 3 1.0 2.0 3.0 0 "
    b"0.1 0.2 0.3 0.0 0.0 0.3 0.5 0.1 0.4 0.2 0.3 42.0 host 42.1\n"
    b"ODOM 1 2 0.5 0.3 0.1 0 7.5 host 7.6\n"
)


@cache
def carmen_seeds() -> tuple[Seed, ...]:
    """The first CARMEN_LINES lines of real logs, as text, as gzip (mutated compressed
    bytes) and as gzip of the mutated text; plus ROBOTLASER1 / RLASER lines made from the
    first real FLASER line."""
    seeds = []
    for name in CARMEN_SEEDS:
        text = _head(_shared(f"carmen/{name}-corrected.log.gz"), CARMEN_LINES)
        seeds += [
            Seed(f"{name}.log", text),
            Seed(f"{name}.log.gz", _gzip(text)),
            Seed(f"{name}.log -> gz", text, _gzip),
        ]
    flaser = next(line for line in seeds[0].data.splitlines() if line.startswith(b"FLASER"))
    seeds.append(Seed("robotlaser.log", _ROBOTLASER + flaser.replace(b"FLASER", b"RLASER", 1)
                      + b"\n" + flaser + b"\n"))
    return tuple(seeds)


@cache
def world_seeds() -> tuple[Seed, ...]:
    from fingerprint_slam.sim.world import BUILTIN_WORLDS

    folder = REPO / "fingerprint_slam" / "sim" / "worlds"
    return tuple(Seed(f"{n}.json", (folder / f"{n}.json").read_bytes()) for n in BUILTIN_WORLDS)


def _maps():
    from tests.fingerprint_slam.slam.factories import chain_map

    first = chain_map(np.random.default_rng(4), n=4, members=2).with_meta(theta=0.8)
    second = chain_map(np.random.default_rng(7), n=6, members=1, loop=True)
    return first, second


@cache
def map_seeds() -> tuple[Seed, ...]:
    """Saved maps (written by save_map, read back as bytes)."""
    from fingerprint_slam.io.mapfile import map_to_dict

    seeds = []
    for k, topomap in enumerate(_maps()):
        text = json.dumps(map_to_dict(topomap), indent=1, allow_nan=False) + "\n"
        seeds.append(Seed(f"map-{k}.json", text.encode()))
    return tuple(seeds)


@cache
def fingerprint_seeds() -> tuple[Seed, ...]:
    """Fingerprint strings as three lines: symbols, uncertainties, sensors (see
    :func:`decode_fingerprint_args`); from the saved maps and the thesis's example."""
    seeds = [Seed("thesis", b"cIfvnvcvfnvvncvnncvBnvBccE\n")]
    for topomap in _maps():
        for node in topomap.nodes[:3]:
            fp = node.mean
            text = "\n".join([
                fp.symbols,
                " ".join(repr(float(u)) for u in fp.uncertainties),
                " ".join(fp.sensors),
            ])
            seeds.append(Seed(f"node-{node.id}", text.encode() + b"\n"))
    return tuple(seeds)


def _token(token: str) -> Any:
    """A token of a fingerprint line as a Python value: int, float, None, or the str."""
    if token == "None":
        return None
    if re.fullmatch(r"-?[0-9]+", token) and len(token) <= 4000:
        return int(token)
    try:
        return float(token)
    except ValueError:
        return token


def decode_fingerprint_args(data: bytes) -> tuple[str, list | None, list | None]:
    """(text, uncertainties, sensors) for Fingerprint.from_string from a mutated seed:
    line 1 the string (undecodable bytes become lone surrogates), line 2 the uncertainties
    as tokens (ints, floats -- so 10**400 is an int --, None or strings), line 3 the sensors;
    a missing or empty line gives None."""
    lines = data.decode("utf-8", "surrogateescape").split("\n")
    text = lines[0] if lines else ""
    unc = lines[1].split() if len(lines) > 1 and lines[1].strip() else None
    sensors = lines[2].split() if len(lines) > 2 and lines[2].strip() else None
    return text, None if unc is None else [_token(t) for t in unc], sensors


# --------------------------------------------------------------------------- checks


def _check(condition: bool, message: str) -> None:
    if not condition:
        raise Invalid(message)


def _finite(array, what: str) -> None:
    _check(bool(np.all(np.isfinite(np.asarray(array, dtype=float)))), f"{what} is not finite")


def check_pomdp(pomdp) -> None:
    from bayesprog import pomdp_format as pf

    S, A, O = pomdp.num_states, pomdp.num_actions, pomdp.num_observations
    _check(1 <= S <= pf.MAX_STATES and 1 <= A <= pf.MAX_ACTIONS and 1 <= O <= pf.MAX_OBSERVATIONS,
           f"sizes {S}, {A}, {O} out of bounds")
    _check(pomdp.T.shape == (A, S, S) and pomdp.O.shape == (A, S, O), "shapes of T, O")
    _check(pomdp.start.shape == (S,), "shape of start")
    _check(len(set(pomdp.states)) == S, "state names repeat")
    for name in ("T", "O", "R", "start"):
        array = getattr(pomdp, name)
        _finite(array, name)
        _check(array.size <= pf.MAX_ARRAY_ENTRIES, f"{name} has {array.size} entries")
    for name in ("T", "O", "start"):
        array = getattr(pomdp, name)
        _check(bool(np.all(array >= 0)), f"{name} has a negative probability")
        sums = array.sum(axis=-1)
        _check(bool(np.all(np.abs(sums - 1) <= 1e-5 + 1e-9)), f"rows of {name} do not sum to 1")
    _check(len(pomdp.R.shape) == 4 and all(
        n in (1, full) for n, full in zip(pomdp.R.shape, (A, S, S, O), strict=True)
    ), f"R shape {pomdp.R.shape}")
    _check(0.0 <= pomdp.discount <= 1.0, "discount")
    _check(pomdp.values in ("reward", "cost"), "values")


def check_carmen(records) -> None:
    from fingerprint_slam.io.carmen import MAX_BEAMS, MAX_LASER_RANGE, CarmenOdometry
    from fingerprint_slam.sensors import LaserScan

    for line, kind, record in records:
        if kind == "ODOM":
            _check(isinstance(record, CarmenOdometry), f"line {line}: ODOM record")
            _finite([getattr(record, f) for f in ("x", "y", "theta", "tv", "rv", "accel",
                                                  "timestamp")], f"line {line}: ODOM")
            continue
        _check(isinstance(record, LaserScan), f"line {line}: laser record")
        n = len(record)
        _check(2 <= n <= MAX_BEAMS, f"line {line}: {n} beams")
        _finite(record.angles, f"line {line}: angles")
        _check(bool(np.all(np.diff(record.angles) > 0)), f"line {line}: angles not increasing")
        _check(float(record.angles[-1] - record.angles[0]) <= 2 * math.pi + 1e-6,
               f"line {line}: the scan turns more than once")
        _finite(record.ranges, f"line {line}: ranges")
        _check(0 < record.max_range <= MAX_LASER_RANGE, f"line {line}: max_range")
        _finite(record.pose, f"line {line}: pose")
        _finite([record.timestamp], f"line {line}: timestamp")


def check_world(world) -> None:
    from fingerprint_slam.sim import world_file as w
    from fingerprint_slam.sim.world import MAX_COORDINATE, MAX_ELEMENTS

    _check(len(world.walls) <= MAX_ELEMENTS, "too many walls")
    raw = w.world_to_dict(world)
    numbers: list[float] = []

    def walk(value):
        if isinstance(value, dict):
            for v in value.values():
                walk(v)
        elif isinstance(value, list | tuple):
            for v in value:
                walk(v)
        elif isinstance(value, int | float) and not isinstance(value, bool):
            numbers.append(float(value))

    walk(raw)
    _finite(numbers, "a world number")
    _check(all(abs(x) <= MAX_COORDINATE for x in numbers), "a number beyond MAX_COORDINATE")
    _check(w.parse_world(json.loads(w.world_json(world))) == world, "world round trip")


def check_map(topomap) -> None:
    from fingerprint_slam.io import mapfile

    _check(len(topomap.nodes) <= mapfile.MAX_NODES, "too many nodes")
    raw = mapfile.map_to_dict(topomap)
    text = json.dumps(raw, allow_nan=False)
    _check(mapfile.map_to_dict(mapfile.map_from_dict(json.loads(text))) == raw, "map round trip")
    for node in topomap.nodes:
        for fp in (node.mean, *node.members):
            check_fingerprint(fp)
        _check(all(0 <= c <= node.views for c in node.counts), "counts")
        _finite(node.pose, "pose")


def check_fingerprint(fp, text: str | None = None) -> None:
    from fingerprint_slam.fingerprint import MAX_FEATURES, SENSORS, SYMBOLS

    _check(1 <= len(fp) <= MAX_FEATURES, f"{len(fp)} features")
    if text is not None:
        _check(fp.symbols == text, "symbols differ from the string")
    _check(all(s in SYMBOLS for s in fp.symbols), "unknown symbol")
    _finite(fp.angles, "angles")
    _check(bool(np.all((fp.angles >= -math.pi) & (fp.angles < math.pi))), "angles not wrapped")
    u = fp.uncertainties
    _check(bool(np.all((u >= 0) & (u <= 1))), "uncertainty outside [0, 1]")
    _check(all(s in SENSORS for s in fp.sensors), "unknown sensor")


def check_bif(program) -> None:
    """Every table of the program is finite and sums to one over its left variable."""
    for i, term in enumerate(program.terms):
        theta = program.params[i].get("theta") if program.params[i] else None
        if not theta or "log_probs" not in theta:
            continue
        probs = np.exp(np.asarray(theta["log_probs"], dtype=float))
        _finite(probs, f"term {term.label}")
        _check(bool(np.all(np.abs(probs.sum(axis=0) - 1) <= 1e-6)),
               f"term {term.label} does not sum to 1")


# --------------------------------------------------------------------------- targets


def _read_pomdp(path: Path):
    from bayesprog.pomdp_format import read_pomdp

    return read_pomdp(path)


def _read_carmen(path: Path):
    from fingerprint_slam.io.carmen import carmen_records

    return list(carmen_records(path))


def _read_world(path: Path):
    from fingerprint_slam.sim.world_file import load_world

    return load_world(path)


def _read_map(path: Path):
    from fingerprint_slam.io.mapfile import load_map

    return load_map(path)


def _read_bif(path: Path):
    from bayesprog.interop import read_bif

    return read_bif(path)


def _read_fingerprint(path: Path):
    from fingerprint_slam.fingerprint import Fingerprint

    text, uncertainties, sensors = decode_fingerprint_args(path.read_bytes())
    return text, Fingerprint.from_string(text, uncertainties=uncertainties, sensors=sensors)


def _check_fingerprint_result(result) -> None:
    text, fp = result
    check_fingerprint(fp, text)


def _error_type(path: str) -> Callable[[], type]:
    def resolve() -> type:
        module, _, name = path.rpartition(".")
        return getattr(importlib.import_module(module), name)

    return resolve


@dataclass(frozen=True)
class Target:
    """A parser under test: ``read(path)`` parses a file, ``check(result)`` raises Invalid
    when an accepted input broke the contract; ``error()`` is the class its refusals have;
    ``names_file``: its errors name the file."""

    name: str
    seeds: Callable[[], tuple[Seed, ...]]
    read: Callable[[Path], Any]
    check: Callable[[Any], None]
    suffix: str
    error: Callable[[], type]
    names_file: bool = True


TARGETS: dict[str, Target] = {
    t.name: t
    for t in (
        Target("read_pomdp", pomdp_seeds, _read_pomdp, check_pomdp, ".pomdp",
               _error_type("bayesprog.pomdp_format.PomdpFormatError")),
        Target("carmen", carmen_seeds, _read_carmen, check_carmen, ".log",
               _error_type("fingerprint_slam.io.carmen.CarmenFormatError")),
        Target("world", world_seeds, _read_world, check_world, ".json",
               _error_type("fingerprint_slam.sim.world.WorldFormatError")),
        Target("map", map_seeds, _read_map, check_map, ".json",
               _error_type("fingerprint_slam.io.mapfile.MapFileError")),
        Target("Fingerprint.from_string", fingerprint_seeds, _read_fingerprint,
               _check_fingerprint_result, ".txt", _error_type("bayesprog.errors.DomainError"),
               names_file=False),
        Target("read_bif", bif_seeds, _read_bif, check_bif, ".bif",
               _error_type("bayesprog.errors.BayesProgError"), names_file=False),
    )
}


def input_for(target: Target, index: int) -> tuple[Seed, list[Op], bytes]:
    """The ``index``-th random input of ``target`` (the same on every run)."""
    rng = random.Random(f"{target.name}:{index}")
    seed = rng.choice(target.seeds())
    ops = random_ops(rng)
    return seed, ops, seed.make(ops)
