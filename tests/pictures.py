"""A check that a matplotlib figure reads without the code that drew it."""

from __future__ import annotations


def unreadable_axes(figure) -> list[str]:
    """The axes of ``figure`` that have neither a legend nor labelled x and y axes (a
    colour bar counts as labelled by its own label), named by their titles."""
    bad = []
    for ax in figure.get_axes():
        if ax.get_label() == "<colorbar>":
            continue
        labelled = bool(ax.get_xlabel()) and bool(ax.get_ylabel())
        if ax.get_legend() is None and not labelled:
            bad.append(ax.get_title() or "(untitled axes)")
    return bad
