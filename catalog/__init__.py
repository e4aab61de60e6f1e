"""Slip events on a fault: detection, measurement, families, ObsPy export, synthetic ruptures.

- :func:`detect_events` — space–time detection and measurement (``detect.py``)
- :func:`cluster_events`, :func:`window_clusters` — foreshock–mainshock–aftershock families
  (``cluster.py``)
- :func:`to_obspy`, :func:`from_obspy`, :func:`write_quakeml`, :func:`read_quakeml` — ObsPy
  catalogues and QuakeML (``quakeml.py``)
- :mod:`~labquake.catalog.synthetic` — synthetic ruptures on a sampled fault with ground truth;
  :mod:`~labquake.catalog.sequences` — synthetic family sequences at the table level
"""

from . import sequences, synthetic
from .cluster import cluster_events, nearest_neighbours, window_clusters
from .detect import DetectOptions, detect_events, moment_magnitude
from .quakeml import from_obspy, read_quakeml, read_quakeml_catalog, to_obspy, write_quakeml

__all__ = [
    "DetectOptions",
    "cluster_events",
    "detect_events",
    "from_obspy",
    "moment_magnitude",
    "nearest_neighbours",
    "read_quakeml",
    "read_quakeml_catalog",
    "sequences",
    "synthetic",
    "to_obspy",
    "window_clusters",
    "write_quakeml",
]
