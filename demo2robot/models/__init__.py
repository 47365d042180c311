"""Shipped refiner checkpoints (refiner-<backbone>.pt), made by `demo2robot train` (see README)."""
