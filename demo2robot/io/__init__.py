"""Reading and writing files: meshes here; recordings (MCAP) in a later stage."""
