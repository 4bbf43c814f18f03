"""The pairs' glyphs, drawn once and blitted: endpoint handles, outlined numbers, text outlines.

In pyqtgraph's spirit a handle has a fixed size on screen; building it (and a text path) is slow
in Python, and a drag repaints dozens of them per frame, so each is cached by what it looks like.
"""
from __future__ import annotations

import math

from PySide6.QtCore import QPointF, QRectF, Qt
from PySide6.QtGui import QColor, QFont, QPainter, QPainterPath, QPen, QPixmap

__all__ = ["HANDLE_RADIUS", "handle_pixmap", "label_pixmap", "text_path"]

#: screen px radius of an endpoint handle (1.5 px more when active)
HANDLE_RADIUS = 4.5

_handles: dict[tuple[int, bool, bool], tuple[QPixmap, float]] = {}
_labels: dict[tuple[str, int, bool, int], tuple[QPixmap, QPointF]] = {}
_text_paths: dict[tuple[str, int, bool], QPainterPath] = {}


def handle_pixmap(fill_rgba: int, active: bool, point: bool) -> tuple[QPixmap, float]:
    """An endpoint handle (circle; square with a cross for point pairs) and its half size."""
    key = (fill_rgba, active, point)
    hit = _handles.get(key)
    if hit is None:
        r = HANDLE_RADIUS + (1.5 if active else 0.0)
        half = r + (6.0 if point else 2.0)
        size = int(math.ceil(2 * half))
        pm = QPixmap(size, size)
        pm.fill(Qt.GlobalColor.transparent)
        p = QPainter(pm)
        p.setRenderHint(QPainter.RenderHint.Antialiasing, True)
        c = QPointF(half, half)
        p.setPen(QPen(QColor("white") if active else QColor(0, 0, 0, 200), 1.5))
        p.setBrush(QColor.fromRgba(fill_rgba))
        if point:
            p.drawRect(QRectF(half - r, half - r, 2 * r, 2 * r))
            p.drawLine(QPointF(half - r - 4, half), QPointF(half + r + 4, half))
            p.drawLine(QPointF(half, half - r - 4), QPointF(half, half + r + 4))
        else:
            p.drawEllipse(c, r, r)
        p.end()
        hit = _handles[key] = (pm, half)
    return hit


def label_pixmap(text: str, font: QFont, fill: QColor) -> tuple[QPixmap, QPointF]:
    """A pair number drawn once (outlined text) and its baseline origin inside the pixmap."""
    key = (text, font.pixelSize(), font.bold(), fill.rgba())
    hit = _labels.get(key)
    if hit is None:
        if len(_labels) > 2048:
            _labels.clear()
        path = text_path(text, font)
        box = path.boundingRect().adjusted(-3, -3, 3, 3)
        pm = QPixmap(int(math.ceil(box.width())) + 1, int(math.ceil(box.height())) + 1)
        pm.fill(Qt.GlobalColor.transparent)
        p = QPainter(pm)
        p.setRenderHint(QPainter.RenderHint.Antialiasing, True)
        p.translate(-box.left(), -box.top())
        p.strokePath(path, QPen(QColor(0, 0, 0, 190), 3))
        p.fillPath(path, fill)
        p.end()
        hit = (pm, QPointF(-box.left(), -box.top()))
        _labels[key] = hit
    return hit


def text_path(text: str, font: QFont) -> QPainterPath:
    """The outline of ``text`` at the origin (cached: building text paths is slow)."""
    key = (text, font.pixelSize(), font.bold())
    path = _text_paths.get(key)
    if path is None:
        if len(_text_paths) > 4096:
            _text_paths.clear()
        path = QPainterPath()
        path.addText(QPointF(0, 0), font, text)
        _text_paths[key] = path
    return path
