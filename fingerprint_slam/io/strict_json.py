"""Strict JSON reading for the project's file formats (world files, map files).

Python's :func:`json.loads` accepts ``NaN`` and ``Infinity``, turns ``1e400`` into ``inf``,
raises its own ``ValueError`` on an integer of more than 4,300 digits, lets a later
duplicate key silently replace an earlier one, keeps lone UTF-16 surrogates (which cannot
be written back as UTF-8) and raises ``RecursionError`` on deep nesting.  The loader here
refuses all of these with one typed error, the caller's subclass of
:class:`~bayesprog.errors.FileFormatError`, whose message names the file and, where it can
be known, the line (and column):

* text that is not UTF-8 (line, column and byte offset of the first bad byte);
* invalid JSON (line and column, with a hint when the text looks truncated);
* nesting deeper than :data:`MAX_DEPTH` arrays and objects (found by a scan before parsing,
  so the parser never recurses that deep);
* an integer with more than :data:`MAX_INTEGER_DIGITS` digits;
* a number that is not finite: ``NaN``, ``Infinity``, ``-Infinity``, or a float beyond the
  float64 range such as ``1e400``;
* a key repeated within one object;
* a lone surrogate escape (``"\\ud800"``) in a string;
* a file larger than :data:`MAX_BYTES`.
"""

from __future__ import annotations

import json
import math
import re
from pathlib import Path
from typing import Any

import numpy as np

from bayesprog.errors import FileFormatError

__all__ = [
    "MAX_BYTES",
    "MAX_DEPTH",
    "MAX_INTEGER_DIGITS",
    "finite_number",
    "load_json_file",
    "loads_json",
]

#: deepest nesting of arrays and objects accepted
MAX_DEPTH = 100
#: most digits accepted in a JSON integer (Python's own int() limit is 4,300)
MAX_INTEGER_DIGITS = 100
#: largest file accepted, bytes
MAX_BYTES = 1 << 30

# a JSON string on one line (a raw newline inside a string is invalid JSON anyway); an
# unterminated one runs to the end of its line, so that every match attempt succeeds and the
# scan stays linear (a pattern that can fail rescans the line from each quote: quadratic)
_STRING = re.compile(r'"(?:[^"\\\n]|\\.)*(?:"|\\?$)', re.M)
_SURROGATE_ESCAPE = re.compile(r"\\u[dD][89a-fA-F][0-9a-fA-F]{2}")
_VALID_PAIR = re.compile(r"\\u[dD][89abAB][0-9a-fA-F]{2}\\u[dD][c-fC-F][0-9a-fA-F]{2}")


class _Refused(FileFormatError):
    """Raised inside the json hooks; turned into the caller's error with a line number."""

    def __init__(self, problem: str, token: str | None = None) -> None:
        super().__init__(problem)
        self.problem = problem
        self.token = token


def _shown(token: str) -> str:
    return token if len(token) <= 40 else f"{token[:20]}...{token[-8:]} ({len(token)} characters)"


def _parse_int(token: str) -> int:
    digits = len(token) - token.startswith("-")
    if digits > MAX_INTEGER_DIGITS:
        raise _Refused(
            f"integer of {digits} digits, above the limit of {MAX_INTEGER_DIGITS} digits "
            "(MAX_INTEGER_DIGITS)",
            token,
        )
    return int(token)


def _parse_float(token: str) -> float:
    value = float(token)
    if not math.isfinite(value):
        raise _Refused(f"number {_shown(token)} is beyond the float range", token)
    return value


def _parse_constant(token: str) -> float:
    raise _Refused(f"{token} is not a finite number (JSON has no NaN or Infinity)", token)


def _pairs(pairs: list[tuple[str, Any]]) -> dict[str, Any]:
    out = dict(pairs)
    if len(out) != len(pairs):
        seen: set[str] = set()
        for key, _ in pairs:
            if key in seen:
                raise _Refused(f"duplicate key {key!r:.60} in one object")
            seen.add(key)
    return out


def _line_of(text: str, pos: int) -> int:
    return text.count("\n", 0, pos) + 1


def _blank_strings(text: str) -> str:
    """``text`` with every string literal replaced by ``""`` (line breaks are kept)."""
    return _STRING.sub('""', text)


def _depth_problem(text: str) -> tuple[int, str] | None:
    """(line, problem) of the first place nesting exceeds MAX_DEPTH, or None."""
    if text.count("[") + text.count("{") <= MAX_DEPTH:
        return None
    blank = _blank_strings(text)
    codes = np.frombuffer(blank.encode("ascii", "replace"), dtype=np.uint8)
    step = (np.isin(codes, (ord("["), ord("{")))).astype(np.int32) - np.isin(
        codes, (ord("]"), ord("}"))
    ).astype(np.int32)
    depth = np.cumsum(step)
    deep = np.flatnonzero(depth > MAX_DEPTH)
    if deep.size == 0:
        return None
    return (
        _line_of(blank, int(deep[0])),
        f"arrays and objects nested deeper than {MAX_DEPTH} levels (MAX_DEPTH)",
    )


