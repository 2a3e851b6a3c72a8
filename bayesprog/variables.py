"""The pertinent variables of a Bayesian Program.

A variable is a frozen dataclass that carries only structure (a name, a finite set of
values, a grid as a tuple of floats): no arrays, so a variable can be hashed and closed
over by a compiled question.  Each kind knows how to *encode* a Known value into the
array that enters the compiled function, and, when it can be enumerated, the values of
its axis:

- :class:`Discrete` — mutually exclusive, exhaustive values (any hashable labels); encoded
  as the integer index of the value.
- :class:`Real` — a real number (any unit); enumerated on ``grid`` when Searched or
  Unknown with children.
- :class:`Angle` — an angle in radians, wrapped to [-π, π); enumerated on ``bins`` equal
  bins of the circle.
- :class:`Observation` — any Python value (a fingerprint, a set of features), only ever
  Known; ``encode`` turns it into a pytree of arrays.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Hashable, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from bayesprog.errors import DomainError, SpecError

__all__ = ["Angle", "Discrete", "Observation", "Real", "Variable"]

_TWO_PI = 2.0 * math.pi


@dataclass(frozen=True)
class Variable:
    """Base of every variable: a name, unique within a program."""

    name: str

    def __post_init__(self) -> None:
        if not isinstance(self.name, str) or not self.name:
            raise SpecError(f"a variable name must be a non-empty string, got {self.name!r}")

    @property
    def enumerable(self) -> bool:
        """Whether the variable has a finite axis (values or grid) to sum or search over."""
        return self.size is not None

    @property
    def size(self) -> int | None:
        """Number of values of the axis, or None when the variable cannot be enumerated."""
        return None

    @property
    def axis_values(self) -> tuple:
        """The values labelling the axis of the variable (labels or grid points)."""
        raise SpecError(f"variable {self.name} has no finite set of values")

    def axis_array(self) -> np.ndarray:
        """What a form receives for the enumerated variable: an index or the grid values."""
        raise SpecError(f"variable {self.name} has no finite set of values")

    def log_cell_widths(self) -> np.ndarray:
        """log of the measure of each axis cell (zeros for a discrete variable)."""
        return np.zeros(self.size or 0)

    def encode(self, value: Any) -> Any:
        """The Known ``value`` as an array (or pytree of arrays) for the compiled question."""
        raise NotImplementedError

    def encode_many(self, values: Any) -> Any:
        """Encode a column of Known values (leading axis = rows)."""
        return np.stack([np.asarray(self.encode(v)) for v in values])

    def describe(self) -> str:
        """One line saying what the variable is, for reprs."""
        return self.name


@dataclass(frozen=True)
class Discrete(Variable):
    """A discrete variable with a finite tuple of mutually exclusive, exhaustive values."""

    values: tuple[Hashable, ...] = ()
    _lookup: dict = field(init=False, repr=False, compare=False, hash=False)

    def __post_init__(self) -> None:
        super().__post_init__()
        if isinstance(self.values, str) or not isinstance(self.values, Sequence | np.ndarray):
            raise SpecError(f"Discrete {self.name}: values must be a sequence, got {self.values!r}")
        values = tuple(_plain(v) for v in self.values)
        if not values:
            raise SpecError(f"Discrete {self.name} needs at least one value")
        try:
            lookup = {v: i for i, v in enumerate(values)}
        except TypeError as exc:
            raise SpecError(f"Discrete {self.name}: values must be hashable ({exc})") from None
        if len(lookup) != len(values):
            dup = sorted({repr(v) for v in values if values.count(v) > 1})
            raise SpecError(f"Discrete {self.name}: repeated values {', '.join(dup)}")
        object.__setattr__(self, "values", values)
        object.__setattr__(self, "_lookup", lookup)

    @property
    def size(self) -> int:
        return len(self.values)

    @property
    def axis_values(self) -> tuple:
        return self.values

    def axis_array(self) -> np.ndarray:
        return np.arange(self.size, dtype=np.int32)

    def index(self, value: Any) -> int:
        """The position of ``value`` in ``values``; DomainError naming the variable if absent."""
        try:
            return self._lookup[_plain(value)]
        except (KeyError, TypeError):
            shown = ", ".join(repr(v) for v in self.values[:12])
            more = ", ..." if self.size > 12 else ""
            raise DomainError(
                f"{value!r} is not a value of Discrete {self.name} (values: {shown}{more})"
            ) from None

    def encode(self, value: Any) -> np.ndarray:
        return np.asarray(self.index(value), dtype=np.int32)

    def encode_many(self, values: Any) -> np.ndarray:
        if isinstance(values, np.ndarray) and values.ndim != 1:
            raise DomainError(f"the column of {self.name} must be one-dimensional")
        try:
            # One dict lookup per row (≈ 30 ns); numpy scalars hash like Python values.
            return np.fromiter(map(self._lookup.__getitem__, values), dtype=np.int32,
                               count=len(values))
        except (KeyError, TypeError):
            return np.asarray([self.index(v) for v in values], dtype=np.int32)

    def describe(self) -> str:
        shown = ", ".join(str(v) for v in self.values[:6])
        more = ", ..." if self.size > 6 else ""
        return f"{self.name} ∈ {{{shown}{more}}}"


@dataclass(frozen=True)
class Real(Variable):
    """A real-valued variable (in the unit of its data); ``grid`` enumerates it when needed.

    The grid points are cell centres; a cell's width (half-way to each neighbour) weighs the
    density there, so a sum over the grid approximates the integral.
    """

    grid: tuple[float, ...] | None = None

    def __post_init__(self) -> None:
        super().__post_init__()
        if self.grid is not None:
            object.__setattr__(self, "grid", _check_grid(self.name, self.grid))

    @property
    def size(self) -> int | None:
        return None if self.grid is None else len(self.grid)

    @property
    def axis_values(self) -> tuple:
        if self.grid is None:
            raise SpecError(f"Real {self.name} has no grid to enumerate it on")
        return self.grid

    def axis_array(self) -> np.ndarray:
        return np.asarray(self.axis_values, dtype=float)

    def log_cell_widths(self) -> np.ndarray:
        g = np.asarray(self.axis_values, dtype=float)
        if g.size == 1:
            return np.zeros(1)
        mid = 0.5 * (g[1:] + g[:-1])
        edges = np.concatenate([[g[0] - (mid[0] - g[0])], mid, [g[-1] + (g[-1] - mid[-1])]])
        return np.log(np.diff(edges))

    def encode(self, value: Any) -> np.ndarray:
        return np.asarray(_finite_scalar(self.name, value))

    def encode_many(self, values: Any) -> np.ndarray:
        return _finite_column(self.name, values)

    def describe(self) -> str:
        if self.grid is None:
            return f"{self.name} ∈ ℝ"
        return f"{self.name} ∈ ℝ on {len(self.grid)} points [{self.grid[0]:g}, {self.grid[-1]:g}]"


@dataclass(frozen=True)
class Angle(Variable):
    """An angle in radians, wrapped to [-π, π); ``bins`` equal bins of the circle enumerate it."""

    bins: int | None = None

    def __post_init__(self) -> None:
        super().__post_init__()
        if self.bins is not None and (
            isinstance(self.bins, bool) or not isinstance(self.bins, int | np.integer)
            or self.bins < 1
        ):
            raise SpecError(
                f"Angle {self.name}: bins must be a positive integer, got {self.bins!r}"
            )

    @property
    def size(self) -> int | None:
        return None if self.bins is None else int(self.bins)

    @property
    def axis_values(self) -> tuple:
        if self.bins is None:
            raise SpecError(f"Angle {self.name} has no bins to enumerate it on")
        width = _TWO_PI / self.bins
        return tuple(-math.pi + (i + 0.5) * width for i in range(self.bins))

    def axis_array(self) -> np.ndarray:
        return np.asarray(self.axis_values, dtype=float)

    def log_cell_widths(self) -> np.ndarray:
        return np.full(self.size, math.log(_TWO_PI / self.size))

    def encode(self, value: Any) -> np.ndarray:
        return np.asarray(_wrap(_finite_scalar(self.name, value)))

    def encode_many(self, values: Any) -> np.ndarray:
        return _wrap(_finite_column(self.name, values))

    def describe(self) -> str:
        bins = "" if self.bins is None else f" in {self.bins} bins"
        return f"{self.name} ∈ [-π, π){bins}"


@dataclass(frozen=True)
class Observation(Variable):
    """Any Python value, only ever Known; ``encode(value)`` gives the pytree of arrays
    that enters the compiled question (default: ``numpy.asarray(value)``)."""

    encoder: Callable[[Any], Any] | None = field(default=None, compare=False)

    def __init__(self, name: str, encode: Callable[[Any], Any] | None = None) -> None:
        object.__setattr__(self, "name", name)
        object.__setattr__(self, "encoder", encode)
        self.__post_init__()

    def encode(self, value: Any) -> Any:
        if self.encoder is None:
            if isinstance(value, str | bytes) or (
                isinstance(value, np.ndarray) and value.dtype.kind in "USO"
            ):
                raise DomainError(
                    f"Observation {self.name}: {value!r} is not numeric; give encode= to turn "
                    "it into arrays"
                )
            try:
                arr = np.asarray(value, dtype=float)
            except (TypeError, ValueError):
                raise DomainError(
                    f"Observation {self.name}: {value!r} is not numeric; give encode= to turn it "
                    "into arrays"
                ) from None
            if not np.all(np.isfinite(arr)):
                raise DomainError(f"Observation {self.name}: value contains NaN or inf")
            return arr
        try:
            return self.encoder(value)
        except DomainError:
            raise
        except Exception as exc:
            raise DomainError(
                f"Observation {self.name}: encode failed on {value!r}: {exc}"
            ) from exc

    def encode_many(self, values: Any) -> Any:
        import jax

        encoded = [self.encode(v) for v in values]
        try:
            return jax.tree.map(lambda *xs: np.stack([np.asarray(x) for x in xs]), *encoded)
        except ValueError as exc:
            raise DomainError(
                f"Observation {self.name}: encoded rows differ in structure or shape ({exc}); "
                "pad them to a common shape in encode"
            ) from None

    def describe(self) -> str:
        return f"{self.name} (observation)"


def _plain(value: Any) -> Any:
    """numpy scalars compare and hash like Python ones; keep labels as Python objects."""
    return value.item() if isinstance(value, np.generic) else value


def _check_grid(name: str, grid: Any) -> tuple[float, ...]:
    try:
        g = np.asarray(grid, dtype=float)
    except (TypeError, ValueError):
        raise SpecError(f"Real {name}: grid must be numbers, got {grid!r}") from None
    if g.ndim != 1 or g.size == 0:
        raise SpecError(f"Real {name}: grid must be a non-empty 1-D sequence")
    if not np.all(np.isfinite(g)):
        raise SpecError(f"Real {name}: grid contains NaN or inf")
    if np.any(np.diff(g) <= 0):
        raise SpecError(f"Real {name}: grid must be strictly increasing")
    return tuple(float(v) for v in g)


def _not_numeric(value: Any) -> str | None:
    """Why ``value`` is not a number (or array of numbers), or None if it is one: bools and
    strings are refused even where numpy would convert them ("1.5" → 1.5, True → 1.0)."""
    if isinstance(value, bool | np.bool_):
        return f"{value!r} is not a number (a bool)"
    if isinstance(value, str | bytes):
        return f"{value!r} is not a number (a string; convert it with float() if you mean it)"
    if isinstance(value, np.ndarray) and value.dtype.kind not in "iuf":
        return f"an array of {value.dtype} is not numeric"
    return None


def _finite_scalar(name: str, value: Any) -> float:
    why = _not_numeric(value)
    if why is not None:
        raise DomainError(f"{name}: {why}")
    if isinstance(value, list | tuple) or np.ndim(value) > 0:
        raise DomainError(
            f"{name}: expected a scalar, got shape {np.shape(value)} (a "
            f"{type(value).__name__}); use `.batch(...)` for many rows"
        )
    try:
        arr = np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        raise DomainError(f"{name}: {value!r} is not a number") from None
    if arr.shape != ():
        raise DomainError(f"{name}: expected a scalar, got shape {arr.shape}")
    if np.asarray(value).dtype.kind not in "iuf":
        raise DomainError(f"{name}: {value!r} is not a number")
    if not np.isfinite(arr):
        raise DomainError(f"{name}: value {float(arr)} is not finite")
    return float(arr)


def _finite_column(name: str, values: Any) -> np.ndarray:
    raw = values if isinstance(values, np.ndarray) else None
    if raw is None and isinstance(values, list | tuple):
        for i, v in enumerate(values):
            why = _not_numeric(v)
            if why is not None:
                raise DomainError(f"{name}: row {i}: {why}")
    try:
        arr = np.asarray(values)
        if arr.dtype.kind not in "iuf":
            raise TypeError
        arr = np.asarray(arr, dtype=float)
    except (TypeError, ValueError):
        kind = "" if raw is None else f" ({raw.dtype})"
        raise DomainError(f"{name}: the column is not numeric{kind}") from None
    if arr.ndim != 1:
        raise DomainError(f"{name}: expected a 1-D column of scalars, got shape {arr.shape}")
    # One pass: a NaN or an infinity makes the sum non-finite (so may an overflow, which
    # the exact check then clears).
    with np.errstate(over="ignore", invalid="ignore"):
        total = arr.sum()
    if not np.isfinite(total):
        bad = np.flatnonzero(~np.isfinite(arr))
        if bad.size:
            raise DomainError(f"{name}: row {int(bad[0])} is {arr[bad[0]]}, not finite")
    return arr


def _wrap(x: Any) -> Any:
    return np.mod(np.asarray(x) + math.pi, _TWO_PI) - math.pi
