"""The text layer of the BIF reader: bytes to text (size bound, gzip, UTF-8), comments
removed with every newline kept, positions to line numbers, and the numbers of a table
checked (plain ASCII decimals, finite, non-negative), every error naming the file and line.
"""

from __future__ import annotations

import gzip
import io
import math
import re
from collections.abc import Sequence

import numpy as np

from bayesprog.errors import DataError

__all__ = [
    "MAX_FILE_BYTES",
    "BifFormatError",
    "BifSource",
    "decode_bif",
    "describe_found",
    "probabilities",
    "skip_blanks",
    "split_states",
    "strip_comments",
]

#: the most bytes a BIF file may have, compressed or not
MAX_FILE_BYTES = 512 * 2**20

_COMMENT = re.compile(r'("[^"\\]*(?:\\.[^"\\]*)*")|(/\*.*?\*/|//[^\n]*)', re.DOTALL)
_NOT_DECIMAL = re.compile(r"[^0-9eE+\-. ]")
_NUMBER = re.compile(r"[+-]?(?:\d+\.?\d*|\.\d+)(?:[eE][+-]?\d+)?", re.ASCII)


class BifFormatError(DataError):
    """A malformed BIF file; the message starts with ``file:line:``."""


class BifSource:
    """The text being parsed, its name, and line numbers of positions (computed on demand)."""

    def __init__(self, text: str, name: str) -> None:
        self.text = text
        self.name = name

    def line(self, pos: int) -> int:
        return self.text.count("\n", 0, max(0, pos)) + 1

    def error(self, pos: int, message: str) -> BifFormatError:
        return BifFormatError(f"{self.name}:{self.line(pos)}: {message}")


def decode_bif(data: bytes, name: str) -> str:
    if len(data) > MAX_FILE_BYTES:
        raise BifFormatError(
            f"{name}:1: the file has {len(data):,} bytes, more than the {MAX_FILE_BYTES:,} "
            "a BIF file may have (MAX_FILE_BYTES)"
        )
    if data[:2] == b"\x1f\x8b":
        try:
            with gzip.GzipFile(fileobj=io.BytesIO(data)) as f:
                data = f.read(MAX_FILE_BYTES + 1)
        except (OSError, EOFError) as exc:
            raise BifFormatError(f"{name}:1: not a readable gzip file ({exc})") from None
        if len(data) > MAX_FILE_BYTES:
            raise BifFormatError(
                f"{name}:1: the file decompresses to more than {MAX_FILE_BYTES:,} bytes, the "
                "most a BIF file may have (MAX_FILE_BYTES)"
            )
    try:
        text = data.decode("utf-8")
    except UnicodeDecodeError as exc:
        line = data.count(b"\n", 0, exc.start) + 1
        column = exc.start - (data.rfind(b"\n", 0, exc.start) + 1) + 1
        raise BifFormatError(
            f"{name}:{line}: byte 0x{data[exc.start]:02x} at column {column} is not UTF-8 text"
        ) from None
    if text.startswith("\ufeff"):
        text = text[1:]
    return text


def strip_comments(text: str) -> str:
    """Comments and double quotes replaced by blanks, keeping every newline (so that
    positions keep their line numbers), as pgmpy's reader removes them."""
    if "/*" in text or "//" in text:
        def blank(m: re.Match) -> str:
            if m.group(1):
                return m.group(1)
            return re.sub(r"[^\n]", " ", m.group(2))

        text = _COMMENT.sub(blank, text)
    if '"' in text:
        text = text.replace('"', " ")
    return text


def split_states(raw: str) -> list[str]:
    if "," in raw:
        return [s.strip() for s in raw.split(",")]
    return raw.split()


def skip_blanks(text: str, pos: int) -> int:
    """The position of the first non-blank character at or after ``pos``."""
    while pos < len(text) and text[pos].isspace():
        pos += 1
    return pos


def describe_found(text: str, pos: int) -> str:
    snippet = text[pos:pos + 30].strip().split("\n")[0]
    return repr(snippet) if snippet else "the end of the file"


def probabilities(src: BifSource, tokens: list[str], where: Sequence[tuple[int, str]],
             per: int) -> np.ndarray:
    """The tokens as floats, checked: plain decimals, finite, >= 0.  ``where[i // per]`` is
    the (position, description) of the statement that holds token i, for error messages."""
    try:
        values = np.array(tokens, dtype=float)
        ok = True
    except ValueError:
        ok = False
    if ok and values.size and np.isfinite(values).all() and values.min() >= 0:
        # numpy also reads forms such as '1_0' or 'infinity': only plain decimals count.
        if _NOT_DECIMAL.search(" ".join(tokens)) is None:
            return values
    for i, t in enumerate(tokens):
        pos, what = where[i // per]
        try:
            v = float(t)
        except ValueError:
            v = None
        if v is not None and not math.isfinite(v):
            raise src.error(pos, f"{what}: the probability {t} is not finite")
        if v is None or not _NUMBER.fullmatch(t):
            raise src.error(pos, f"{what}: {t!r} is not a number")
        if v < 0:
            raise src.error(pos, f"{what}: the probability {t} is negative")
    raise AssertionError("unreachable")  # pragma: no cover
