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
# package-dir maps into labquake only at install.  A finder of those four names (and only
# them: the rest of the checkout stays out of the package) finds them there, after every
# other finder (an editable install's maps them itself), so that `pip install .` followed
# by `python -c "import labquake.stats"` works in the checkout.
_HERE = os.path.dirname(os.path.abspath(__file__))
_ROOT = os.path.dirname(_HERE)


class _CheckoutParts:
    """``labquake.<part>`` from ``<checkout>/<part>/`` (a meta-path finder)."""

    @staticmethod
    def find_spec(fullname, path=None, target=None):
        part = fullname[len("labquake."):] if fullname.startswith("labquake.") else None
        if part not in _SUBPACKAGES:
            return None
        import importlib.util

        folder = os.path.join(_ROOT, part)
        return importlib.util.spec_from_file_location(
            fullname, os.path.join(folder, "__init__.py"), submodule_search_locations=[folder]
        )


if not os.path.isdir(os.path.join(_HERE, "solver")) and os.path.isfile(
    os.path.join(_ROOT, "pyproject.toml")
) and all(os.path.isfile(os.path.join(_ROOT, part, "__init__.py")) for part in _SUBPACKAGES):
    import sys as _sys

    if not any(isinstance(f, _CheckoutParts) for f in _sys.meta_path):
        _sys.meta_path.append(_CheckoutParts())


def __getattr__(name):
    """``labquake.catalog`` etc. without importing them all up front (numba, ObsPy and
    xarray take seconds): each is imported on first use."""
    if name in _SUBPACKAGES:
        import importlib

        return importlib.import_module(f"labquake.{name}")
    raise AttributeError(f"module 'labquake' has no attribute {name!r}")
