"""The tokens of a ``.pomdp`` file, each with its line, and the reading of numbers from them
(:mod:`bayesprog.pomdp_format` parses the grammar over this stream)."""

from __future__ import annotations

import math
import re

import numpy as np

from bayesprog.errors import FileFormatError

__all__ = ["PREAMBLE", "SPECS", "PomdpFormatError", "PomdpTokens", "is_number"]

PREAMBLE = ("discount", "values", "states", "actions", "observations")
SPECS = ("T", "O", "R")
_TOKEN = re.compile(r":|[^\s:]+")
# float() also reads forms such as '1_0', 'infinity' or non-ASCII digits: only these count.
_NUMBER = re.compile(r"[+-]?(?:\d+\.?\d*|\.\d+)(?:[eE][+-]?\d+)?|[+-]?(?:inf|nan)",
                     re.ASCII | re.IGNORECASE)


def is_number(token: str) -> bool:
    """Whether ``token`` is a number as the format writes one (ASCII decimal, inf, nan)."""
    return _NUMBER.fullmatch(token) is not None


class PomdpFormatError(FileFormatError):
    """A ``.pomdp`` file that does not follow the format, or is larger than the stated
    bounds; the message names the file and the line (also kept as ``source`` and ``line``)."""


class PomdpTokens:
    """A flat token list that remembers each token's line, with a read position."""

    def __init__(self, text: str, source: str, tolerance: float) -> None:
        self.source = source
        self.tolerance = tolerance
        tokens: list[str] = []
        lines: list[int] = []
        for number, line in enumerate(text.splitlines(), start=1):
            found = _TOKEN.findall(line.split("#", 1)[0])
            tokens.extend(found)
            lines.extend([number] * len(found))
        self.tokens = tokens
        self.lines = lines
        self.pos = 0
        self.entry_pos = 0
        self.last_line = len(text.splitlines())

    def error(self, message: str, pos: int | None = None) -> PomdpFormatError:
        pos = self.pos if pos is None else pos
        if pos < len(self.tokens):
            line = self.lines[pos]
            where = f"line {line}"
        else:
            line = self.last_line
            where = f"line {line} (end of file)"
        return PomdpFormatError(f"{self.source}, {where}: {message}", source=self.source,
                                line=line)

    def peek(self, offset: int = 0) -> str | None:
        i = self.pos + offset
        return self.tokens[i] if i < len(self.tokens) else None

    def next(self, expected: str) -> str:
        token = self.peek()
        if token is None:
            raise self.error(f"expected {expected}, found the end of the file")
        self.pos += 1
        return token

    def expect_colon(self, after: str) -> None:
        token = self.peek()
        if token != ":":
            found = "the end of the file" if token is None else repr(token)
            raise self.error(f"expected ':' after {after!r}, found {found}")
        self.pos += 1

    def at_section(self, offset: int = 0) -> bool:
        """Whether the token at ``pos + offset`` starts a new section (``T:``, ``start:``...)."""
        token = self.peek(offset)
        if token == "start":
            return self.peek(offset + 1) in (":", "include", "exclude")
        return (token in SPECS or token in PREAMBLE) and self.peek(offset + 1) == ":"

    def words_until_section(self) -> list[tuple[str, int]]:
        """The tokens up to the next section keyword, with their positions."""
        words = []
        while self.pos < len(self.tokens) and not self.at_section():
            words.append((self.tokens[self.pos], self.pos))
            self.pos += 1
        return words

    def numbers(self, count: int, what: str, probability: bool) -> np.ndarray:
        """Exactly ``count`` numbers, then a section keyword or the end of the file.

        A wrong count is reported at the line where the entry starts.
        """
        values = np.empty(count)
        for i in range(count):
            token = self.peek()
            if token is None or self.at_section():
                found = ("the end of the file" if token is None
                         else f"{token!r} on line {self.lines[self.pos]}")
                raise self.error(f"wrong number of entries in {what}: expected {count}, "
                                 f"found {i} before {found}", pos=self.entry_pos)
            values[i] = self.number(token, what, probability)
            self.pos += 1
        if self.peek() is not None and not self.at_section():
            extra = len(self.words_until_section())
            raise self.error(f"wrong number of entries in {what}: expected {count}, found "
                             f"{count + extra}", pos=self.entry_pos)
        return values

    def number(self, token: str, what: str, probability: bool) -> float:
        if not _NUMBER.fullmatch(token):
            raise self.error(f"expected a number in {what}, found {token!r}")
        value = float(token)
        if not math.isfinite(value):
            raise self.error(f"expected a finite number in {what}, found {token!r}")
        if probability and not 0.0 <= value <= 1.0:
            raise self.error(f"expected a probability in [0, 1] in {what}, found {token!r}")
        return value
