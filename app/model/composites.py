"""Composites for export: the kinds the dialog offers.

The picture itself is made by :func:`asapcore.io.export.write_composite` (through
:func:`app.model.exporting.run_export`), the path ``rephoto composite`` takes.
"""
from __future__ import annotations

from asapcore.rendering import composite as _core

__all__ = ["COMPOSITES"]

#: composite kinds, in menu order ("checker" is the checkerboard)
COMPOSITES = tuple(_core.MODES)
