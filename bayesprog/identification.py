"""Identification: learning the free parameters of a description from a data set δ.

A data set is a mapping from variable names to columns of equal length (one entry per
observation; for a SetOf term, one set of elements per row).  Every learnable term turns
its columns into sufficient statistics (counts for tables, count/mean/squared deviations
for Gaussians, the angles for mixtures), vectorised over the values of its Discrete
right-hand variables; incremental learning merges the kept statistics with those of the
new data, so ``update(a).update(b)`` equals ``identify(a ∪ b)``.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import TYPE_CHECKING, Any

from bayesprog.errors import DataError, DomainError
from bayesprog.variables import Observation

if TYPE_CHECKING:
    from bayesprog.description import Program

__all__ = ["encode_data", "learn"]


def encode_data(program: Program, data: Mapping[str, Any]) -> dict[str, Any]:
    """The data columns encoded (Discrete values → indices, sets → arrays), checked: every
    name a variable of the program, all columns of one length, no NaN or inf."""
    if not isinstance(data, Mapping):
        raise DataError(f"identification data must be a mapping name → column, got {type(data)}")
    lengths: dict[str, int] = {}
    encoded: dict[str, Any] = {}
    for name, column in data.items():
        if name not in program._by_name:
            raise DataError(f"data column {name!r} is not a variable of the program")
        variable = program._by_name[name]
        if isinstance(variable, Observation):
            continue
        try:
            lengths[name] = len(column)
        except TypeError:
            raise DataError(f"data column {name!r} is not a sequence") from None
        term = program.defining_term(name)
        info = program.term_info(term)
        try:
            if len(info.left) == 1:
                encoded[name] = program.terms[term].form.encode_data(info, column)
            else:
                encoded[name] = variable.encode_many(column)
        except DomainError as exc:
            raise DataError(f"data column {name!r}: {exc}") from None
    if len(set(lengths.values())) > 1:
        shown = ", ".join(f"{n}: {k}" for n, k in lengths.items())
        raise DataError(f"data columns have different lengths ({shown})")
    return encoded


def learn(program: Program, data: Mapping[str, Any], *, incremental: bool) -> tuple[dict, ...]:
    """New per-term parameters: every term whose form was not given is learned from
    ``data`` (merged with the kept statistics when ``incremental``)."""
    columns = encode_data(program, data)
    params = []
    for i, (term, old) in enumerate(zip(program.terms, program.params, strict=True)):
        info = program.term_info(i)
        # Parameters fixed by the specification: a theta that was never learned.
        if old["theta"] is not None and old["stats"] is None:
            params.append(old)
            continue
        missing = [v.name for v in info.variables if v.name not in columns]
        if missing:
            raise DataError(
                f"term {info.label} is learned from data, but the data have no column "
                f"{missing[0]!r}"
            )
        cols = {v.name: columns[v.name] for v in info.variables}
        if len(cols[info.left[0].name]) == 0 and not (incremental and old["stats"] is not None):
            raise DataError(f"term {info.label}: the data set is empty")
        stats = term.form.statistics(info, cols)
        if incremental and old["stats"] is not None:
            stats = term.form.merge(info, old["stats"], stats)
        params.append({"theta": term.form.estimate(info, stats), "stats": stats})
    return tuple(params)

