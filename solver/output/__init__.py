"""Output: run-file datasets, fault stations sampled inside the time loop, the streaming
run-file writer."""

from .datasets import (
    DERIVED_VARIABLES,
    FAULT_ANGLE_DEG,
    HISTORY_VARIABLES,
    SHEAR_MODULUS_MARBLE,
    friction_apparent,
    grains_dataset,
    history_dataset,
    root_dataset,
    write_triaxial_run,
)

__all__ = [
    "DERIVED_VARIABLES",
    "FAULT_ANGLE_DEG",
    "HISTORY_VARIABLES",
    "SHEAR_MODULUS_MARBLE",
    "friction_apparent",
    "grains_dataset",
    "history_dataset",
    "root_dataset",
    "write_triaxial_run",
]
