"""Mesh preparation and spectral geometry: pure functions on arrays."""
