"""A sweep's summary over seeds: one row per grid point (job x input x overrides).

``DIR/summary.csv``: the columns ``point, job, input``, the ``override.<key>`` columns,
``n`` (the seeds done), ``failed`` (the seeds failed), then for every metric, and for
``wall_s``, ``<metric>.mean``, ``<metric>.std`` (sample standard deviation, ddof = 1),
``<metric>.ci95_low`` and ``<metric>.ci95_high``: the 95 % Student-t interval of the mean
over seeds, mean ± t(0.975, n - 1) · std / √n.  Over the seeds that have the metric;
with one seed the std and the interval are undefined and written as empty cells (never 0,
never the text NaN); with none the mean is empty too.  ``DIR/summary.md``: the main
metrics as "mean ± half-width" per grid point; ``DIR/summary.png``: the same as points
with the interval as error bars, one panel per main metric (matplotlib's Agg canvas).
"""

from __future__ import annotations

import io
import math
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from fingerprint_slam.io.atomic import atomic_write_bytes, atomic_write_text
from fingerprint_slam.sweep.store import record_row

__all__ = ["DEFAULT_METRICS", "main_metrics", "seed_statistics", "summarize", "write_summary"]

#: the metrics summary.md and summary.png show for a built-in job when the spec names none
DEFAULT_METRICS = {
    "mission": ("localization_success", "kidnappings_recovered", "loop_closures_detected",
                "false_merges", "mean_step_ms"),
    "evaluate-log": ("success_localizable", "coverage", "loop_recall_at_99", "map_nodes",
                     "false_merges", "mean_step_ms"),
}

#: a job without defaults shows its first metrics, at most this many; the figure at most
_FIRST_METRICS = 4
_MAX_PANELS = 8

_STATISTICS = ("mean", "std", "ci95_low", "ci95_high")


def seed_statistics(values: Sequence[float | None]) -> tuple[float, float, float, float]:
    """Mean, std (ddof = 1) and 95 % Student-t interval of the mean of ``values``.

    Args:
        values: one metric over the seeds; None and non-finite values are left out.

    Returns:
        (mean, std, low, high); NaN where undefined: std and interval for one value,
        everything for none (module docstring).
    """
    from scipy import stats

    x = np.asarray([v for v in values if v is not None and math.isfinite(v)], dtype=float)
    nan = float("nan")
    if x.size == 0:
        return nan, nan, nan, nan
    mean = float(x.mean())
    if x.size == 1:
        return mean, nan, nan, nan
    std = float(x.std(ddof=1))
    half = float(stats.t.ppf(0.975, x.size - 1)) * std / math.sqrt(x.size)
    return mean, std, mean - half, mean + half


def _metric_names(records: Sequence[Mapping[str, Any]]) -> list[str]:
    names: dict[str, None] = {}
    for record in records:
        names.update(dict.fromkeys(record.get("metrics") or {}))
    return list(names)


def summarize(records: Sequence[Mapping[str, Any]]):
    """The summary table (a pandas DataFrame, one row per grid point in the records'
    order; columns: module docstring).

    Args:
        records: the cells' records (:class:`~fingerprint_slam.sweep.store.CellStore`),
            done and failed.
    """
    import pandas as pd

    metrics = [*_metric_names(records), "wall_s"]
    points: dict[str, list[Mapping[str, Any]]] = {}
    for record in records:
        points.setdefault(record["point"], []).append(record)
    rows = []
    for point, group in points.items():
        first = record_row(group[0])
        row = {"point": point, "job": first["job"], "input": first["input"]}
        row.update({k: v for k, v in first.items() if k.startswith("override.")})
        done = [r for r in group if r.get("status") == "done"]
        row["n"], row["failed"] = len(done), len(group) - len(done)
        for metric in metrics:
            values = [r.get("wall_s") if metric == "wall_s" else (r.get("metrics") or {})
                      .get(metric) for r in done]
            for name, value in zip(_STATISTICS, seed_statistics(values), strict=True):
                row[f"{metric}.{name}"] = value
        rows.append(row)
    return pd.DataFrame(rows)


