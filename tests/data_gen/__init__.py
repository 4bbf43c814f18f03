"""Small test photos made on the fly, with writers independent of asapcore.photo_io."""
