"""The single-photo perspective mode: line finding, upright homographies, the correction."""
