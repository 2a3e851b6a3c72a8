"""``python -m fingerprint_slam.sim [--out DIR]``: write the built-in worlds' JSON files."""

from fingerprint_slam.sim.generate import main

main()
