"""Dense correspondence between two meshes: functional maps, point-wise maps, the matcher pipeline."""
