"""Identification: learning the free parameters of a description from a data set δ.

A data set is a mapping from variable names to columns of equal length (one entry per
observation; for a SetOf term, one set of elements per row), or a pandas DataFrame whose
columns are named after the variables.  Every learnable term turns
its columns into sufficient statistics (counts for tables, count/mean/squared deviations
for Gaussians, the angles for mixtures), vectorised over the values of its Discrete
right-hand variables; incremental learning merges the kept statistics with those of the
new data, so ``update(a).update(b)`` equals ``identify(a ∪ b)``.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import TYPE_CHECKING, Any

import numpy as np

from bayesprog.errors import DataError, DomainError
from bayesprog.variables import Discrete, Observation

if TYPE_CHECKING:
    from bayesprog.description import Program

__all__ = ["data_columns", "encode_data", "learn"]


def data_columns(data: Any) -> Mapping[str, Any]:
    """A data set as a mapping name → column: a mapping as it is, a pandas DataFrame as its
    columns (numpy arrays; a categorical column as its categories' labels)."""
    if isinstance(data, Mapping):
        return data
    if type(data).__name__ == "DataFrame" and hasattr(data, "columns"):
        return {str(c): _frame_column(data[c]) for c in data.columns}
    raise DataError(
        f"identification data must be a mapping name → column or a pandas DataFrame, got "
        f"{type(data).__name__}"
    )


def _frame_column(series: Any) -> Any:
    if getattr(series.dtype, "name", "") == "category":
        return _Categorical(series)
    return series.to_numpy()


class _Categorical:
    """A pandas categorical column: its labels, and its codes for a Discrete variable whose
    values are the categories in the same order (encoded without a lookup per row)."""

    def __init__(self, series: Any) -> None:
        self.series = series

    def __len__(self) -> int:
        return len(self.series)

    def __iter__(self):
        return iter(self.series.to_numpy())

    def codes_for(self, variable: Discrete) -> np.ndarray | None:
        """The value indices of the rows, or None when a row is missing or holds a label
        that is not a value of ``variable`` (the per-row path then names it)."""
        lookup = {v: i for i, v in enumerate(variable.values)}
        index = np.array([lookup.get(c, -1) for c in self.series.cat.categories.tolist()],
                         dtype=np.int32)
        codes = np.asarray(self.series.cat.codes)
        if codes.size and codes.min() < 0:
            return None
        out = index[codes] if index.size else np.zeros(len(codes), np.int32)
        return None if out.size and out.min() < 0 else out


def encode_data(program: Program, data: Any) -> dict[str, Any]:
    """The data columns encoded (Discrete values → indices, sets → arrays), checked: every
    name a variable of the program, all columns of one length, no NaN or inf.  ``data`` is a
    mapping name → column or a pandas DataFrame (columns by name)."""
    data = data_columns(data)
    lengths: dict[str, int] = {}
    encoded: dict[str, Any] = {}
    for name, column in data.items():
        if name not in program._by_name:
            shown = ", ".join(list(program._by_name)[:20])
            raise DataError(
                f"data column {name!r} is not a variable of the program (variables: {shown})"
            )
        variable = program._by_name[name]
        if isinstance(variable, Observation):
            continue
        try:
            lengths[name] = len(column)
        except TypeError:
            raise DataError(f"data column {name!r} is not a sequence") from None
        term = program.defining_term(name)
        info = program.term_info(term)
        if isinstance(column, _Categorical):
            codes = column.codes_for(variable) if isinstance(variable, Discrete) else None
            if codes is not None and not (
                    len(info.left) == 1 and program.terms[term].form.known_only):
                encoded[name] = codes
                continue
            column = column.series.to_numpy()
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


def learn(program: Program, data: Any, *, incremental: bool) -> tuple[dict, ...]:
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

