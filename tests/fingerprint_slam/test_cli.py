"""The ``fpslam`` command line: subcommands, their help, and what they write."""

from __future__ import annotations

import json

import pytest

from fingerprint_slam.cli import build_parser, main


def _subcommands():
    parser = build_parser()
    action = next(a for a in parser._actions if a.dest == "command")
    return action.choices


def test_programs_lists_every_decomposition(capsys) -> None:
    assert main(["programs"]) == 0
    out = capsys.readouterr().out
    assert "P(Loc C VE CP) = P(Loc) P(C | Loc) P(VE | Loc) P(CP | Loc)" in out
    assert "P(Fp | Loc)" in out
    assert "P(Dir Prox L1 L2 L3 L4 L5 L6 L7 L8) = P(Dir) P(Prox)" in out
    assert "P(SE D S_prev S Fp) = P(SE) P(D) P(S_prev | SE) P(S | S_prev D) P(Fp | S)" in out


def test_experiment_writes_its_tables(tmp_path, capsys) -> None:
    assert main(["experiment", "table5.1", "--seed", "2", "--quick", "--out", str(tmp_path)]) == 0
    payload = json.loads((tmp_path / "table5.1.json").read_text())
    assert 0.0 <= payload["average"] <= 1.0
    assert "Protocol" in (tmp_path / "table5.1.md").read_text()


def test_unknown_experiment_is_refused(capsys) -> None:
    assert main(["experiment", "table9.9", "--out", "unused"]) == 2
    assert "table4.1" in capsys.readouterr().err


@pytest.mark.parametrize("name", sorted(_subcommands()))
def test_every_option_of_every_subcommand_has_help(name: str) -> None:
    sub = _subcommands()[name]
    for action in sub._actions:
        if action.dest == "help":
            continue
        which = action.option_strings or action.dest
        assert action.help, f"fpslam {name}: option {which} has no help"
    assert sub.description
