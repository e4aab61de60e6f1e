"""Slip events on a fault: detection, measurement, families, ObsPy export, synthetic ruptures.

- :func:`detect_events` — space–time detection and measurement (``detect.py``)
- :func:`catalogue_run` — the one catalogue step of a run: its loading stage, thresholds
  from the loading velocity and the noise floor (:func:`noise_floor`), events of a few
  samples and stations, families (``catalogue.py``, ``noise.py``); :func:`catalogue_flags`
  counts the estimates a reader must be told about (negative energies, stress increases,
  truncated events)
- :func:`cluster_events`, :func:`window_clusters` — foreshock–mainshock–aftershock families
  (``cluster.py``)
- :func:`to_obspy`, :func:`from_obspy`, :func:`write_quakeml`, :func:`read_quakeml` — ObsPy
  catalogues and QuakeML (``quakeml.py``); :func:`rewrite_invalid_ids` makes ids that QuakeML
  refuses valid (:class:`QuakeMLValidityError`)
- :mod:`~labquake.catalog.synthetic` — synthetic ruptures on a sampled fault with ground truth;
  :mod:`~labquake.catalog.sequences` — synthetic family sequences at the table level
"""

from typing import TYPE_CHECKING

from labquake._lazy import attach

if TYPE_CHECKING:  # the exports, imported on first use (labquake/_lazy.py)
    from . import sequences, synthetic
    from .catalogue import (
        DETECTION_DEFAULTS,
        DetectionDefaults,
        catalogue_flags,
        catalogue_run,
        describe_flags,
        loading_start,
        plan_detection,
    )
    from .cluster import cluster_events, nearest_neighbours, nearest_neighbours_map, window_clusters
    from .detect import (
        DetectOptions,
        detect_events,
        moment_magnitude,
        p_wave_speed,
        rupture_velocity_interval,
    )
    from .noise import NoiseFloor, noise_floor
    from .quakeml import (
        QuakeMLValidityError,
        from_obspy,
        read_quakeml,
        read_quakeml_catalog,
        rewrite_invalid_ids,
        to_obspy,
        write_quakeml,
    )

__getattr__, __dir__, __all__ = attach(__name__, __file__)
