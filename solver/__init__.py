"""Reference discrete solver: rigid polygonal grains bonded by a cohesive-zone law.

Public API (contract v1): :class:`CZMParams`, :func:`czm_response`, :func:`load_scene`,
:func:`simulate`.
"""

from .czm import CZMParams, czm_response

__all__ = ["CZMParams", "czm_response"]
