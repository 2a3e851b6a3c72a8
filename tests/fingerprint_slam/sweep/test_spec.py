"""The sweep spec: the grid it names, stable cell ids, and errors that name the key."""

from __future__ import annotations

import pytest

from bayesprog.errors import DomainError
from fingerprint_slam.mission.config import ConfigError
from fingerprint_slam.sweep import EXAMPLE_SPEC, SpecError, load_spec, make_cell, parse_spec

JOBS = "tests.fingerprint_slam.sweep.jobs"


def test_the_example_is_a_two_by_two_grid_of_quick_missions() -> None:
    spec = parse_spec(EXAMPLE_SPEC)
    cells = spec.cells()
    assert len(cells) == 4
    assert {c.job for c in cells} == {"mission"} and {c.quick for c in cells} == {True}
    assert {c.seed for c in cells} == {0, 1}
    assert {c.override_dict()["slam.localizer.reset.mix"] for c in cells} == {0.25, 0.75}
    assert len({c.point for c in cells}) == 2 and len({c.id for c in cells}) == 4


def test_the_grid_is_inputs_by_override_combinations_by_seeds(tmp_path) -> None:
    log = tmp_path / "a.log"
    log.write_text("")
    spec = parse_spec(f"""
seeds = 2
metrics = ["value"]
[[jobs]]
job = "{JOBS}:square"
logs = ["a.log"]
[jobs.overrides]
scale = [1, 2, 3]
fixed = "yes"
nested.depth = [[1, 2], [3]]
[[jobs]]
job = "experiment"
experiments = ["table5.3"]
seeds = [7]
""", base=tmp_path)
    cells = spec.cells()
    assert len(cells) == 1 * 3 * 1 * 2 * 2 + 1
    assert spec.metrics == ("value",)
    first = cells[0]
    assert first.target == str(log.resolve()) and first.input == "a.log"
    assert first.override_dict() == {"scale": 1, "fixed": "yes", "nested.depth": [1, 2]}
    assert cells[-1].job == "experiment" and cells[-1].seed == 7 and cells[-1].quick is False


def test_cell_ids_are_stable_readable_and_change_with_any_parameter() -> None:
    cell = make_cell("mission", "office", "office", 3, (("slam.loops.enabled", False),), True)
    again = make_cell("mission", "office", "office", 3, (("slam.loops.enabled", False),), True)
    assert cell.id == again.id and cell.id.startswith("mission-office-s3-")
    assert cell.point.startswith("mission-office-") and cell.point != cell.id
    others = [make_cell("mission", "office", "office", 4, (("slam.loops.enabled", False),), True),
              make_cell("mission", "office", "office", 3, (("slam.loops.enabled", True),), True),
              make_cell("mission", "office", "office", 3, (), True),
              make_cell("mission", "office", "office", 3, (("slam.loops.enabled", False),)),
              make_cell("mission", "symmetric", "symmetric", 3,
                        (("slam.loops.enabled", False),), True)]
    assert len({cell.id, *(o.id for o in others)}) == 6
    # seeds of one grid point share it
    assert others[0].point == cell.point


def test_two_equal_jobs_are_the_same_cells() -> None:
    job = f'[[jobs]]\njob = "{JOBS}:square"\nworlds = ["a"]\n'
    assert len(parse_spec("seeds = [0, 1]\n" + job + job).cells()) == 2


def test_a_spec_error_is_a_domain_error_naming_the_file(tmp_path) -> None:
    path = tmp_path / "bad.toml"
    path.write_text("seeds = [0]\n[[jobs]]\njob = 'mission'\nwrolds = ['office']\n")
    with pytest.raises(SpecError) as info:
        load_spec(path)
    assert isinstance(info.value, ConfigError) and isinstance(info.value, DomainError)
    assert str(path) in str(info.value) and "jobs[0]: unknown key 'wrolds'" in str(info.value)


