"""Import every module of the three packages from outside the repository and check that
they come from the editable checkout given as the first argument."""

from __future__ import annotations

import importlib
import pkgutil
import sys
from pathlib import Path

repo = Path(sys.argv[1]).resolve()
count = 0
for name in ("bayesprog", "programs", "fingerprint_slam"):
    package = importlib.import_module(name)
    origin = Path(package.__file__).resolve()
    if repo not in origin.parents:
        raise SystemExit(f"{name} imported from {origin}, not from the checkout {repo}")
    for module in pkgutil.walk_packages(package.__path__, f"{name}."):
        if module.name.endswith(".__main__"):  # a script, not a module to import
            continue
        importlib.import_module(module.name)
        count += 1
print(f"imported {count} modules from {repo}")
