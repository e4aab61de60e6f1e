"""labquake — laboratory-earthquake simulation and cataloguing.

Subpackages
-----------
labquake.solver       discrete–continuum reference solver (writes run files)
labquake.data_schema  what a run file and a catalogue are, with validators
labquake.catalog      slip-event detection, measurement, families, ObsPy export, synthetic ruptures
labquake.stats        Gutenberg–Richter, completeness, Omori, scaling, friction, damage and wear

Physics reference: Mollon, Aubry & Schubnel, "Laboratory earthquakes simulations –
typical events, fault damage, and gouge production" (the seed paper of this project).
"""

from importlib.metadata import PackageNotFoundError, version

try:
    __version__ = version("labquake")
except PackageNotFoundError:  # running from a source tree that is not installed
    __version__ = "0+unknown"

SCHEMA_VERSION = "1"

__all__ = ["SCHEMA_VERSION", "__version__", "catalog", "data_schema", "solver", "stats"]

_SUBPACKAGES = ("catalog", "data_schema", "solver", "stats")


def __getattr__(name):
    """``labquake.catalog`` etc. without importing them all up front (numba, ObsPy and
    xarray take seconds): each is imported on first use."""
    if name in _SUBPACKAGES:
        import importlib

        return importlib.import_module(f"labquake.{name}")
    raise AttributeError(f"module 'labquake' has no attribute {name!r}")
