"""Saving and loading topological maps: one JSON file, versioned, validated, written atomically.

Format (``"format": "fingerprint-slam-map"``, ``"version": 1``), one JSON object::

    {
      "format": "fingerprint-slam-map", "version": 1,
      "name": "office", "meta": {...},              # free JSON facts (threshold, source)
      "nodes": [
        {"id": 0, "pose": [x, y, theta],            # metres, metres, radians (odometric)
         "true_pose": [x, y, theta] | null, "label": "office-2" | null,
         "views": 4, "counts": [4, 3, ...] | null,  # one count per feature of "mean"
         "mean": DESCRIPTOR, "members": [DESCRIPTOR, ...]}
      ],
      "edges": [
        {"source": 0, "target": 1, "dx": 1.2, "dy": 0.0, "dtheta": 0.0,
         "length": 1.25, "traversals": 1}
      ]
    }

    DESCRIPTOR = FINGERPRINT = {"symbols": "cvnA...", "angles": [radians...],
                                "uncertainties": [...], "sensors": "lcnc..."}

A map's descriptors are those of its place model, named in ``meta.place_model`` (default
``"fingerprint"``) with its options in ``meta.place_options``: fingerprints as above, any
other model's as its ``to_json`` writes them (:mod:`fingerprint_slam.place.model`).

``sensors`` has one letter per feature: ``l`` laser, ``c`` camera, ``b`` both, ``n`` none.
Fingerprints are kept as their string plus parallel arrays, so a file is readable by eye and
by any JSON tool; floats are written with Python's shortest round-trip repr, so a map
survives save → load exactly.

:func:`load_map` refuses, with a :class:`MapFileError` naming the field (``nodes[3].mean.
angles``), a truncated or non-JSON file, another format or version, a missing or
ill-typed field, arrays of mismatched lengths, values out of range, and edges that refer to
absent nodes.  The file is read with the strict JSON loader of
:mod:`fingerprint_slam.io.strict_json` (UTF-8, no NaN or Infinity, no duplicate keys,
bounded nesting and integer length; errors name the line); a map holds at most
:data:`MAX_NODES` nodes and :data:`MAX_EDGES` edges, a fingerprint at most
:data:`~fingerprint_slam.fingerprint.MAX_FEATURES` features, and every integer fits in 64
bits.  :func:`save_map` builds the whole text first and then replaces the file
atomically, so a failure leaves the previous file as it was.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

from bayesprog.errors import BayesProgError, DataError, FileFormatError, short_repr
from fingerprint_slam.fingerprint import MAX_FEATURES, Feature, Fingerprint
from fingerprint_slam.io.atomic import atomic_write_text
from fingerprint_slam.io.strict_json import finite_number, load_json_file
from fingerprint_slam.slam.topomap import MapEdge, MapNode, TopologicalMap

__all__ = [
    "FORMAT",
    "MAX_EDGES",
    "MAX_NODES",
    "VERSION",
    "MapFileError",
    "fingerprint_from_dict",
    "fingerprint_to_dict",
    "load_map",
    "map_from_dict",
    "map_to_dict",
    "save_map",
]

FORMAT = "fingerprint-slam-map"
VERSION = 1
#: most nodes in one map file
MAX_NODES = 1_000_000
#: most edges in one map file
MAX_EDGES = 10_000_000

_SENSOR_LETTER = {"laser": "l", "camera": "c", "both": "b", "none": "n"}
_LETTER_SENSOR = {v: k for k, v in _SENSOR_LETTER.items()}


class MapFileError(FileFormatError):
    """A map file that cannot be loaded; the message names the file and the field (or, for
    a file that is not strict JSON, the line) at fault."""


# --- writing -------------------------------------------------------------------------


def fingerprint_to_dict(fp: Fingerprint) -> dict[str, Any]:
    """The JSON object of a fingerprint (the inverse of :func:`fingerprint_from_dict`)."""
    return {
        "symbols": fp.symbols,
        "angles": [f.angle for f in fp.features],
        "uncertainties": [f.uncertainty for f in fp.features],
        "sensors": "".join(_SENSOR_LETTER[f.sensor] for f in fp.features),
    }


def _codec(meta: Any, where: str):
    """(encode, decode) of the descriptors of a map whose meta names its place model."""
    name = meta.get("place_model", "fingerprint") if isinstance(meta, dict) else "fingerprint"
    if name == "fingerprint":
        return fingerprint_to_dict, fingerprint_from_dict
    from fingerprint_slam.place.model import resolve_place_model

    options = meta.get("place_options", {})
    if not isinstance(options, dict):
        raise _fail(f"{where}.meta.place_options", f"must be a JSON object, got {options!r}")
    try:
        model = resolve_place_model(str(name), options)
    except BayesProgError as error:
        raise _fail(f"{where}.meta.place_model", str(error)) from None

    def decode(value: Any, field: str):
        try:
            return model.from_json(value, field)
        except MapFileError:
            raise
        except BayesProgError as error:  # the model's own typed error, as a file error
            raise MapFileError(str(error)) from None

    return model.to_json, decode


def map_to_dict(topomap: TopologicalMap) -> dict[str, Any]:
    """The JSON object of ``topomap`` (the inverse of :func:`map_from_dict`)."""
    encode = _codec(topomap.meta, topomap.name)[0]
    nodes = [
        {
            "id": n.id,
            "pose": list(n.pose),
            "true_pose": None if n.true_pose is None else list(n.true_pose),
            "label": n.label,
            "views": n.views,
            "counts": None if n.counts is None else list(n.counts),
            "mean": encode(n.mean),
            "members": [encode(m) for m in n.members],
        }
        for n in topomap.nodes
    ]
    edges = [
        {
            "source": e.source,
            "target": e.target,
            "dx": e.dx,
            "dy": e.dy,
            "dtheta": e.dtheta,
            "length": e.length,
            "traversals": e.traversals,
        }
        for e in topomap.edges
    ]
    return {
        "format": FORMAT,
        "version": VERSION,
        "name": topomap.name,
        "meta": dict(topomap.meta),
        "nodes": nodes,
        "edges": edges,
    }


def save_map(topomap: TopologicalMap, path: str | Path) -> Path:
    """Write ``topomap`` to ``path`` as JSON, atomically (the folder must exist).

    The text is built and checked to load back before anything is written; on any
    failure the file at ``path`` is left as it was.  Returns the path.
    """
    path = Path(path)
    try:
        text = json.dumps(map_to_dict(topomap), indent=1, allow_nan=False) + "\n"
    except (TypeError, ValueError) as error:  # a NaN, inf or non-JSON value in meta
        raise MapFileError(f"{path}: map {topomap.name!r} cannot be written: {error}") from None
    atomic_write_text(path, text)
    return path


# --- reading -------------------------------------------------------------------------


def _fail(where: str, problem: str) -> MapFileError:
    return MapFileError(f"{where}: {problem}", field=where)


def _field(obj: dict, key: str, where: str) -> Any:
    if key not in obj:
        raise _fail(where, f'missing field "{key}"')
    return obj[key]


def _object(value: Any, where: str) -> dict:
    if not isinstance(value, dict):
        raise _fail(where, f"must be a JSON object, got {type(value).__name__}")
    return value


def _list(value: Any, where: str, limit: int | None = None) -> list:
    if not isinstance(value, list):
        raise _fail(where, f"must be a JSON list, got {type(value).__name__}")
    if limit is not None and len(value) > limit:
        raise _fail(where, f"has {len(value):,} entries, above the limit of {limit:,}")
    return value


def _int(value: Any, where: str) -> int:
    if isinstance(value, bool) or not isinstance(value, int) or not -(2**63) <= value < 2**63:
        raise _fail(where, f"must be an integer that fits in 64 bits, got {short_repr(value)}")
    return value


def _number(value: Any, where: str) -> float:
    number = finite_number(value)
    if number is None:
        raise _fail(where, f"must be a finite number, got {short_repr(value)}")
    return number


def _numbers(value: Any, where: str, length: int | None = None) -> list[float]:
    items = _list(value, where)
    if length is not None and len(items) != length:
        raise _fail(where, f"has {len(items)} entries, expected {length}")
    return [_number(v, f"{where}[{k}]") for k, v in enumerate(items)]


def fingerprint_from_dict(value: Any, where: str) -> Fingerprint:
    """The fingerprint of a JSON object; :class:`MapFileError` naming ``where``."""
    obj = _object(value, where)
    symbols = _field(obj, "symbols", where)
    if not isinstance(symbols, str) or not symbols:
        raise _fail(f"{where}.symbols", f"must be a non-empty string, got {short_repr(symbols)}")
    n = len(symbols)
    if n > MAX_FEATURES:
        raise _fail(f"{where}.symbols", f"has {n} features, above the limit of {MAX_FEATURES}")
    angles = _numbers(_field(obj, "angles", where), f"{where}.angles", n)
    uncertainties = _numbers(_field(obj, "uncertainties", where), f"{where}.uncertainties", n)
    sensors = _field(obj, "sensors", where)
    if not isinstance(sensors, str) or len(sensors) != n:
        raise _fail(
            f"{where}.sensors", f"must be a string of {n} sensor letters, got {short_repr(sensors)}"
        )
    features = []
    for k in range(n):
        if sensors[k] not in _LETTER_SENSOR:
            raise _fail(
                f"{where}.sensors[{k}]", f"unknown sensor letter {sensors[k]!r} (one of l, c, b, n)"
            )
        try:
            features.append(
                Feature(symbols[k], angles[k], uncertainties[k], _LETTER_SENSOR[sensors[k]])
            )
        except BayesProgError as error:
            raise _fail(f"{where} feature {k}", str(error)) from None
    return Fingerprint(tuple(features))


def _node(value: Any, where: str, decode=fingerprint_from_dict) -> MapNode:
    obj = _object(value, where)
    mean = decode(_field(obj, "mean", where), f"{where}.mean")
    members = [
        decode(m, f"{where}.members[{k}]")
        for k, m in enumerate(_list(_field(obj, "members", where), f"{where}.members"))
    ]
    views = _int(_field(obj, "views", where), f"{where}.views")
    raw_counts = _field(obj, "counts", where)
    counts = None if raw_counts is None else [
        _int(c, f"{where}.counts[{k}]")
        for k, c in enumerate(_list(raw_counts, f"{where}.counts"))
    ]
    true_pose = _field(obj, "true_pose", where)
    label = _field(obj, "label", where)
    if label is not None and not isinstance(label, str):
        raise _fail(f"{where}.label", f"must be a string or null, got {short_repr(label)}")
    try:
        return MapNode(
            id=_int(_field(obj, "id", where), f"{where}.id"),
            mean=mean,
            members=tuple(members),
            counts=None if counts is None else tuple(counts),
            views=views,
            pose=tuple(_numbers(_field(obj, "pose", where), f"{where}.pose", 3)),
            true_pose=None
            if true_pose is None
            else tuple(_numbers(true_pose, f"{where}.true_pose", 3)),
            label=label,
        )
    except DataError as error:
        raise _fail(where, str(error)) from None


def _edge(value: Any, where: str) -> MapEdge:
    obj = _object(value, where)
    try:
        return MapEdge(
            source=_int(_field(obj, "source", where), f"{where}.source"),
            target=_int(_field(obj, "target", where), f"{where}.target"),
            dx=_number(_field(obj, "dx", where), f"{where}.dx"),
            dy=_number(_field(obj, "dy", where), f"{where}.dy"),
            dtheta=_number(_field(obj, "dtheta", where), f"{where}.dtheta"),
            length=_number(_field(obj, "length", where), f"{where}.length"),
            traversals=_int(_field(obj, "traversals", where), f"{where}.traversals"),
        )
    except MapFileError:
        raise
    except DataError as error:
        raise _fail(where, str(error)) from None


def map_from_dict(raw: Any, origin: str = "map") -> TopologicalMap:
    """A :class:`TopologicalMap` from its decoded JSON object; raises MapFileError."""
    obj = _object(raw, origin)
    fmt = _field(obj, "format", origin)
    if fmt != FORMAT:
        raise _fail(f"{origin}.format", f'must be "{FORMAT}", got {short_repr(fmt)}')
    version = _field(obj, "version", origin)
    if version != VERSION:
        raise _fail(
            f"{origin}.version",
            f"this reader knows version {VERSION}, the file has version {short_repr(version)}",
        )
    name = _field(obj, "name", origin)
    if not isinstance(name, str):
        raise _fail(f"{origin}.name", f"must be a string, got {short_repr(name)}")
    meta = _object(_field(obj, "meta", origin), f"{origin}.meta")
    decode = _codec(meta, origin)[1]
    raw_nodes = _list(_field(obj, "nodes", origin), "nodes", MAX_NODES)
    nodes = [_node(n, f"nodes[{k}]", decode) for k, n in enumerate(raw_nodes)]
    raw_edges = _list(_field(obj, "edges", origin), "edges", MAX_EDGES)
    edges = [_edge(e, f"edges[{k}]") for k, e in enumerate(raw_edges)]
    try:
        return TopologicalMap(tuple(nodes), tuple(edges), name, meta)
    except DataError as error:
        raise _fail(origin, str(error)) from None


def load_map(path: str | Path) -> TopologicalMap:
    """The map saved in ``path`` by :func:`save_map`.

    Raises :class:`MapFileError` (naming the file and the field) for a damaged file and
    FileNotFoundError for a missing one.  Nothing is written.
    """
    path = Path(path)
    raw = load_json_file(path, error=MapFileError)
    try:
        return map_from_dict(raw, origin=str(path))
    except MapFileError as error:
        message = str(error)
        prefix = "" if message.startswith(str(path)) else f"{path}: "
        raise MapFileError(prefix + message, source=str(path), field=error.field) from None
