"""The experiments: assemblies of the physics parts with their boundary conditions and
measurements, each a *run* class that the stage driver advances.

Each run class registers its scene kind where it is defined (``@register_run(kind,
fault=...)``, ``_registry.py``); importing this package imports every experiment, so
``RUNS`` is then the one table of scene kinds that have an experiment: a scene of kind
``k`` (:mod:`labquake.solver.scenes`) is built by ``RUNS[k]``.  ``FAULT_KINDS`` are the
kinds whose runs have a fault (driven by ``labquake.solver.drivers.fault``).  The triaxial
run takes its scene; the fault runs (sawcut, shear) take the scene's spec
(``scene.spec()``).
"""

from ._registry import FAULT_KINDS, RUNS, register_run
from .sawcut import SawcutRun, SawcutSpec
from .shear import ShearRun, ShearSpec
from .triaxial import TriaxialRun

__all__ = [
    "FAULT_KINDS",
    "RUNS",
    "SawcutRun",
    "SawcutSpec",
    "ShearRun",
    "ShearSpec",
    "TriaxialRun",
    "register_run",
]
