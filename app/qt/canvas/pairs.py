"""The pair layer of one view: segments, handles and numbers in matching colours; residuals."""
from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from typing import TYPE_CHECKING

import numpy as np
from PySide6.QtCore import QPointF, Qt
from PySide6.QtGui import QColor, QFont, QPainter, QPen, QPixmap, QPolygonF, QTransform
from PySide6.QtWidgets import QStyleOptionGraphicsItem, QWidget

from asapcore import LinePair, PointPair
from asapcore.io.session import Session
from asapcore.methods.transform import Transform
from asapcore.transforms.grid_warp import Warp

from ...model import edits
from .drawing import KIND_MARK, pair_colour
from .handles import handle_pixmap, label_pixmap, text_path
from .model_item import ModelItem

if TYPE_CHECKING:
    from .photo_view import PhotoView

__all__ = ["PairsItem"]

Pair = LinePair | PointPair
#: scene point -> device point under the painter's transform
ToDevice = Callable[[Sequence[float]], QPointF]


class PairsItem(ModelItem):
    """All pairs of one side, drawn in device coordinates (constant size on screen).

    Pairs that are not being edited are drawn once into a layer at screen resolution and
    blitted afterwards: during a drag only the dragged pair is drawn again, which keeps the GUI
    thread's Python work (and its hold on the GIL, which the solver needs) small.
    """

    def __init__(self, view: PhotoView):
        super().__init__(view)
        self._layer: QPixmap | None = None
        self._layer_key: tuple | None = None

    def paint(self, painter: QPainter, option: QStyleOptionGraphicsItem | None, widget: QWidget | None = None) -> None:
        model = self.view.model
        session: Session | None = model.session
        if session is None:
            return
        side = self.view.side
        T: QTransform = painter.transform()
        painter.save()
        painter.resetTransform()
        painter.setRenderHint(QPainter.RenderHint.Antialiasing, True)
        font = QFont(painter.font())
        font.setPixelSize(12)
        font.setBold(True)
        painter.setFont(font)
        sel = model.selection
        error_ids = model.result.conflict_ids if model.result is not None else set()
        warp: Transform | Warp | None = model.warp
        opts = self.view.options

        def dev(p: Sequence[float]) -> QPointF:
            return T.map(QPointF(float(p[0]), float(p[1])))

        if side == "reference" and opts.show_residuals and warp is not None:
            self._paint_residuals(painter, dev, session, warp)

        pens: dict[tuple[int, float, Qt.PenStyle], QPen] = {}

        def pen(rgba: int, width: float, style: Qt.PenStyle = Qt.PenStyle.SolidLine) -> QPen:
            key = (rgba, width, style)
            p = pens.get(key)
            if p is None:
                p = pens[key] = QPen(QColor.fromRgba(rgba), width, style, Qt.PenCapStyle.RoundCap)
            return p

        def draw(target: QPainter, pair: Pair) -> None:
            colour = pair_colour(pair.id)
            pts = edits.pair_points(pair, side)
            ghost = False
            if pts is None and side == "reference" and warp is not None and isinstance(pair, LinePair):
                pts = [tuple(p) for p in np.asarray(warp(np.asarray(pair.moving, dtype=float)))]
                ghost = True  # where a direction line's moving segment lands: shown, not edited
            if pts is None:
                return
            selected = sel is not None and sel.pair_id == pair.id
            dpts = [dev(p) for p in pts]
            if len(dpts) == 2:
                if selected:
                    target.setPen(pen(0xDCFFFFFF, 6.0))
                    target.drawLine(dpts[0], dpts[1])
                rgba = colour.rgba() if pair.enabled else (colour.rgba() & 0x00FFFFFF) | (120 << 24)
                style = Qt.PenStyle.DashLine if (not pair.enabled or ghost) else Qt.PenStyle.SolidLine
                target.setPen(pen(rgba, 2.5 if selected else 2.0, style))
                target.drawLine(dpts[0], dpts[1])
            if pair.id in error_ids:
                target.setPen(pen(0xFFFF0000, 2.0, Qt.PenStyle.DotLine))
                target.setBrush(Qt.BrushStyle.NoBrush)
                for d in dpts:
                    target.drawEllipse(d, 11, 11)
            if not ghost:
                fill = colour.rgba() if pair.enabled else 0xFF808080
                for k, d in enumerate(dpts):
                    active = selected and sel.side == side and sel.part in (k, None)
                    pm, half = handle_pixmap(fill, active, isinstance(pair, PointPair))
                    target.drawPixmap(QPointF(d.x() - half, d.y() - half), pm)
            label = str(pair.id)
            if isinstance(pair, LinePair) and KIND_MARK.get(pair.kind):
                label += " " + KIND_MARK[pair.kind]
            anchor = dpts[0]
            if len(dpts) == 2:
                # put the number beside the first endpoint, away from the segment
                dx, dy = dpts[0].x() - dpts[1].x(), dpts[0].y() - dpts[1].y()
                n = math.hypot(dx, dy) or 1.0
                anchor = QPointF(dpts[0].x() + 12 * dx / n - 6, dpts[0].y() + 12 * dy / n + 5)
            else:
                anchor = QPointF(anchor.x() + 8, anchor.y() - 8)
            pm, origin = label_pixmap(label, font, QColor("white") if selected else colour)
            target.drawPixmap(QPointF(anchor.x() - origin.x(), anchor.y() - origin.y()), pm)

        active_ids = {sel.pair_id} if sel is not None else set()
        drag = self.view.controller.drag
        if drag is not None and drag["kind"] == "endpoint":  # the endpoints a shared endpoint's drag carries
            active_ids |= {pid for pid, _ in drag["carry"]}
        live: list[Pair] = []
        still: list[Pair] = []
        for p in edits.all_pairs(session):  # drawn live: the edited pairs, pairs in error, ghosts that follow the warp
            edited = p.id in active_ids or p.id in error_ids or edits.pair_points(p, side) is None
            (live if edited else still).append(p)
        vp = self.view.viewport()
        ratio = vp.devicePixelRatioF()
        key = (T.m11(), T.m12(), T.m21(), T.m22(), T.dx(), T.dy(), vp.width(), vp.height(), ratio, tuple(still))
        if self._layer is None or key != self._layer_key:
            layer = QPixmap(max(1, int(vp.width() * ratio)), max(1, int(vp.height() * ratio)))
            layer.setDevicePixelRatio(ratio)
            layer.fill(Qt.GlobalColor.transparent)
            lp = QPainter(layer)
            lp.setRenderHint(QPainter.RenderHint.Antialiasing, True)
            lp.setFont(font)
            for pair in still:
                draw(lp, pair)
            lp.end()
            self._layer, self._layer_key = layer, key
        painter.drawPixmap(QPointF(0, 0), self._layer)
        for pair in live:
            draw(painter, pair)
        marker = self.view.controller.snap_marker
        if marker is not None:
            d = dev(marker[0])
            painter.setPen(QPen(QColor("#ffff00"), 2))
            painter.setBrush(Qt.BrushStyle.NoBrush)
            painter.drawEllipse(d, 9, 9)
        painter.restore()

    def _paint_residuals(self, painter: QPainter, dev: ToDevice, session: Session, warp: Transform | Warp) -> None:
        """Where each enabled pair's moving side lands (dotted), its misses (red) and the figures."""
        residuals = warp.residuals
        small = QFont(painter.font())
        small.setPixelSize(11)
        small.setBold(False)
        for pair in edits.all_pairs(session):
            if not pair.enabled:
                continue
            colour = pair_colour(pair.id)
            ref: Sequence[Sequence[float]] | None
            if isinstance(pair, LinePair):
                t = np.linspace(0.0, 1.0, 24)[:, None]
                a, b = np.asarray(pair.moving, dtype=float)
                img = warp(a[None] * (1 - t) + b[None] * t)
                painter.setPen(QPen(colour.lighter(140), 1.2, Qt.PenStyle.DotLine))
                painter.drawPolyline(QPolygonF([dev(p) for p in img]))
                ends = img[[0, -1]]
                ref = pair.reference if pair.kind in ("flexible", "linear") else None
            else:
                ends = warp(np.asarray([pair.moving], dtype=float))
                ref = (pair.reference,)
            if ref is not None:
                painter.setPen(QPen(QColor(255, 60, 60), 1.2))
                for e, r in zip(ends, ref):
                    painter.drawLine(dev(e), dev(r))
            agreed = self.view.model.agreement.get(pair.id)
            if agreed is not None and agreed.measured and agreed.confidence >= 0.15 and isinstance(pair, LinePair):
                # the image evidence: how far the warped edge lies from the vintage one
                seg = np.asarray(pair.reference if pair.reference is not None else ends, dtype=float)
                mid = dev(seg.mean(axis=0))
                painter.setFont(small)
                text = f"\u27c2 {agreed.offset:+.1f} px {round(100 * agreed.confidence)}%"
                path = text_path(text, small).translated(QPointF(mid.x() + 6, mid.y() - 6))
                painter.strokePath(path, QPen(QColor(0, 0, 0, 200), 3))
                good = abs(agreed.offset) < 1.0 or agreed.confidence < 0.4
                painter.fillPath(path, QColor(170, 230, 170) if good else QColor(255, 170, 70))
            value = residuals.get(pair.id)
            if value is not None and value >= 0.05:  # hard constraints hold to ~0: say only what misses
                mid = dev(np.mean(ends, axis=0))
                painter.setFont(small)
                text = f"{value:.2f} px"
                path = text_path(text, small).translated(QPointF(mid.x() + 6, mid.y() + 14))
                painter.strokePath(path, QPen(QColor(0, 0, 0, 200), 3))
                painter.fillPath(path, QColor(255, 230, 120))
