"""Typed exceptions of the engine.

Every message names the variable, term, field or file line at fault, so a user can find
the culprit without a debugger.  All derive from :class:`BayesProgError`, itself a
``ValueError`` so that generic callers that catch bad input keep working.  This is the one
hierarchy of the whole project: the file readers of ``fingerprint_slam`` (CARMEN logs,
world and map files) raise subclasses of :class:`FileFormatError`, as the ``.pomdp``
reader does, so ``except BayesProgError`` catches every refused input.

Hierarchy::

    ValueError
    └── BayesProgError
        ├── SpecError, FormError, QuestionError, DomainError, ZeroEvidenceError
        └── DataError
            └── FileFormatError   (PomdpFormatError, CarmenFormatError,
                                   WorldFormatError, MapFileError)
"""

from __future__ import annotations

import math

__all__ = [
    "BayesProgError",
    "DataError",
    "DomainError",
    "FileFormatError",
    "FormError",
    "QuestionError",
    "SpecError",
    "ZeroEvidenceError",
    "finite_real",
    "short_repr",
]


class BayesProgError(ValueError):
    """Base class of every error the engine raises on bad input."""


class SpecError(BayesProgError):
    """A malformed specification: duplicate left variable, undefined or cyclic right side."""


class FormError(BayesProgError):
    """A parametric form that does not fit the variables of its term."""


class QuestionError(BayesProgError):
    """A malformed question: unknown name, a name both Searched and Known, missing Known value."""


class DomainError(BayesProgError):
    """A Known value outside its variable's domain, or of the wrong shape."""


class DataError(BayesProgError):
    """Data that cannot be used: identification data with NaN/inf, a missing column, no data
    for a case; a map or a record whose values are out of range."""


class FileFormatError(DataError):
    """A file (or the text of one) that does not follow its format.

    The message names the file and, where the reader knows them, the line and the field at
    fault.  The same facts are kept as attributes for programs: ``source`` (the file name,
    or a description such as ``"<string>"``), ``line`` (1-based, None when unknown) and
    ``field`` (e.g. ``"nodes[3].mean.angles"``, None when not applicable).
    """

    def __init__(
        self,
        message: str,
        *,
        source: str | None = None,
        line: int | None = None,
        field: str | None = None,
    ) -> None:
        super().__init__(message)
        self.source = source
        self.line = line
        self.field = field


class ZeroEvidenceError(BayesProgError):
    """The Known values have probability zero under the description.

    ``terms`` names the terms (or, for a filter, the step and observation) that gave zero.
    """

    def __init__(self, message: str, terms: tuple[str, ...] = ()) -> None:
        super().__init__(message)
        self.terms = tuple(terms)


def short_repr(value: object, limit: int = 60) -> str:
    """A repr of ``value`` for an error message, cut to about ``limit`` characters.

    Never fails: an integer too long for ``repr`` (Python refuses more than 4,300 digits)
    is shown by its size, and an object whose ``repr`` raises by its type.
    """
    if isinstance(value, int) and not isinstance(value, bool) and value.bit_length() > 256:
        digits = int(value.bit_length() * 0.30102999566398120) + 1
        return f"{'-' if value < 0 else ''}<integer of about {digits} digits>"
    try:
        text = repr(value)
    except Exception:  # any failure of a user object's repr
        return f"<{type(value).__name__}>"
    if len(text) > limit:
        text = f"{text[: limit - 12]}...{text[-8:]}"
    return text


def finite_real(value: object, name: str) -> float:
    """``value`` as a float; a :class:`DomainError` naming ``name`` when it is not a finite
    number (NaN, inf, an integer beyond the float range, a bool, a string, None)."""
    if isinstance(value, bool | str | bytes):
        raise DomainError(f"{name} must be a finite number, got {short_repr(value)}")
    try:
        number = float(value)  # type: ignore[arg-type]
    except (TypeError, ValueError, OverflowError):
        raise DomainError(f"{name} must be a finite number, got {short_repr(value)}") from None
    if not math.isfinite(number):
        raise DomainError(f"{name} {value!r} is not finite")
    return number
