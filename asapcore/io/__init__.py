"""Files: photos (pixels and metadata), sessions, the one output guard, temporary files."""
