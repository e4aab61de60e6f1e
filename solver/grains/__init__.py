"""Grain geometry: seeded conformal polygonal tessellations and polygon mass properties."""
