"""Rendering a warp to pixels, composites, output framing and image evidence on renders."""
