"""Map files: the strict JSON loader and the stated bounds (issue 15 regressions)."""

from __future__ import annotations

import json

import numpy as np
import pytest

from bayesprog.errors import BayesProgError
from fingerprint_slam.io import mapfile
from fingerprint_slam.io.mapfile import MapFileError, load_map, map_from_dict, map_to_dict, save_map
from tests.fingerprint_slam.slam.factories import chain_map


@pytest.fixture
def saved(tmp_path):
    topomap = chain_map(np.random.default_rng(4), n=3, members=1)
    return save_map(topomap, tmp_path / "map.json")


def _refused(path, fragment: str) -> MapFileError:
    with pytest.raises(MapFileError) as err:
        load_map(path)
    assert isinstance(err.value, BayesProgError)
    assert str(path) in str(err.value) and fragment in str(err.value), str(err.value)
    return err.value


def test_a_5000_digit_integer_is_a_map_file_error_with_its_line(saved):
    text = saved.read_text().replace('"views": 1', '"views": ' + "9" * 5000, 1)
    saved.write_text(text)
    error = _refused(saved, "integer of 5000 digits, above the limit of 100 digits")
    assert error.line is not None and error.line > 1


def test_10_to_the_400_is_refused_in_the_file_and_in_a_dict(saved):
    saved.write_text(saved.read_text().replace('"dx": 2.0', '"dx": 1' + "0" * 400, 1))
    _refused(saved, "integer of 401 digits")
    raw = json.loads(saved.read_text().replace('"dx": 1' + "0" * 400, '"dx": 2.0'))
    raw["edges"][0]["dx"] = 10**400
    with pytest.raises(MapFileError, match=r"edges\[0\]\.dx: must be a finite number, got "
                                           r"<integer of about 401 digits>"):
        map_from_dict(raw)
    raw["edges"][0]["dx"] = 2.0
    raw["nodes"][0]["id"] = 2**64
    with pytest.raises(MapFileError, match=r"nodes\[0\]\.id: must be an integer that fits in 64"):
        map_from_dict(raw)


def test_deep_nesting_non_utf8_and_nan_are_refused(saved):
    original = saved.read_bytes()
    saved.write_bytes(original.replace(b'"meta": {}', b'"meta": ' + b"[" * 100_000, 1))
    _refused(saved, "nested deeper than 100 levels (MAX_DEPTH) at line")
    saved.write_bytes(original.replace(b'"label": "place-0"', b'"label": "caf\xe9"', 1))
    _refused(saved, "not UTF-8 text at line")
    saved.write_bytes(original.replace(b'"dx": 2.0', b'"dx": NaN', 1))
    _refused(saved, "NaN is not a finite number")
    saved.write_bytes(original.replace(b'"name": "chain"', b'"name": "chain", "name": "x"', 1))
    _refused(saved, "duplicate key 'name'")


def test_node_edge_and_feature_counts_are_bounded(saved, monkeypatch):
    raw = json.loads(saved.read_text())
    monkeypatch.setattr(mapfile, "MAX_NODES", 2)
    with pytest.raises(MapFileError, match=r"nodes: has 3 entries, above the limit of 2"):
        map_from_dict(raw)
    monkeypatch.setattr(mapfile, "MAX_NODES", 10)
    monkeypatch.setattr(mapfile, "MAX_EDGES", 1)
    with pytest.raises(MapFileError, match=r"edges: has 2 entries, above the limit of 1"):
        map_from_dict(raw)
    monkeypatch.setattr(mapfile, "MAX_EDGES", 10)
    monkeypatch.setattr(mapfile, "MAX_FEATURES", 4)
    with pytest.raises(MapFileError, match=r"nodes\[0\]\.mean\.symbols: has \d+ features, above"):
        map_from_dict(raw)


def test_the_strict_loader_keeps_the_round_trip_exact(saved):
    loaded = load_map(saved)
    assert map_to_dict(loaded) == json.loads(saved.read_text())
