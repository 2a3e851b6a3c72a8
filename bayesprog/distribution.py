"""The answer to a question: labelled probabilities over the Searched variables."""

from __future__ import annotations

import html
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from bayesprog.errors import QuestionError
from bayesprog.variables import Variable

__all__ = ["Distribution"]


@dataclass(frozen=True, eq=False)
class Distribution:
    """P(Searched | Known): ``probs[i, j, ...]`` is the probability that the Searched
    variables (``variables``, in axis order) take their ``i``-th, ``j``-th, ... values
    (``variables[k].axis_values``: the labels of a Discrete variable, the grid of a Real or
    Angle one, where ``probs`` is the probability of the grid cell).

    A batched answer has a leading axis of rows: ``probs.shape == (rows, ...)``;
    ``d[i]`` is row ``i``.  ``stderr`` (same shape) is the standard error of a sampled
    answer; ``method`` says which method answered.
    """

    variables: tuple[Variable, ...]
    probs: np.ndarray
    method: str = "exact"
    stderr: np.ndarray | None = None
    known: Mapping[str, Any] | None = None

    # -- structure --------------------------------------------------------------------------

    @property
    def batched(self) -> bool:
        return self.probs.ndim == len(self.variables) + 1

    @property
    def names(self) -> tuple[str, ...]:
        return tuple(v.name for v in self.variables)

    def __len__(self) -> int:
        if not self.batched:
            raise TypeError("len() of an unbatched Distribution")
        return self.probs.shape[0]

    def __getitem__(self, row: int) -> Distribution:
        if not self.batched:
            raise TypeError("only a batched Distribution can be indexed by row")
        se = None if self.stderr is None else self.stderr[row]
        return Distribution(self.variables, self.probs[row], self.method, se)

    def _axis(self, name: str) -> int:
        try:
            return self.names.index(name)
        except ValueError:
            raise QuestionError(
                f"{name!r} is not a variable of this distribution ({', '.join(self.names)})"
            ) from None

    # -- queries ----------------------------------------------------------------------------

    def argmax(self) -> Any:
        """The most probable value (one variable) or dict name → value (several); a list of
        them per row when batched."""
        if self.batched:
            return [self[i].argmax() for i in range(len(self))]
        idx = np.unravel_index(int(np.argmax(self.probs)), self.probs.shape)
        values = [v.axis_values[i] for v, i in zip(self.variables, idx, strict=True)]
        return values[0] if len(values) == 1 else dict(zip(self.names, values, strict=True))

    def top(self, k: int = 5) -> list:
        """The k most probable values as [(value or tuple of values, probability)], most
        probable first."""
        if self.batched:
            raise TypeError("top() of a batched Distribution: take a row first, d[i].top(k)")
        flat = self.probs.reshape(-1)
        order = np.argsort(-flat, kind="stable")[:k]
        out = []
        for f in order:
            idx = np.unravel_index(int(f), self.probs.shape)
            values = tuple(v.axis_values[i] for v, i in zip(self.variables, idx, strict=True))
            out.append((values[0] if len(values) == 1 else values, float(flat[f])))
        return out

    def entropy(self) -> Any:
        """H = −Σ p log p in nats (0 log 0 = 0); one per row when batched."""
        axes = tuple(range(self.probs.ndim - len(self.variables), self.probs.ndim))
        p = self.probs
        with np.errstate(divide="ignore", invalid="ignore"):
            terms = np.where(p > 0, -p * np.log(np.where(p > 0, p, 1.0)), 0.0)
        h = terms.sum(axis=axes)
        return float(h) if np.ndim(h) == 0 else h

    def marginal(self, name: str | Variable | Sequence) -> Distribution:
        """The distribution of some of the Searched variables, the others summed out."""
        names = [name] if isinstance(name, str | Variable) else list(name)
        names = [n.name if isinstance(n, Variable) else n for n in names]
        axes = [self._axis(n) for n in names]
        offset = 1 if self.batched else 0
        drop = tuple(offset + i for i in range(len(self.variables)) if i not in axes)
        p = self.probs.sum(axis=drop) if drop else self.probs
        kept = sorted(axes)
        perm = [kept.index(a) for a in axes]
        p = np.transpose(p, ([0] if offset else []) + [offset + i for i in perm])
        variables = tuple(self.variables[a] for a in axes)
        return Distribution(variables, p, self.method, None, self.known)

    def prob(self, values: Mapping[str, Any] | None = None, **kw: Any) -> Any:
        """P(values) for values of some or all Searched variables (others summed out); names
        that are not Python identifiers go in the ``values`` mapping."""
        wanted = dict(values or {}, **kw)
        if not wanted:
            raise QuestionError("prob() needs at least one variable=value")
        d = self.marginal(list(wanted))
        index = []
        for v in d.variables:
            target = wanted[v.name]
            try:
                index.append(list(v.axis_values).index(target))
            except ValueError:
                raise QuestionError(f"{target!r} is not a value of {v.name}") from None
        sub = d.probs[(Ellipsis, *index)]
        return float(sub) if np.ndim(sub) == 0 else sub

    # -- display ----------------------------------------------------------------------------

    def _title(self) -> str:
        searched = " ".join(self.names)
        if self.known:
            cond = ", ".join(f"{k}={_short(v)}" for k, v in self.known.items())
            return f"P({searched} | {cond})"
        return f"P({searched})"

    def _rows(self, limit: int = 12) -> list[tuple[str, float]]:
        flat = self.probs.reshape(-1)
        rows = []
        for f in range(min(flat.size, limit)):
            idx = np.unravel_index(f, self.probs.shape)
            label = ", ".join(f"{v.name}={_short(v.axis_values[i])}"
                              for v, i in zip(self.variables, idx, strict=True))
            rows.append((label, float(flat[f])))
        return rows

    def __repr__(self) -> str:
        if self.batched:
            return (f"Distribution over {' '.join(self.names)} for {len(self)} rows "
                    f"(method={self.method}, probs shape {self.probs.shape})")
        lines = [f"{self._title()}  [{self.method}]"]
        rows = self._rows()
        width = max(len(r[0]) for r in rows)
        lines += [f"  {label:<{width}}  {p:.6f}" for label, p in rows]
        if self.probs.size > len(rows):
            lines.append(f"  ... ({self.probs.size - len(rows)} more)")
        return "\n".join(lines)

    def _repr_html_(self) -> str:
        if self.batched:
            return f"<pre>{html.escape(repr(self))}</pre>"
        body = "".join(
            f"<tr><td>{html.escape(label)}</td><td>{p:.6f}</td></tr>"
            for label, p in self._rows(limit=50)
        )
        return (f"<table><caption>{html.escape(self._title())} [{self.method}]</caption>"
                f"<tr><th>value</th><th>probability</th></tr>{body}</table>")

    def plot(self, ax: Any = None):
        """A bar chart of the probabilities (the marginal of each variable side by side for
        several); returns the matplotlib axes."""
        import matplotlib.pyplot as plt

        if self.batched:
            raise TypeError("plot() of a batched Distribution: take a row first, d[i].plot()")
        if ax is None:
            _, ax = plt.subplots()
        if len(self.variables) == 1:
            v = self.variables[0]
            ax.bar(range(v.size), self.probs)
            ax.set_xticks(range(v.size), [_short(x) for x in v.axis_values], rotation=45)
            ax.set_xlabel(v.name)
        else:
            labels = [r[0] for r in self._rows(limit=self.probs.size)]
            ax.bar(range(len(labels)), self.probs.reshape(-1))
            ax.set_xticks(range(len(labels)), labels, rotation=90)
        ax.set_ylabel("probability")
        ax.set_title(self._title())
        return ax


def _short(value: Any) -> str:
    if isinstance(value, float):
        return f"{value:.4g}"
    text = str(value)
    return text if len(text) <= 24 else text[:21] + "..."