@pytest.mark.parametrize(("text", "fragment"), [
    ("seeds = [0", "not valid TOML"),
    ("seedz = [0]\n[[jobs]]\njob = 'mission'", "unknown key 'seedz'"),
    ("seeds = [0]", "jobs: no job"),
    ("seeds = [-1]\n[[jobs]]\njob = 'mission'", "seeds: seed -1 must be an integer >= 0"),
    ("seeds = [1, 1]\n[[jobs]]\njob = 'mission'", "a seed is repeated"),
    ("seeds = 0\n[[jobs]]\njob = 'mission'", "seeds = 0: a count of seeds must be >= 1"),
    ("[[jobs]]\nworlds = ['office']", "jobs[0].job: missing"),
    ("[[jobs]]\njob = 'misson'", "jobs[0].job = 'misson': choose mission, experiment, "
     "evaluate-log or 'package.module:function'"),
    ("[[jobs]]\njob = 'nosuchpackage.jobs:run'", "jobs[0].job: 'nosuchpackage.jobs:run': "
     "cannot import nosuchpackage.jobs"),
    (f"[[jobs]]\njob = '{JOBS}:nosuch'", f"{JOBS} has no function nosuch"),
    ("[[jobs]]\njob = 'mission'\nworlds = ['moon']", "jobs[0].worlds[0] = 'moon': neither a "
     "built-in world"),
    ("[[jobs]]\njob = 'mission'\nquick = 1", "jobs[0].quick = 1: expected true or false"),
    ("[[jobs]]\njob = 'mission'\nconfig = 'nosuch.toml'", "jobs[0].config = 'nosuch.toml': "
     "no such configuration file"),
    ("[[jobs]]\njob = 'mission'\n[jobs.overrides]\n'slam.localizer.reset.mixx' = [0.5]",
     "jobs[0].overrides: unknown configuration key slam.localizer.reset.mixx"),
    ("[[jobs]]\njob = 'mission'\n[jobs.overrides]\n'slam.localizer.reset.mix' = [0.5, 2.0]",
     "jobs[0].overrides: slam.localizer.reset"),
    ("[[jobs]]\njob = 'mission'\n[jobs.overrides]\n'evaluation.paths' = ['two']",
     "jobs[0].overrides: evaluation.paths = 'two': expected int"),
    ("[[jobs]]\njob = 'mission'\n[jobs.overrides]\nseed = [1, 2]",
     "jobs[0].overrides.seed: seed is an axis of the sweep (give seeds = [...] instead)"),
    ("[[jobs]]\njob = 'mission'\n[jobs.overrides]\n'slam.loops' = [{}]\n"
     "'slam.loops.enabled' = [true]", "override slam.loops and override slam.loops.enabled"),
    ("[[jobs]]\njob = 'mission'\n[jobs.overrides]\nscale = []", "jobs[0].overrides.scale = "
     "[]: no value to sweep"),
    ("[[jobs]]\njob = 'experiment'", "jobs[0]: an experiment job needs experiments"),
    ("[[jobs]]\njob = 'experiment'\nexperiments = ['table9.9']", "jobs[0].experiments[0] = "
     "'table9.9': unknown experiment; choose one of table4.1"),
    ("[[jobs]]\njob = 'experiment'\nexperiments = ['table5.3']\n[jobs.overrides]\na = [1]",
     "jobs[0]: unknown key 'overrides' (a experiment job takes: experiments, job, quick, "
     "seeds)"),
    ("[[jobs]]\njob = 'evaluate-log'", "jobs[0]: an evaluate-log job needs logs"),
    ("[[jobs]]\njob = 'evaluate-log'\nlogs = ['nosuch.log']", "jobs[0].logs[0] = "
     "'nosuch.log': no such log"),
    ("[[jobs]]\njob = 'evaluate-log'\nlogs = 'a.log'", "jobs[0].logs = 'a.log': expected a "
     "non-empty array of strings"),
    (f"[[jobs]]\njob = '{JOBS}:square'\nworlds = ['a']\nlogs = ['b']",
     "jobs[0]: give worlds or logs, not both"),
    ("metrics = 'value'\n[[jobs]]\njob = 'mission'", "metrics = 'value': expected a "
     "non-empty array"),
])
def test_a_bad_spec_names_the_key(text: str, fragment: str, tmp_path) -> None:
    with pytest.raises(SpecError) as info:
        parse_spec(text, "spec.toml", tmp_path)
    assert str(info.value).startswith("spec.toml: ") and fragment in str(info.value)


def test_a_bad_base_configuration_is_named_as_the_config_key(tmp_path) -> None:
    (tmp_path / "base.toml").write_text("[slam.mapping]\nthetaa = 0.5\n")
    with pytest.raises(SpecError, match=r"jobs\[0\]\.config: .*base.toml: unknown "
                                         r"configuration key slam.mapping.thetaa"):
        parse_spec("[[jobs]]\njob = 'mission'\nconfig = 'base.toml'\n", base=tmp_path)


def test_a_base_configuration_is_part_of_the_cells_identity(tmp_path) -> None:
    base = tmp_path / "base.toml"
    base.write_text("[evaluation]\npaths = 1\n")
    text = "[[jobs]]\njob = 'mission'\nconfig = 'base.toml'\n"
    first = parse_spec(text, base=tmp_path).cells()[0]
    assert first.config == str(base.resolve())
    base.write_text("[evaluation]\npaths = 2\n")
    assert parse_spec(text, base=tmp_path).cells()[0].id != first.id
