"""Warp values (the grid warp) and the checks made on them before use."""
