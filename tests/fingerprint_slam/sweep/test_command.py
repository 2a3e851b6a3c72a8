"""``fpslam sweep``: the example spec, one-line errors (exit 2), failed cells (exit 1)."""

from __future__ import annotations

import pytest

from fingerprint_slam.cli import build_parser, main
from fingerprint_slam.sweep import EXAMPLE_SPEC, parse_spec
from tests.fingerprint_slam.cli_support import fails_in_one_line

JOBS = "tests.fingerprint_slam.sweep.jobs"


def test_the_example_prints_a_valid_spec(capsys) -> None:
    assert main(["sweep", "--example"]) == 0
    text = capsys.readouterr().out
    assert text == EXAMPLE_SPEC
    assert len(parse_spec(text).cells()) == 4


def test_the_help_documents_the_spec_format() -> None:
    sweep = next(a for a in build_parser()._actions if a.dest == "command").choices["sweep"]
    text = sweep.format_help()
    for fragment in ("[[jobs]]", "[jobs.overrides]", "evaluate-log", "package.module:function",
                     "seeds = [0, 1]", "--scheduler", "--serial", "--workers"):
        assert fragment in text


def test_a_bad_spec_is_one_line_and_writes_nothing(tmp_path, capsys) -> None:
    spec = tmp_path / "bad.toml"
    spec.write_text("[[jobs]]\njob = 'mission'\n[jobs.overrides]\n'slam.mapping.thetaa' = [1]\n")
    line = fails_in_one_line(["sweep", str(spec), "--out", str(tmp_path / "out")], capsys)
    assert line.startswith("fpslam sweep: error: ") and str(spec) in line
    assert "unknown configuration key slam.mapping.thetaa" in line
    assert not (tmp_path / "out").exists()


@pytest.mark.parametrize(("argv", "fragment"), [
    (["sweep"], "give SPEC and --out DIR"),
    (["sweep", "nosuch.toml", "--out", "OUT"], "nosuch.toml: no such sweep spec"),
    (["sweep", "x.toml", "--out", "OUT", "--serial", "--scheduler", "tcp://h:1"],
     "not allowed with argument"),
    (["sweep", "x.toml", "--out", "OUT", "--workers", "0"], "--workers: 0 must be >= 1"),
])
def test_bad_arguments_are_one_line(argv, fragment, capsys) -> None:
    assert fragment in fails_in_one_line(argv, capsys)


def test_failed_cells_are_listed_and_exit_1_and_a_rerun_runs_nothing_new(tmp_path, capsys):
    spec = tmp_path / "spec.toml"
    spec.write_text(f"""
seeds = [0, 1]
[[jobs]]
job = "{JOBS}:square"
worlds = ["a"]
[[jobs]]
job = "{JOBS}:raise_always"
seeds = [0]
""")
    out = tmp_path / "out"
    argv = ["sweep", str(spec), "--out", str(out), "--serial", "--no-progress"]
    assert main(argv) == 1
    captured = capsys.readouterr()
    assert "sweep: 3 cells, 0 done before, 3 to run in this process" in captured.out
    failed = [line for line in captured.err.splitlines() if line.startswith("failed: ")]
    assert len(failed) == 1 and "raise_always-s0-" in failed[0]
    assert "after 2 attempts: ValueError: seed 0 cannot be used" in failed[0]

    spec.write_text(spec.read_text().split("[[jobs]]\njob = \"" + JOBS + ":raise_always")[0])
    assert main(argv) == 0
    assert "sweep: 2 cells, 2 done before, 0 to run" in capsys.readouterr().out
    assert (out / "spec.toml").read_text() == spec.read_text()
