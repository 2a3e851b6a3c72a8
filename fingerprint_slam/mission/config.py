"""The configuration tree of the SLAM commands: frozen, nested, with presets and TOML files.

One tree per command, every knob reachable::

    MissionConfig                     fpslam mission
      world, seed, quick, camera
      realism: RealismConfig          clutter, people, lighting, wheel slip (sim/realism.py)
      exploration: ExplorationConfig  doors while mapping, loops through the rooms
      doors: DoorsConfig              doors changed on the later paths
      slam: SlamConfig                the SLAM pipeline (shared with the real-log commands)
        place: PlaceConfig            the place model and its options (β, exemplars, …)
        mapping: MappingConfig        θ, Δd (metres between readings), node extent …
        localizer: LocalizerConfig    motion (kidnap, phases, directed …), reset, confident
        update: UpdateConfig          the entropy gate of the map update
        loops: LoopConfig             loop closing
        route: RouteConfig            route consistency (paper 003), the comparison's
        route_fit: RouteFitConfig     the grid its hyperparameters are fitted over
      calibration: CalibrationConfig  what the mission calibrates (θ, β) and on how much
      evaluation: EvaluationConfig    the localization test (paths, kidnappings …)

:data:`PRESETS` names SLAM settings: ``"thesis"`` (one motion state per node, no sensor
resetting: the POMDP of paper 001) and ``"mission"`` (the mission's localizer: a node's
stay in 4 phases and the neighbour it was entered from, sensor resetting at 3 nats).
:func:`load_config` reads a TOML file over a base tree (tables name the branches, e.g.
``[slam.place] model = "fingerprint"``; ``"none"`` stands for None; an unknown key is an
error naming it); a top-level ``realism_preset`` key starts the ``realism`` branch from
:data:`~fingerprint_slam.sim.realism.REALISM_PRESETS` (``"clean"``: the bare world of
earlier versions; ``"realistic"``: the default), a ``[realism]`` table then changes single
settings; :func:`config_to_toml` writes a tree back, so that a run can be repeated
from its report.
"""

from __future__ import annotations

import math
import os
import tomllib
import types
import typing
from collections.abc import Mapping
from dataclasses import dataclass, field, fields, is_dataclass, replace
from pathlib import Path
from typing import Any

from bayesprog.errors import BayesProgError, DomainError
from fingerprint_slam.place.model import PlaceModel, resolve_place_model
from fingerprint_slam.sim.realism import REALISM_PRESETS, RealismConfig
from fingerprint_slam.slam.localizer import LocalizerConfig, ResetConfig
from fingerprint_slam.slam.loops import LoopConfig
from fingerprint_slam.slam.mapping import MappingConfig
from fingerprint_slam.slam.motion import MotionConfig
from fingerprint_slam.slam.route import RouteConfig
from fingerprint_slam.slam.route_fit import RouteFitConfig
from fingerprint_slam.slam.update import UpdateConfig

__all__ = [
    "PRESETS",
    "CalibrationConfig",
    "ConfigError",
    "DoorsConfig",
    "EvaluationConfig",
    "ExplorationConfig",
    "MissionConfig",
    "PlaceConfig",
    "SlamConfig",
    "config_from_dict",
    "config_to_dict",
    "config_to_toml",
    "load_config",
]


class ConfigError(DomainError):
    """A configuration file or value that cannot be used; the message names the key."""


