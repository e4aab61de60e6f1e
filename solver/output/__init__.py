"""Output: the triaxial history's variables, fault stations sampled inside the time loop,
the streaming run-file writer, checkpoints."""

from .datasets import (
    DERIVED_VARIABLES,
    FAULT_ANGLE_DEG,
    HISTORY_VARIABLES,
    SHEAR_MODULUS_MARBLE,
    friction_apparent,
)

__all__ = [
    "DERIVED_VARIABLES",
    "FAULT_ANGLE_DEG",
    "HISTORY_VARIABLES",
    "SHEAR_MODULUS_MARBLE",
    "friction_apparent",
]
