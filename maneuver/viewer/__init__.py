"""MeshCat visualization of flexible structures."""
