"""Numerical precision of the engine."""

from __future__ import annotations

import jax

__all__ = ["enable_x64"]


def enable_x64(enabled: bool = True) -> None:
    """Switch JAX to 64-bit floats and integers (needed to compare answers to 1e-9).

    Call it before building programs: parameters are stored in the precision in force when
    they are created.
    """
    jax.config.update("jax_enable_x64", bool(enabled))
