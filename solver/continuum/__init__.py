"""Elastic continuum: graded triangle meshes and explicit plane-strain finite elements."""