def main_metrics(records: Sequence[Mapping[str, Any]], chosen: Sequence[str] = ()) -> list[str]:
    """The metrics the Markdown table and the figure show: ``chosen`` (the spec's) where
    given, else each job's :data:`DEFAULT_METRICS` or first metrics; only those that some
    finished cell has."""
    present = _metric_names(records)
    if chosen:
        return [m for m in chosen if m in present]
    wanted: dict[str, None] = {}
    for job in dict.fromkeys(r["job"] for r in records):
        own = _metric_names([r for r in records if r["job"] == job])
        wanted.update(dict.fromkeys(DEFAULT_METRICS.get(job, own[:_FIRST_METRICS])))
    return [m for m in wanted if m in present]


def _label(row: Mapping[str, Any], short: bool = False) -> str:
    job = str(row["job"]).rsplit(":", 1)[-1]
    parts = [job] + ([str(row["input"])] if isinstance(row["input"], str) else [])
    for key, value in row.items():
        if key.startswith("override.") and not _missing(value):
            name = key.removeprefix("override.")
            parts.append(f"{'.'.join(name.split('.')[-2:]) if short else name}={value}")
    return " ".join(parts)


def _missing(value: Any) -> bool:
    return value is None or (isinstance(value, float) and math.isnan(value))


def _number(value: float) -> str:
    return "–" if _missing(value) else f"{value:.4g}"


def _markdown(table, metrics: Sequence[str]) -> str:
    header = ["grid point", "n", "failed", *metrics]
    lines = ["# Sweep summary", "",
             "Mean over seeds ± half the 95 % Student-t interval (no interval for one seed; "
             "every metric and statistic is in summary.csv).", "",
             "| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    for row in table.to_dict("records"):
        cells = [_label(row), str(row["n"]), str(row["failed"])]
        for metric in metrics:
            mean, low = row.get(f"{metric}.mean"), row.get(f"{metric}.ci95_low")
            if _missing(low):
                cells.append(_number(mean))
            else:
                cells.append(f"{_number(mean)} ± {_number(mean - low)}")
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"


def _figure(table, metrics: Sequence[str]) -> bytes:
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    metrics = list(metrics)[:_MAX_PANELS]
    columns = 2 if len(metrics) > 1 else 1
    rows = max(1, math.ceil(len(metrics) / columns))
    figure = Figure(figsize=(5.5 * columns, 3.6 * rows), layout="constrained")
    FigureCanvasAgg(figure)  # the Agg canvas: no GUI backend, no pyplot state
    records = table.to_dict("records") if len(table) else []
    labels = [_label(row, short=True) for row in records]
    x = np.arange(len(records))
    if not metrics:
        ax = figure.add_subplot()
        ax.text(0.5, 0.5, "no finished cell", ha="center", va="center")
        ax.set_axis_off()
    for i, metric in enumerate(metrics):
        ax = figure.add_subplot(rows, columns, i + 1)
        mean = np.array([row.get(f"{metric}.mean", np.nan) for row in records], dtype=float)
        low = np.array([row.get(f"{metric}.ci95_low", np.nan) for row in records], dtype=float)
        high = np.array([row.get(f"{metric}.ci95_high", np.nan) for row in records],
                        dtype=float)
        # no bar where the interval is undefined (one seed)
        errors = np.nan_to_num(np.vstack([mean - low, high - mean]), nan=0.0)
        ax.errorbar(x, mean, yerr=errors, fmt="o", capsize=4)
        ax.set_title(metric, fontsize=9)
        ax.set_xlim(-0.5, len(records) - 0.5)
        ax.set_xticks(x, labels, rotation=25, ha="right", fontsize=7)
        ax.grid(axis="y", alpha=0.3)
    png = io.BytesIO()
    figure.savefig(png, format="png", dpi=110)
    return png.getvalue()


def write_summary(out: str | Path, records: Sequence[Mapping[str, Any]],
                  metrics: Sequence[str] = ()) -> dict[str, Path]:
    """Write ``summary.csv``, ``summary.md`` and ``summary.png`` under ``out``.

    Args:
        out: the sweep's folder.
        records: the cells' records, done and failed.
        metrics: the metrics to show in the Markdown table and the figure (default:
            :func:`main_metrics`).

    Returns:
        The paths written, by kind (``csv``, ``md``, ``png``).
    """
    out = Path(out)
    table = summarize(records)
    shown = main_metrics(records, metrics)
    paths = {"csv": out / "summary.csv", "md": out / "summary.md", "png": out / "summary.png"}
    atomic_write_text(paths["csv"], table.to_csv(index=False, na_rep=""))
    atomic_write_text(paths["md"], _markdown(table, shown))
    atomic_write_bytes(paths["png"], _figure(table, shown))
    return paths
