"""Slip events on a fault: detection, measurement, families, ObsPy export, synthetic ruptures."""

from . import synthetic
from .detect import DetectOptions, detect_events, moment_magnitude

__all__ = ["DetectOptions", "detect_events", "moment_magnitude", "synthetic"]
