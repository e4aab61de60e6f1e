"""Contacts between bodies: the cohesive-zone law, the node-to-segment kernels (broad phase,
narrow phase, laws, force scatter to vertices) and the fixed-capacity contact history.

Modules: :mod:`.czm` (``CZMParams``, ``czm_response``), :mod:`._czm_kernels`, :mod:`._kernels`,
:mod:`.history` (``ContactHistory``, ``rebuild_contacts``), :mod:`.reference` (slow references
of the force assembly, for tests).
"""
