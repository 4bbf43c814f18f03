"""Small test photos made on the fly, with writers independent of asapcore.io.photos."""
