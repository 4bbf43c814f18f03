"""Meshes and their energies: per-cell matrices, the sparse assembly, square grids."""
