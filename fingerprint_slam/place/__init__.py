"""Place models: what a reading becomes and how it matches the places of a map (the seam of
the SLAM pipeline), with the thesis's fingerprints of places as the first one."""

from fingerprint_slam.place.fingerprint_model import FingerprintModel, mean_fingerprint
from fingerprint_slam.place.model import (
    NodeSummary,
    PlaceModel,
    Reading,
    calibrate_sharpness,
    describe_all,
    place_models,
    register_place_model,
    resolve_place_model,
)

__all__ = [
    "FingerprintModel",
    "NodeSummary",
    "PlaceModel",
    "Reading",
    "calibrate_sharpness",
    "describe_all",
    "mean_fingerprint",
    "place_models",
    "register_place_model",
    "resolve_place_model",
]