@dataclass(frozen=True)
class PlaceConfig:
    """The place model: ``model``, a registered name (``fpslam``'s ``fingerprint``) or
    ``"package.module:Factory"``; ``options``, its keyword arguments (for fingerprints:
    cost, sharpness β, exemplars, max_views, the map-update weights)."""

    model: str = "fingerprint"
    options: Mapping[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        object.__setattr__(self, "options", types.MappingProxyType(dict(self.options)))

    def build(self) -> PlaceModel:
        """The place model this configuration names."""
        return resolve_place_model(self.model, self.options)


@dataclass(frozen=True)
class SlamConfig:
    """The SLAM pipeline: place model, mapping, localization, map update, loop closing;
    route consistency (paper 003) and the grid its hyperparameters are fitted over."""

    place: PlaceConfig = field(default_factory=PlaceConfig)
    mapping: MappingConfig = field(default_factory=MappingConfig)
    localizer: LocalizerConfig = field(default_factory=LocalizerConfig)
    update: UpdateConfig = field(default_factory=UpdateConfig)
    loops: LoopConfig = field(default_factory=LoopConfig)
    route: RouteConfig = field(default_factory=RouteConfig)
    route_fit: RouteFitConfig = field(default_factory=RouteFitConfig)


@dataclass(frozen=True)
class CalibrationConfig:
    """What the mission calibrates: ``theta`` on the first ``length_m`` metres of the
    exploration (its real places from the region labels; False: ``slam.mapping.theta`` as
    given), ``sharpness`` β on the exploration's own off-line map (False: the place
    model's as given) and ``reference``, loop closing's score of a place not mapped yet,
    on the same map (:func:`~fingerprint_slam.slam.loop_calibration.calibrate_reference`:
    a node elsewhere has readings within ``reference_window_m`` metres of travel, none of
    them within ``reference_apart_m`` metres; False: ``slam.loops.reference_score`` as
    given)."""

    theta: bool = True
    sharpness: bool = True
    reference: bool = True
    length_m: float = 5.0
    reference_window_m: float = 30.0
    reference_apart_m: float = 3.0

    def __post_init__(self) -> None:
        for name in ("length_m", "reference_window_m", "reference_apart_m"):
            if not getattr(self, name) > 0:
                raise ConfigError(f"calibration.{name} = {getattr(self, name)!r}: must be > 0 "
                                  "metres")


@dataclass(frozen=True)
class EvaluationConfig:
    """The localization test of a mission (None: the full-size default, or the quick one).

    paths: new paths driven after mapping; min_path_length_m: the shortest; kidnappings:
    paths with a kidnapping (at most one each); recovery_steps: the steps a kidnapped robot
    has to find its node again; explore_regions: regions explored (None: all);
    truth_tolerance_m: for the lenient figures only, a node is the robot's place when one
    of its mapping readings lies within this many metres of the nearest mapping reading's
    distance (the headline figures are strict: the node of the nearest mapping reading);
    endpoint_clearance_m: a path's ends are drawn among the free cells of a region at
    least this many metres from every floor segment (a narrower region: within 10 % of
    its largest clearance);
    route_validation_m: the length (metres) of the validation path driven after the test
    paths, on which route consistency's hyperparameters are fitted (paper 003, §4.2; None:
    twice the shortest test path; 0: no validation path, ``slam.route`` as given);
    workers: processes the localizer comparison runs its test conditions in (None: one
    for a quick mission, else up to four, one per condition, within the machine's CPUs);
    the figures do not depend on it; ceiling_sigmas_m: the position errors (metres,
    isotropic Gaussian) of the oracle localizers whose strict success the report gives
    as the ceiling the strict truth leaves (:func:`~fingerprint_slam.mission.evaluation.
    strict_ceiling`; empty: none).
    """

    paths: int | None = None
    min_path_length_m: float | None = None
    kidnappings: int | None = None
    recovery_steps: int = 5
    explore_regions: int | None = None
    truth_tolerance_m: float = 0.75
    endpoint_clearance_m: float = 1.0
    route_validation_m: float | None = None
    workers: int | None = None
    ceiling_sigmas_m: tuple[float, ...] = (0.01, 0.05, 0.1, 0.3)

    def __post_init__(self) -> None:
        bad = [s for s in self.ceiling_sigmas_m if not s >= 0]
        if bad:
            raise ConfigError(f"evaluation.ceiling_sigmas_m: {bad[0]!r} must be >= 0 metres")
        if self.workers is not None and (isinstance(self.workers, bool)
                                         or not isinstance(self.workers, int)
                                         or self.workers < 1):
            raise ConfigError(f"evaluation.workers = {self.workers!r}: must be an integer >= 1")
        for name in ("paths", "kidnappings", "explore_regions"):
            value = getattr(self, name)
            if value is not None and (isinstance(value, bool) or not isinstance(value, int)
                                      or value < 0):
                raise ConfigError(f"evaluation.{name} = {value!r}: must be an integer >= 0")
        if self.min_path_length_m is not None and not self.min_path_length_m > 0:
            raise ConfigError("evaluation.min_path_length_m must be > 0 metres")
        if self.recovery_steps < 1:
            raise ConfigError("evaluation.recovery_steps must be at least 1")
        if not self.truth_tolerance_m >= 0:
            raise ConfigError("evaluation.truth_tolerance_m must be >= 0 metres")
        if self.route_validation_m is not None and not self.route_validation_m >= 0:
            raise ConfigError("evaluation.route_validation_m must be >= 0 metres")
        if not self.endpoint_clearance_m > 0:
            raise ConfigError("evaluation.endpoint_clearance_m must be > 0 metres")


@dataclass(frozen=True)
class ExplorationConfig:
    """How the world is explored for mapping.

    doors: ``"open"`` (default: every door with a leaf open while mapping, as when the
    thesis's robot mapped its floor, so that every room is entered) or ``"as-built"``
    (the world file's door states; only rooms behind open doors or empty doorways are
    entered); room_loops: on its first visit a room is driven round a loop through its
    free floor (:func:`~fingerprint_slam.sim.exploration.room_loop`) besides its centre;
    room_loop_clearance_m: the loop's corners are free cells at least this many metres
    from every floor segment (walls, furniture).
    """

    doors: str = "open"
    room_loops: bool = True
    room_loop_clearance_m: float = 1.2

    def __post_init__(self) -> None:
        if self.doors not in ("open", "as-built"):
            raise ConfigError(f"exploration.doors = {self.doors!r}: must be 'open' or "
                              "'as-built'")
        if not self.room_loop_clearance_m > 0:
            raise ConfigError("exploration.room_loop_clearance_m must be > 0 metres")


@dataclass(frozen=True)
class DoorsConfig:
    """Doors that change between mapping and the later localization paths.

    change_share: for each localization path, this share of the doors with a leaf (0–1;
    default 0.2, rounded to a whole number of doors) is found in another state than while
    mapping, drawn from the mission's random generator among the doors the path does not
    pass (:func:`~fingerprint_slam.sim.doors.doors_on_path`: the path planned in the
    mapped world stays drivable); states: the states a changed door is drawn from (its
    mapping state excluded).
    """

    change_share: float = 0.2
    states: tuple[str, ...] = ("closed", "open", "partly-open-left", "partly-open-right")

    def __post_init__(self) -> None:
        if not 0.0 <= self.change_share <= 1.0:
            raise ConfigError(f"doors.change_share = {self.change_share!r}: must lie in "
                              "[0, 1]")
        allowed = ("closed", "open", "partly-open-left", "partly-open-right")
        bad = [s for s in self.states if s not in allowed]
        if bad or not self.states:
            raise ConfigError(f"doors.states: {bad[0] if bad else 'empty'!r}; each must be "
                              f"one of {', '.join(allowed)}")


#: named SLAM settings (see the module docstring)
PRESETS: dict[str, SlamConfig] = {
    "thesis": SlamConfig(),
    "mission": SlamConfig(localizer=LocalizerConfig(
        motion=MotionConfig(phases=4, directed=True), reset=ResetConfig(threshold=3.0))),
}


@dataclass(frozen=True)
class MissionConfig:
    """What a simulated mission does.

    world: a built-in world name or a world-file path; seed: every random choice; quick:
    small sizes (what the tests use): exploration of the first 4 regions, 2 paths of 6 m,
    1 kidnapping; camera: False for laser-only readings; realism: how hard the simulated
    building is (default: the ``"realistic"`` preset; ``RealismConfig.clean()`` for the
    bare world); exploration, doors, slam, calibration, evaluation: the branches of the tree
    (module docstring).
    """

    world: str = "office"
    seed: int = 0
    quick: bool = False
    camera: bool = True
    realism: RealismConfig = field(default_factory=lambda: REALISM_PRESETS["realistic"])
    exploration: ExplorationConfig = field(default_factory=ExplorationConfig)
    doors: DoorsConfig = field(default_factory=DoorsConfig)
    slam: SlamConfig = field(default_factory=lambda: PRESETS["mission"])
    calibration: CalibrationConfig = field(default_factory=CalibrationConfig)
    evaluation: EvaluationConfig = field(default_factory=EvaluationConfig)

    def __post_init__(self) -> None:
        if isinstance(self.seed, bool) or not isinstance(self.seed, int) or self.seed < 0:
            raise ConfigError(f"seed = {self.seed!r}: must be an integer >= 0")

    def sizes(self) -> tuple[int, float, int, int | None]:
        """(paths, min_path_length m, kidnappings, explored regions) after defaults."""
        e = self.evaluation
        paths = e.paths if e.paths is not None else (2 if self.quick else 10)
        length = e.min_path_length_m or (6.0 if self.quick else 25.0)
        kidnap = e.kidnappings if e.kidnappings is not None else (1 if self.quick else 7)
        regions = e.explore_regions or (4 if self.quick else None)
        return paths, float(length), min(kidnap, paths), regions

    def workers(self) -> int:
        """The processes of the localizer comparison after defaults."""
        if self.evaluation.workers is not None:
            return self.evaluation.workers
        return 1 if self.quick else max(1, min(4, os.cpu_count() or 1))


# --------------------------------------------------------------------------- dict / TOML


def config_to_dict(config: Any) -> dict[str, Any]:
    """The tree as nested plain dicts (None kept), in field order."""
    out = {}
    for f in fields(config):
        value = getattr(config, f.name)
        if is_dataclass(value):
            value = config_to_dict(value)
        elif isinstance(value, Mapping):
            value = dict(value)
        out[f.name] = value
    return out


def _hints(cls) -> dict[str, Any]:
    return typing.get_type_hints(cls)


def _allowed(hint) -> tuple[list[type], bool]:
    """The types a field accepts and whether None is one of them."""
    args = typing.get_args(hint)
    if typing.get_origin(hint) in (typing.Union, types.UnionType):
        kinds = [a for a in args if a is not type(None)]
        return kinds, type(None) in args
    return [hint], False


def _value(hint, value: Any, where: str) -> Any:
    kinds, optional = _allowed(hint)
    if optional and (value is None or value == "none" or (value is False
                     and not any(k is bool for k in kinds))):
        return None
    for kind in kinds:
        if is_dataclass(kind):
            if isinstance(value, kind):
                return value
            if isinstance(value, Mapping):
                return _build(kind, value, where)
            continue
        origin = typing.get_origin(kind) or kind
        if origin is bool and isinstance(value, bool):
            return value
        if origin is int and isinstance(value, int) and not isinstance(value, bool):
            return value
        if origin is float and isinstance(value, (int, float)) and not isinstance(value, bool):
            if not math.isfinite(float(value)):
                raise ConfigError(f"{where} = {value!r}: must be a finite number")
            return float(value)
        if origin is str and isinstance(value, str):
            return value
        if origin in (Mapping, dict) and isinstance(value, Mapping):
            return dict(value)
        if origin is tuple and isinstance(value, list | tuple):
            return tuple(value)
    names = " or ".join(getattr(k, "__name__", str(k)) for k in kinds)
    raise ConfigError(f"{where} = {value!r}: expected {names}{' or none' if optional else ''}")


def _build(cls, raw: Mapping[str, Any], where: str, base: Any = None) -> Any:
    """``cls`` from a mapping of its fields over ``base`` (its defaults when None)."""
    if not isinstance(raw, Mapping):
        raise ConfigError(f"{where or 'the configuration'}: expected a table, got {raw!r}")
    hints = _hints(cls)
    known = {f.name for f in fields(cls) if f.init}
    unknown = sorted(set(raw) - known)
    if unknown:
        prefix = f"{where}." if where else ""
        raise ConfigError(f"unknown configuration key {prefix}{unknown[0]} (the keys of "
                          f"{where or 'the top level'}: {', '.join(sorted(known))})")
    changes = {}
    for key, value in raw.items():
        here = f"{where}.{key}" if where else key
        current = getattr(base, key) if base is not None else None
        if is_dataclass(current) and isinstance(value, Mapping):
            changes[key] = _build(type(current), value, here, current)
        else:
            changes[key] = _value(hints[key], value, here)
    try:
        return replace(base, **changes) if base is not None else cls(**changes)
    except BayesProgError as exc:
        if isinstance(exc, ConfigError):
            raise
        raise ConfigError(f"{where or 'configuration'}: {exc}") from None


def config_from_dict(raw: Mapping[str, Any], base: MissionConfig | None = None,
                     cls: type = MissionConfig) -> Any:
    """A tree from nested mappings over ``base`` (the defaults when None); a ``preset`` key
    at the top level starts from :data:`PRESETS` for the ``slam`` branch, a
    ``realism_preset`` key from :data:`REALISM_PRESETS` for the ``realism`` branch."""
    raw = dict(raw)
    base = base if base is not None else cls()
    preset = raw.pop("preset", None)
    if preset is not None:
        if preset not in PRESETS:
            raise ConfigError(f"unknown preset {preset!r}; choose one of {', '.join(PRESETS)}")
        base = replace(base, slam=PRESETS[preset])
    realism = raw.pop("realism_preset", None)
    if realism is not None:
        if not any(f.name == "realism" for f in fields(base)):
            raise ConfigError(f"unknown configuration key realism_preset for {cls.__name__}")
        if realism not in REALISM_PRESETS:
            raise ConfigError(f"unknown realism_preset {realism!r}; choose one of "
                              f"{', '.join(REALISM_PRESETS)}")
        base = replace(base, realism=REALISM_PRESETS[realism])
    return _build(type(base), raw, "", base)


def load_config(path: str | Path, base: Any = None, cls: type = MissionConfig) -> Any:
    """The configuration in the TOML file ``path`` over ``base`` (the defaults when None);
    a :class:`ConfigError` names the file and the key at fault."""
    path = Path(path)
    try:
        raw = tomllib.loads(path.read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise ConfigError(f"{path}: no such configuration file") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise ConfigError(f"{path}: cannot be read ({exc})") from None
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(f"{path}: not valid TOML ({exc})") from None
    try:
        return config_from_dict(raw, base, cls)
    except ConfigError as exc:
        raise ConfigError(f"{path}: {exc}") from None


def _toml_value(value: Any) -> str:
    if value is None:
        return '"none"'
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, (int, float)):
        return repr(value)
    if isinstance(value, str):
        return '"' + value.replace("\\", "\\\\").replace('"', '\\"') + '"'
    if isinstance(value, (list, tuple)):
        return "[" + ", ".join(_toml_value(v) for v in value) + "]"
    raise ConfigError(f"cannot write {value!r} to TOML")


def config_to_toml(config: Any) -> str:
    """The tree as a TOML document that :func:`load_config` reads back to the same tree."""
    lines: list[str] = []

    def table(prefix: str, values: Mapping[str, Any]) -> None:
        scalars = {k: v for k, v in values.items() if not isinstance(v, Mapping)}
        tables = {k: v for k, v in values.items() if isinstance(v, Mapping)}
        if prefix and (scalars or not tables):
            lines.append(f"\n[{prefix}]")
        for key, value in scalars.items():
            lines.append(f"{key} = {_toml_value(value)}")
        for key, value in tables.items():
            table(f"{prefix}.{key}" if prefix else key, value)

    table("", config_to_dict(config))
    return "\n".join(lines).lstrip("\n") + "\n"
