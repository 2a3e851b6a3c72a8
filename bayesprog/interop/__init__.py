"""Interoperability with other formats and libraries.

``read_bif`` / ``parse_bif`` (:mod:`bayesprog.interop.bif`) read BIF files without pgmpy;
``from_pgmpy`` / ``to_pgmpy`` (:mod:`bayesprog.interop.pgmpy`) convert pgmpy networks.  The
modules are imported on first use, so importing this package costs nothing.
"""

from __future__ import annotations

import importlib
from typing import Any

__all__ = ["BifFormatError", "from_pgmpy", "parse_bif", "read_bif", "to_pgmpy"]

_WHERE = {
    "BifFormatError": "bayesprog.interop.bif",
    "parse_bif": "bayesprog.interop.bif",
    "read_bif": "bayesprog.interop.bif",
    "from_pgmpy": "bayesprog.interop.pgmpy",
    "to_pgmpy": "bayesprog.interop.pgmpy",
}


def __getattr__(name: str) -> Any:
    module = _WHERE.get(name)
    if module is None:
        raise AttributeError(f"module 'bayesprog.interop' has no attribute {name!r}")
    value = getattr(importlib.import_module(module), name)
    globals()[name] = value
    return value


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(__all__))
