"""Bad input at the command line: exit status 2, one line naming the culprit (and the
choices where there are any), no traceback, no output folder left behind."""

from __future__ import annotations

import gzip

import pytest

from fingerprint_slam.io.mapfile import save_map
from fingerprint_slam.slam.topomap import MapNode, TopologicalMap
from tests.conftest import shared_path
from tests.fingerprint_slam.cli_support import fails_in_one_line
from tests.fingerprint_slam.slam.factories import random_fingerprint


def test_an_unknown_world_lists_the_worlds(tmp_path, capsys):
    line = fails_in_one_line(["mission", "--world", "nosuchworld", "--out", str(tmp_path / "m")],
                              capsys)
    assert "'nosuchworld'" in line and "office, symmetric, campus" in line
    assert not (tmp_path / "m").exists()


@pytest.mark.parametrize(("argv", "fragment"), [
    (["mission", "--seed", "-1"], "--seed: -1 must be >= 0"),
    (["mission", "--paths", "two"], "--paths: 'two' is not an integer"),
    (["map", "LOG", "--out", "OUT", "--stop", "1.5"], "--stop: 1.5 must lie in [0, 1]"),
    (["map", "LOG", "--out", "OUT", "--start", "0.6", "--stop", "0.5"],
     "--start 0.6 must be below --stop 0.5"),
    (["map", "nosuch.log.gz", "--out", "OUT"], "nosuch.log.gz: no such file"),
    (["evaluate-log", "LOG", "--out", "OUT", "--split", "2"], "--split: 2.0 must lie in"),
])
def test_bad_arguments_name_themselves(argv, fragment, tmp_path, capsys):
    log = str(shared_path("carmen/orebro-corrected.log.gz"))
    argv = [log if a == "LOG" else str(tmp_path / "out") if a == "OUT" else a for a in argv]
    assert fragment in fails_in_one_line(argv, capsys)
    assert not (tmp_path / "out").exists()


def test_a_truncated_log_names_its_file(tmp_path, capsys):
    data = gzip.open(shared_path("carmen/orebro-corrected.log.gz")).read()
    broken = tmp_path / "broken.log.gz"
    broken.write_bytes(gzip.compress(data)[:5000])
    line = fails_in_one_line(["map", str(broken), "--out", str(tmp_path / "out" / "m.json"),
                              "--no-progress"], capsys)
    assert "broken.log.gz" in line
    assert not (tmp_path / "out").exists()


def test_a_simulated_map_is_refused_for_a_real_log(tmp_path, capsys):
    import numpy as np

    fp = random_fingerprint(np.random.default_rng(0))
    node = MapNode(0, fp, (fp,), None, 1, (0.0, 0.0, 0.0), (0.0, 0.0, 0.0))
    path = save_map(TopologicalMap((node,), (), "office", {"world": "office"}),
                    tmp_path / "office.json")
    line = fails_in_one_line(["localize", str(shared_path("carmen/orebro-corrected.log.gz")),
                              "--map", str(path), "--out", str(tmp_path / "loc"),
                              "--no-progress"], capsys)
    assert "simulated world 'office'" in line and "orebro-corrected.log.gz" in line
    assert not (tmp_path / "loc").exists()


@pytest.mark.parametrize(("text", "fragment"), [
    ('[slam.mapping]\ntheta = "high"\n', "slam.mapping.theta = 'high': expected float"),
    ('[slam.place]\nmodel = "nosuch"\n', "unknown place model 'nosuch'; choose one of"),
    ("[slam\nx = 1\n", "not valid TOML"),
])
def test_a_bad_configuration_file_names_the_field(text, fragment, tmp_path, capsys):
    config = tmp_path / "bad.toml"
    config.write_text(text)
    line = fails_in_one_line(["mission", "--quick", "--config", str(config), "--out",
                              str(tmp_path / "m")], capsys)
    assert fragment in line
    assert not (tmp_path / "m").exists()
