"""Interoperability with other libraries (imported lazily where they are heavy)."""

from bayesprog.interop.pgmpy import from_pgmpy, read_bif, to_pgmpy

__all__ = ["from_pgmpy", "read_bif", "to_pgmpy"]
