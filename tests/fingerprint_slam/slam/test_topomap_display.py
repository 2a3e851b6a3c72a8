"""The map's notebook display."""

from __future__ import annotations

import numpy as np

from tests.fingerprint_slam.slam.factories import chain_map


def test_map_displays_as_a_table_of_its_nodes() -> None:
    topomap = chain_map(np.random.default_rng(0), n=4)
    html = topomap._repr_html_()
    assert f"{len(topomap)} nodes, {len(topomap.edges)} edges" in html
    assert html.count("<tr>") == len(topomap) + 1
    assert str(topomap.nodes[0].mean) in html
