"""Typed exceptions of the engine.

Every message names the variable, term, field or file line at fault, so a user can find
the culprit without a debugger.  All derive from :class:`BayesProgError`, itself a
``ValueError`` so that generic callers that catch bad input keep working.
"""

from __future__ import annotations

__all__ = [
    "BayesProgError",
    "DataError",
    "DomainError",
    "FormError",
    "QuestionError",
    "SpecError",
    "ZeroEvidenceError",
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
    """Identification data that cannot be used: NaN/inf, missing column, no data for a case."""


class ZeroEvidenceError(BayesProgError):
    """The Known values have probability zero under the description.

    ``terms`` names the terms (or, for a filter, the step and observation) that gave zero.
    """

    def __init__(self, message: str, terms: tuple[str, ...] = ()) -> None:
        super().__init__(message)
        self.terms = tuple(terms)
