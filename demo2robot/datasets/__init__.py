"""Shapes the project generates itself: sample pairs for demos and tests, later the benchmark categories."""
