"""Reading real robot logs (CARMEN) and writing files atomically."""

from fingerprint_slam.io.atomic import atomic_write_bytes, atomic_write_text
from fingerprint_slam.io.carmen import (
    CarmenFormatError,
    CarmenOdometry,
    carmen_records,
    read_carmen_scans,
)

__all__ = [
    "CarmenFormatError",
    "CarmenOdometry",
    "atomic_write_bytes",
    "atomic_write_text",
    "carmen_records",
    "read_carmen_scans",
]
