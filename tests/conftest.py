"""Suite-wide test settings.

x64 is switched on for the whole suite so that oracle comparisons can hold to 1e-9; the
library itself works in both precisions.  ``shared_file`` resolves a file of
``../shared/data`` and skips, with the reason, when a user's checkout has no ``../shared``.
"""

from __future__ import annotations

from pathlib import Path

import jax
import pytest

jax.config.update("jax_enable_x64", True)

SHARED_DATA = Path(__file__).resolve().parent.parent.parent / "shared" / "data"


def shared_path(relative: str) -> Path:
    """The path of ``../shared/data/<relative>``; skips the calling test when it is absent."""
    path = SHARED_DATA / relative
    if not path.exists():
        pytest.skip(f"data file {path} is absent (../shared/data is not beside this checkout)")
    return path


@pytest.fixture
def shared_file():
    """Fixture form of :func:`shared_path`: ``shared_file("bif/asia.bif")``."""
    return shared_path
