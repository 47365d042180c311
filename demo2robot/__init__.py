"""demo2robot: one RGB-D demo -> robot execution on a different object, via DenseMatcher."""

__version__ = "0.1.0"
