"""MeshCat visualization of flexible structures (issue 6)."""
