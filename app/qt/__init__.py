"""The app's Qt face: windows, canvases, panels, dialogs, the worker thread."""
