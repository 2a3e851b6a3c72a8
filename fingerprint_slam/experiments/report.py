"""Writing an experiment's result table as Markdown, CSV and JSON, atomically.

Each experiment produces a :class:`ResultTable`: a header, rows, the protocol it ran and the
headline figures.  :func:`write_result` writes ``DIR/NAME.md``, ``DIR/NAME.csv`` and
``DIR/NAME.json``; every file goes to a temporary name first and is renamed into place, so
an interrupted run never leaves a half-written table over a good one.
"""

from __future__ import annotations

import csv
import io
import json
import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from fingerprint_slam.io.atomic import atomic_write_bytes, atomic_write_text

__all__ = ["ResultTable", "markdown_table", "percent", "plot_confusion", "write_result"]


@dataclass(frozen=True)
class ResultTable:
    """One reproduced table: ``rows`` under ``header``, with the ``protocol`` that made it and
    the machine-readable ``headline`` figures (what the JSON file holds besides them)."""

    name: str
    title: str
    header: tuple[str, ...]
    rows: tuple[tuple[Any, ...], ...]
    protocol: str
    headline: dict[str, Any] = field(default_factory=dict)
    notes: str = ""
    #: draws the table's figure (a matplotlib Figure), written as NAME.png
    plot: Callable[[], Any] | None = field(default=None, compare=False)


def _cell(value: Any) -> str:
    if isinstance(value, float):
        return "–" if math.isnan(value) else f"{value:.4g}"
    return str(value)


def percent(fraction: float) -> str:
    """A fraction in [0, 1] as a percentage with one decimal ("81.3%")."""
    return f"{100 * fraction:.1f}%"


def markdown_table(header: tuple[str, ...], rows: tuple[tuple[Any, ...], ...]) -> str:
    """A GitHub-flavoured Markdown table of ``rows`` under ``header``."""
    lines = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    lines += ["| " + " | ".join(_cell(v) for v in row) + " |" for row in rows]
    return "\n".join(lines)


def plot_confusion(matrix: np.ndarray, labels: Sequence[str], title: str = "", ax=None):
    """A confusion matrix as a heat map: rows the observed situation, columns the recognised
    one, each cell its percentage; returns the figure."""
    import matplotlib.pyplot as plt

    m = np.asarray(matrix, dtype=float)
    if ax is None:
        _, ax = plt.subplots(figsize=(2.0 + 0.9 * len(labels), 1.5 + 0.7 * len(labels)))
    ax.imshow(m, cmap="Blues", vmin=0.0, vmax=1.0)
    for i in range(m.shape[0]):
        for j in range(m.shape[1]):
            if m[i, j] > 0:
                ax.text(j, i, f"{100 * m[i, j]:.0f}", ha="center", va="center",
                        color="white" if m[i, j] > 0.6 else "black", fontsize=8)
    ax.set_xticks(range(len(labels)), labels, rotation=45, ha="right")
    ax.set_yticks(range(len(labels)), labels)
    ax.set_xlabel("recognised")
    ax.set_ylabel("observed")
    if title:
        ax.set_title(title)
    ax.figure.tight_layout()
    return ax.figure


def write_result(table: ResultTable, out: str | Path) -> dict[str, Path]:
    """Write ``NAME.md``, ``NAME.csv``, ``NAME.json`` (and ``NAME.png`` when the table has a
    figure) under ``out``; returns their paths."""
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    md = [f"# {table.title}", "", markdown_table(table.header, table.rows), ""]
    md += ["## Protocol", "", table.protocol, ""]
    if table.notes:
        md += ["## Notes", "", table.notes, ""]
    buf = io.StringIO()
    writer = csv.writer(buf)
    writer.writerow(table.header)
    writer.writerows(table.rows)
    payload = {"name": table.name, "title": table.title, "protocol": table.protocol}
    payload.update(table.headline)
    paths = {
        "md": out / f"{table.name}.md",
        "csv": out / f"{table.name}.csv",
        "json": out / f"{table.name}.json",
    }
    atomic_write_text(paths["md"], "\n".join(md))
    atomic_write_text(paths["csv"], buf.getvalue())
    atomic_write_text(paths["json"], json.dumps(payload, indent=2, sort_keys=False) + "\n")
    if table.plot is not None:
        import matplotlib

        matplotlib.use("Agg", force=False)
        import matplotlib.pyplot as plt

        figure = table.plot()
        png = io.BytesIO()
        figure.savefig(png, format="png", dpi=110)
        plt.close(figure)
        paths["png"] = out / f"{table.name}.png"
        atomic_write_bytes(paths["png"], png.getvalue())
    return paths
