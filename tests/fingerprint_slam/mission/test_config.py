"""The configuration tree: defaults, presets, TOML files read and written, bad keys named."""

from __future__ import annotations

from dataclasses import fields, is_dataclass

import pytest

from fingerprint_slam.mission import (
    PRESETS,
    ConfigError,
    MissionConfig,
    config_from_dict,
    config_to_dict,
    config_to_toml,
    load_config,
)
from fingerprint_slam.slam import ResetConfig


def _leaves(tree: dict, prefix: str = ""):
    for key, value in tree.items():
        if isinstance(value, dict) and key != "options":
            yield from _leaves(value, f"{prefix}{key}.")
        else:
            yield f"{prefix}{key}"


def test_the_default_is_the_missions_preset_and_a_file_round_trips(tmp_path):
    config = MissionConfig()
    assert config.slam == PRESETS["mission"]
    assert config.slam.localizer.motion.phases == 4 and config.slam.localizer.reset.threshold == 3
    path = tmp_path / "c.toml"
    path.write_text(config_to_toml(config))
    assert load_config(path) == config
    changed = config_from_dict({"seed": 3, "slam": {"loops": {"gate": "none"},
                                                    "place": {"options": {"exemplars": 2}}}})
    path.write_text(config_to_toml(changed))
    again = load_config(path)
    assert again == changed and again.slam.loops.gate is None
    assert again.slam.place.build().exemplars == 2


def _candidates(value):
    if isinstance(value, bool):
        return [not value]
    if isinstance(value, int):
        return [value + 1, max(0, value - 1)]
    if isinstance(value, float):
        return [value * 0.9, value * 1.1, value + 0.05, value - 0.05, 0.5]
    if value is None:
        return [1, 0.5, 2.0, True, -1.0]
    if isinstance(value, tuple | list):  # a grid of candidates (slam.route_fit), door states
        return [list(value[:1])] if len(value) > 1 else []
    return {"node": ["previous"], "brute": ["kdtree"], "open": ["as-built"],
            "off": ["positions"]}.get(value, []) \
        if isinstance(value, str) else []


def _nested(path, value):
    raw = value
    for part in reversed(path):
        raw = {part: raw}
    return raw


def test_every_knob_is_reachable_from_a_file():
    base = config_to_dict(MissionConfig())
    names = list(_leaves(base))
    assert sum(n.endswith("delta_d") for n in names) == 1  # one Δd in the whole tree
    reached = []
    for name in names:
        path = name.split(".")
        value = base
        for part in path:
            value = value[part]
        for candidate in _candidates(value):
            try:
                changed = config_to_dict(config_from_dict(_nested(path, candidate)))
            except ConfigError:
                continue
            got = changed
            for part in path:
                got = got[part]
            if got != value:
                reached.append(name)
                break
    unreached = set(names) - set(reached) - {"world", "slam.place.model", "slam.place.options"}
    assert not unreached
    assert {"slam.localizer.motion.kidnap", "slam.loops.gate", "slam.mapping.delta_d",
            "calibration.length_m", "evaluation.truth_tolerance_m"} <= set(reached)


def test_presets_and_none():
    thesis = config_from_dict({"preset": "thesis"})
    assert thesis.slam.localizer.reset is None and thesis.slam.localizer.motion.phases == 1
    assert config_from_dict({"slam": {"localizer": {"reset": {"mix": 0.3}}}},
                            thesis).slam.localizer.reset == ResetConfig(mix=0.3)
    assert config_from_dict({"slam": {"localizer": {"reset": "none"}}}).slam.localizer.reset \
        is None


@pytest.mark.parametrize(("raw", "message"), [
    ({"slam": {"mapping": {"tehta": 0.5}}}, "unknown configuration key slam.mapping.tehta"),
    ({"slam": {"mapping": {"theta": "high"}}}, "slam.mapping.theta = 'high': expected float"),
    ({"slam": {"mapping": {"theta": 2.0}}}, "theta"),
    ({"seed": -1}, "seed"),
    ({"preset": "fast"}, "unknown preset 'fast'"),
    ({"evaluation": {"paths": 1.5}}, "evaluation.paths"),
    ({"exploration": {"doors": "shut"}}, "exploration.doors = 'shut'"),
    ({"exploration": {"room_loop_clearance_m": 0.0}}, "exploration.room_loop_clearance_m"),
    ({"doors": {"change_share": 1.5}}, "doors.change_share = 1.5"),
    ({"doors": {"states": ["none"]}}, "doors.states: 'none'"),
    ({"evaluation": {"endpoint_clearance_m": -1.0}}, "evaluation.endpoint_clearance_m"),
    ({"evaluation": {"workers": 0}}, "evaluation.workers = 0"),
])
def test_bad_values_name_their_key(raw, message):
    with pytest.raises(ConfigError, match=message):
        config_from_dict(raw)


def test_a_bad_file_names_itself(tmp_path):
    path = tmp_path / "bad.toml"
    path.write_text("[slam\n")
    with pytest.raises(ConfigError, match=r"bad\.toml: not valid TOML"):
        load_config(path)
    with pytest.raises(ConfigError, match="no such configuration file"):
        load_config(tmp_path / "absent.toml")


def test_the_tree_is_frozen():
    config = MissionConfig()
    with pytest.raises(AttributeError):
        config.seed = 2  # type: ignore[misc]
    stack = [config]
    while stack:
        node = stack.pop()
        assert node.__dataclass_params__.frozen
        stack += [getattr(node, f.name) for f in fields(node)
                  if is_dataclass(getattr(node, f.name))]


def test_the_comparison_workers_default_to_one_for_a_quick_mission():
    assert MissionConfig(quick=True).workers() == 1
    assert 1 <= MissionConfig().workers() <= 4
    assert config_from_dict({"evaluation": {"workers": 3}}).workers() == 3

