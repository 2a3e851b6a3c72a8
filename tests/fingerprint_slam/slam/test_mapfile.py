"""Map files: exact round trip, atomic save, damaged files refused without overwriting."""

from __future__ import annotations

import json

import numpy as np
import pytest

from fingerprint_slam.io.mapfile import MapFileError, load_map, map_to_dict, save_map
from tests.fingerprint_slam.slam.factories import chain_map


@pytest.fixture
def saved(tmp_path):
    topomap = chain_map(np.random.default_rng(4), n=4, members=2).with_meta(theta=0.8)
    path = save_map(topomap, tmp_path / "map.json")
    return topomap, path


def test_round_trip_is_exact(saved):
    topomap, path = saved
    loaded = load_map(path)
    assert map_to_dict(loaded) == map_to_dict(topomap)
    assert loaded.node(2).members[1].features == topomap.node(2).members[1].features
    assert loaded.meta["theta"] == 0.8


def _damage(path, edit):
    raw = json.loads(path.read_text())
    edit(raw)
    path.write_text(json.dumps(raw))


@pytest.mark.parametrize(
    ("edit", "message"),
    [
        (lambda r: r.update(version=2), r"version.*version 2"),
        (lambda r: r.update(format="other"), "format"),
        (lambda r: r["nodes"][1].pop("mean"), r'nodes\[1\]: missing field "mean"'),
        (lambda r: r["nodes"][0]["mean"]["angles"].pop(), r"nodes\[0\]\.mean\.angles: has"),
        (lambda r: r["nodes"][2]["mean"]["uncertainties"].__setitem__(0, 1.5),
         r"nodes\[2\]\.mean feature 0.*outside \[0, 1\]"),
        (lambda r: r["nodes"][0]["mean"].update(sensors="x" * len(r["nodes"][0]["mean"]
                                                               ["symbols"])),
         r"sensors\[0\]"),
        (lambda r: r["edges"][0].update(target=99), "refers to node 99"),
        (lambda r: r["nodes"][3].update(counts=[1]), r"nodes\[3\].*counts for the"),
        (lambda r: r["edges"][1].update(dx="far"), r"edges\[1\]\.dx: must be a finite number"),
    ],
)
def test_damaged_files_are_refused_naming_the_field(saved, edit, message):
    _, path = saved
    _damage(path, edit)
    with pytest.raises(MapFileError, match=message):
        load_map(path)


def test_truncated_file_is_refused(saved):
    _, path = saved
    text = path.read_text()
    path.write_text(text[: len(text) // 2])
    with pytest.raises(MapFileError, match="truncated"):
        load_map(path)


def test_a_failed_save_leaves_the_old_file(saved, tmp_path):
    topomap, path = saved
    before = path.read_bytes()
    bad = topomap.with_meta(oops=float("nan"))
    with pytest.raises(MapFileError, match="cannot be written"):
        save_map(bad, path)
    assert path.read_bytes() == before
    # and a save into a folder that does not exist writes nothing anywhere
    with pytest.raises(FileNotFoundError):
        save_map(topomap, tmp_path / "missing" / "map.json")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["map.json"]
