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

import os
from importlib.metadata import PackageNotFoundError, version

try:
    __version__ = version("labquake")
except PackageNotFoundError:  # running from a source tree that is not installed
    __version__ = "0+unknown"

SCHEMA_VERSION = "1"

__all__ = ["SCHEMA_VERSION", "__version__", "catalog", "data_schema", "solver", "stats"]

_SUBPACKAGES = ("catalog", "data_schema", "solver", "stats")

# Python started in a source checkout (its root the working folder) finds this folder before
# the installed package; the four parts are then its siblings, which pyproject.toml's
# package-dir maps into labquake only at install.  They are looked for there too, so that
# `pip install .` followed by `python -c "import labquake.stats"` works in the checkout.
_HERE = os.path.dirname(os.path.abspath(__file__))
_ROOT = os.path.dirname(_HERE)
if not os.path.isdir(os.path.join(_HERE, "solver")) and os.path.isfile(
    os.path.join(_ROOT, "pyproject.toml")
) and all(os.path.isfile(os.path.join(_ROOT, part, "__init__.py")) for part in _SUBPACKAGES):
    __path__.append(_ROOT)


def __getattr__(name):
    """``labquake.catalog`` etc. without importing them all up front (numba, ObsPy and
    xarray take seconds): each is imported on first use."""
    if name in _SUBPACKAGES:
        import importlib

        return importlib.import_module(f"labquake.{name}")
    raise AttributeError(f"module 'labquake' has no attribute {name!r}")
