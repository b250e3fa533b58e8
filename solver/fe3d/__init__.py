"""Three-dimensional discretisation of prismatic die-compacted parts."""
