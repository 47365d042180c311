"""Synthetic DenseCorr3D-style categories: implicit part models, semantic groups, textures, splits."""
