"""Correspondence quality: normalised geodesic error and accuracy curves."""