def _surrogate_problem(text: str) -> tuple[int, str] | None:
    """(line, problem) of the first lone surrogate escape, or None."""
    if _SURROGATE_ESCAPE.search(text) is None:
        return None
    pairs = {m.start() for m in _VALID_PAIR.finditer(text)}
    paired = pairs | {p + 6 for p in pairs}
    for match in _SURROGATE_ESCAPE.finditer(text):
        if match.start() not in paired and not _escaped(text, match.start()):
            return (
                _line_of(text, match.start()),
                f"lone surrogate {match.group()} in a string (not valid Unicode)",
            )
    return None


def _escaped(text: str, pos: int) -> bool:
    """Whether the backslash at ``pos`` is itself escaped (preceded by an odd run of them)."""
    run = 0
    while pos - run - 1 >= 0 and text[pos - run - 1] == "\\":
        run += 1
    return run % 2 == 1


def _token_line(text: str, token: str | None) -> int | None:
    """The line of the first occurrence of ``token`` outside string literals (a plain
    search: the token may be a million digits long, too long to compile as a pattern)."""
    if token is None:
        return None
    blank = _blank_strings(text)
    pos = blank.find(token)
    while pos >= 0:
        before = blank[pos - 1] if pos > 0 else " "
        after = blank[pos + len(token)] if pos + len(token) < len(blank) else " "
        if not (before.isalnum() or before in "._+-") and not (after.isalnum() or after == "."):
            return _line_of(blank, pos)
        pos = blank.find(token, pos + 1)
    return None


def loads_json(
    data: bytes | str,
    *,
    origin: str = "<string>",
    error: type[FileFormatError] = FileFormatError,
) -> Any:
    """Decode a JSON document strictly (see the module doc for what is refused).

    Args:
        data: the document, as UTF-8 bytes or as text.
        origin: the name used in error messages (a file path, "built-in world 'office'").
        error: the subclass of FileFormatError to raise (WorldFormatError, MapFileError).

    Returns:
        The decoded value: dicts, lists, str, int, finite float, bool and None.
    """

    def fail(problem: str, line: int | None = None, column: int | None = None, detail=""):
        at = "" if line is None else f" at line {line}" + (
            "" if column is None else f", column {column}"
        )
        return error(f"{origin}: {problem}{at}{detail}", source=origin, line=line)

    if isinstance(data, bytes | bytearray):
        if len(data) > MAX_BYTES:
            raise fail(f"{len(data):,} bytes, above the limit of {MAX_BYTES:,} (MAX_BYTES)")
        try:
            text = bytes(data).decode("utf-8")
        except UnicodeDecodeError as err:
            line = data.count(b"\n", 0, err.start) + 1
            column = err.start - (data.rfind(b"\n", 0, err.start) + 1) + 1
            raise fail(
                "not UTF-8 text", line, column, f" ({err.reason}, byte {err.start})"
            ) from None
    elif isinstance(data, str):
        text = data
    else:
        raise fail(f"expected bytes or str, got {type(data).__name__}")
    for found in (_depth_problem(text), _surrogate_problem(text)):
        if found is not None:
            raise fail(found[1], found[0])
    try:
        return json.loads(
            text,
            parse_int=_parse_int,
            parse_float=_parse_float,
            parse_constant=_parse_constant,
            object_pairs_hook=_pairs,
        )
    except _Refused as refused:
        raise fail(refused.problem, _token_line(text, refused.token)) from None
    except json.JSONDecodeError as err:
        hint = " (the file looks truncated)" if err.pos >= len(text.rstrip()) else ""
        raise fail("invalid JSON", err.lineno, err.colno, f": {err.msg}{hint}") from None
    except RecursionError:  # pragma: no cover - the depth scan comes first
        raise fail(f"arrays and objects nested too deep (limit {MAX_DEPTH})") from None


def finite_number(value: Any) -> float | None:
    """A decoded JSON value as a finite float, or None when it is not a number (a bool, a
    string, null, an array or object) or is an integer beyond the float range."""
    if isinstance(value, bool) or not isinstance(value, int | float):
        return None
    try:
        number = float(value)
    except OverflowError:
        return None
    return number if math.isfinite(number) else None


def load_json_file(
    path: str | Path,
    *,
    origin: str | None = None,
    error: type[FileFormatError] = FileFormatError,
) -> Any:
    """Read and strictly decode the JSON file ``path`` (see :func:`loads_json`).

    Args:
        path: the file.
        origin: the name used in error messages; the path by default.
        error: the subclass of FileFormatError to raise.

    Returns:
        The decoded value.  A missing file raises FileNotFoundError; a file larger than
        MAX_BYTES is refused before it is read.
    """
    path = Path(path)
    origin = str(path) if origin is None else origin
    size = path.stat().st_size
    if size > MAX_BYTES:
        raise error(
            f"{origin}: {size:,} bytes, above the limit of {MAX_BYTES:,} (MAX_BYTES)",
            source=origin,
        )
    return loads_json(path.read_bytes(), origin=origin, error=error)
