"""Where compiled kernels are cached: a user cache folder, never the installed package.

numba's ``cache=True`` writes next to the module's source by default; installed into
site-packages, that leaves ``__pycache__`` folders that outlive an uninstall, and a later
editable install of the same package is hidden behind them.  Unless the user chose a
folder (``NUMBA_CACHE_DIR``), kernels are cached under ``$XDG_CACHE_HOME`` (default
``~/.cache``) in ``fingerprint-slam/numba``.
"""

from __future__ import annotations

import os
import sys
from pathlib import Path

__all__ = ["kernel_cache_dir"]


def kernel_cache_dir() -> Path:
    """The folder numba caches this project's compiled kernels in."""
    chosen = os.environ.get("NUMBA_CACHE_DIR")
    if chosen:
        return Path(chosen)
    base = os.environ.get("XDG_CACHE_HOME") or os.path.join(os.path.expanduser("~"), ".cache")
    return Path(base) / "fingerprint-slam" / "numba"


def _configure() -> None:
    folder = str(kernel_cache_dir())
    os.environ.setdefault("NUMBA_CACHE_DIR", folder)
    numba = sys.modules.get("numba")
    if numba is not None and not getattr(numba.config, "CACHE_DIR", ""):
        # numba was imported first and read its configuration already
        numba.config.CACHE_DIR = folder


_configure()
