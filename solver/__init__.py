"""Reference discrete solver: rigid polygonal grains bonded by a cohesive-zone law.

Public API (contract v1): :class:`CZMParams`, :func:`czm_response`, :func:`load_scene`,
:func:`simulate`, :func:`resume`.  See ``docs/solver.md``.
"""

from typing import TYPE_CHECKING

from labquake._lazy import attach

if TYPE_CHECKING:  # the exports, imported on first use (labquake/_lazy.py)
    from .contact.czm import CZMParams, czm_response
    from .drivers.simulate import resume, simulate
    from .scenes import Scene, load_scene

__getattr__, __dir__, __all__ = attach(__name__, __file__)
