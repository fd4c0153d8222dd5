"""File formats at the edge: target lists, result arrays."""
