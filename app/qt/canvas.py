"""The two photo views: a QGraphicsView per photo whose items draw what the model holds.

Scene coordinates are image pixel coordinates (pixel centres at integers, the photo covering
``[-0.5, w - 0.5] x [-0.5, h - 0.5]``).  Handles, labels and lines are drawn at a constant size
on screen by painting them in device coordinates.  Mouse events go to
:class:`app.model.interaction.CanvasController`, which edits the session through the model.
"""
from __future__ import annotations

import math
import time
import zlib

import numpy as np
from PySide6.QtCore import QEvent, QPointF, QRect, QRectF, Qt, QTimer, Signal
from PySide6.QtGui import (
    QColor,
    QFont,
    QImage,
    QPainter,
    QPainterPath,
    QPen,
    QPixmap,
    QPolygonF,
    QTransform,
)
from PySide6.QtWidgets import QFrame, QGraphicsItem, QGraphicsPixmapItem, QGraphicsScene, QGraphicsView, QWidget

from asapcore import LinePair, PointPair

from ..model import edits
from ..model.interaction import CanvasController, Pointer
from ..model.model import SessionModel, ViewOptions

__all__ = ["PhotoView", "pair_colour", "PALETTE", "array_to_qimage"]

PALETTE = [
    "#e6194b", "#3cb44b", "#4363d8", "#f58231", "#911eb4", "#42d4f4", "#f032e6", "#bfef45",
    "#fabed4", "#469990", "#ffe119", "#9a6324", "#800000", "#aaffc3", "#808000", "#000075",
]
KIND_MARK = {"flexible": "", "linear": "L", "vertical": "V", "horizontal": "H", "angle": "\u2220", "on-line": "\u2194"}


def pair_colour(pair_id) -> QColor:
    if isinstance(pair_id, int):
        return QColor(PALETTE[(pair_id - 1) % len(PALETTE)])
    return QColor(PALETTE[zlib.crc32(str(pair_id).encode()) % len(PALETTE)])  # stable between runs


def array_to_qimage(arr: np.ndarray) -> QImage:
    """A deep-copied QImage of an (h, w, 3) uint8 RGB or (h, w) uint8 grey array."""
    a = np.ascontiguousarray(arr)
    if a.ndim == 2:
        img = QImage(a.data, a.shape[1], a.shape[0], a.strides[0], QImage.Format.Format_Grayscale8)
    else:
        img = QImage(a.data, a.shape[1], a.shape[0], a.strides[0], QImage.Format.Format_RGB888)
    return img.copy()


def _photo_rect(photo) -> QRectF:
    return QRectF(-0.5, -0.5, photo.width, photo.height)


class _ModelItem(QGraphicsItem):
    """Base of items that paint from the model; their bounds are the photo plus a margin."""

    def __init__(self, view: PhotoView):
        super().__init__()
        self.view = view
        self._rect = QRectF(0, 0, 1, 1)

    def set_bounds(self, rect: QRectF) -> None:
        if rect != self._rect:
            self.prepareGeometryChange()
            self._rect = QRectF(rect)

    def boundingRect(self) -> QRectF:
        return self._rect


class OverlayItem(_ModelItem):
    """The warped moving photo (latest good preview), drawn per comparison mode."""

    def __init__(self, view):
        super().__init__(view)
        self._flicker_on = True
        self.drawn_request_id = -1
        self._derived_key = None
        self._derived_image = None

    def _derived(self, result, mode: str):
        """The normalised-difference or edge picture of ``result``'s overlay (made once per result)."""
        key = (result.request_id, mode)
        if self._derived_key == key:
            return self._derived_image
        ref = self.view.model.photos.get("reference")
        ov = result.overlay
        if ref is None or ov is None:
            return None
        import cv2

        from asapcore.rendering.visual_diff import edge_overlay, luminance_difference

        h, w = ov.shape[:2]
        reference = ref.display if ref.display.shape[:2] == (h, w) else cv2.resize(ref.display, (w, h),
                                                                                 interpolation=cv2.INTER_AREA)
        mask = ov[..., 3] > 0
        warped = np.ascontiguousarray(ov[..., 2::-1])  # BGRA premultiplied: RGB where covered
        pic = luminance_difference(reference, warped, mask) if mode == "normalised" else edge_overlay(reference, warped, mask)
        self._derived_key, self._derived_image = key, array_to_qimage(pic)
        return self._derived_image

    @property
    def flicker_on(self) -> bool:
        return self._flicker_on

    @flicker_on.setter
    def flicker_on(self, value: bool) -> None:
        if value != self._flicker_on:
            self._flicker_on = value
            self.update()  # the item is cached at screen resolution: redraw it

    def paint(self, painter: QPainter, option, widget=None) -> None:
        result = self.view.model.good_result
        opts = self.view.options
        if result is None or result.image is None or not opts.show_overlay:
            return
        img: QImage = result.image
        s = result.overlay_scale
        target = QRectF(-0.5, -0.5, img.width() / s, img.height() / s)
        source = QRectF(0, 0, img.width(), img.height())
        mode = opts.mode
        painter.save()
        if mode == "blend":
            painter.setOpacity(opts.opacity)
            painter.drawImage(target, img, source)
        elif mode == "difference":
            painter.setCompositionMode(QPainter.CompositionMode.CompositionMode_Difference)
            painter.drawImage(target, img, source)
        elif mode == "flicker":
            if self.flicker_on:
                painter.drawImage(target, img, source)
        elif mode == "swipe":
            x = self.view.swipe_x()
            painter.setClipRect(QRectF(target.left(), target.top(), x - target.left(), target.height()))
            painter.drawImage(target, img, source)
        elif mode in ("normalised", "edges"):
            picture = self._derived(result, mode)
            if picture is not None:
                painter.drawImage(target, picture, source)
        elif mode == "checker":
            side = self.view.checker_side()
            exposed = option.exposedRect if option is not None else target
            area = exposed.intersected(target)
            i0, i1 = int(math.floor((area.left() + 0.5) / side)), int(math.ceil((area.right() + 0.5) / side))
            j0, j1 = int(math.floor((area.top() + 0.5) / side)), int(math.ceil((area.bottom() + 0.5) / side))
            for j in range(j0, j1):
                for i in range(i0, i1):
                    if (i + j) % 2:
                        continue
                    sq = QRectF(i * side - 0.5, j * side - 0.5, side, side).intersected(target)
                    if sq.isEmpty():
                        continue
                    src = QRectF((sq.left() + 0.5) * s, (sq.top() + 0.5) * s, sq.width() * s, sq.height() * s)
                    painter.drawImage(sq, img, src)
        painter.restore()
        self.drawn_request_id = result.request_id


class MeshItem(_ModelItem):
    """The grid: undeformed over the moving photo, deformed (from the warp) over the reference."""

    def __init__(self, view):
        super().__init__(view)
        self._cache_key = None
        self._path = QPainterPath()
        self._folds = QPainterPath()

    def _build(self):
        model = self.view.model
        result = model.good_result
        if result is None:
            return None
        warp = result.warp
        key = (id(warp), self.view.side)
        if key == self._cache_key:
            return True
        if not hasattr(warp, "grid"):  # a method's transform: draw its quad grid when it has one
            warp = getattr(warp, "grid_warp", None)
            if warp is None:
                return None
        g = warp.grid
        verts = warp.vertices if self.view.side == "reference" else g.vertices
        rows = verts.reshape(g.ny + 1, g.nx + 1, 2)
        path = QPainterPath()
        for line in list(rows) + list(rows.transpose(1, 0, 2)):
            path.addPolygon(QPolygonF([QPointF(float(x), float(y)) for x, y in line]))
        folds = QPainterPath()
        if self.view.side == "reference":
            for c in warp.folded_cells:
                q = warp.quads[c]
                folds.addPolygon(QPolygonF([QPointF(float(x), float(y)) for x, y in q]))
                folds.closeSubpath()
        self._path, self._folds, self._cache_key = path, folds, key
        return True

    def paint(self, painter, option, widget=None) -> None:
        if not self.view.options.show_mesh or self._build() is None:
            return
        pen = QPen(QColor(255, 255, 255, 150), 1)
        pen.setCosmetic(True)
        painter.setPen(pen)
        painter.setBrush(Qt.BrushStyle.NoBrush)
        painter.drawPath(self._path)
        if not self._folds.isEmpty():
            painter.setPen(Qt.PenStyle.NoPen)
            painter.setBrush(QColor(255, 0, 0, 110))
            painter.drawPath(self._folds)


class PairsItem(_ModelItem):
    """All pairs of one side: segments, handles and numbers in matching colours; residuals."""

    HANDLE = 4.5
    _layer = None
    _layer_key = None
    _text_paths: dict = {}
    _labels: dict = {}

    _handles: dict = {}

    @classmethod
    def handle_pixmap(cls, fill_rgba: int, active: bool, point: bool) -> tuple[QPixmap, float]:
        """An endpoint handle (circle; square with a cross for point pairs) and its half size."""
        key = (fill_rgba, active, point)
        hit = cls._handles.get(key)
        if hit is None:
            r = cls.HANDLE + (1.5 if active else 0.0)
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
            hit = cls._handles[key] = (pm, half)
        return hit

    @classmethod
    def label_pixmap(cls, text: str, font: QFont, fill: QColor) -> tuple[QPixmap, QPointF]:
        """A pair number drawn once (outlined text) and its baseline origin inside the pixmap."""
        key = (text, font.pixelSize(), font.bold(), fill.rgba())
        hit = cls._labels.get(key)
        if hit is None:
            if len(cls._labels) > 2048:
                cls._labels.clear()
            path = cls.text_path(text, font)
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
            cls._labels[key] = hit
        return hit

    @classmethod
    def text_path(cls, text: str, font: QFont) -> QPainterPath:
        """The outline of ``text`` at the origin (cached: building text paths is slow)."""
        key = (text, font.pixelSize(), font.bold())
        path = cls._text_paths.get(key)
        if path is None:
            if len(cls._text_paths) > 4096:
                cls._text_paths.clear()
            path = QPainterPath()
            path.addText(QPointF(0, 0), font, text)
            cls._text_paths[key] = path
        return path

    def paint(self, painter: QPainter, option, widget=None) -> None:
        model = self.view.model
        session = model.session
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
        warp = model.warp
        opts = self.view.options

        def dev(p):
            return T.map(QPointF(float(p[0]), float(p[1])))

        if side == "reference" and opts.show_residuals and warp is not None:
            self._paint_residuals(painter, dev, session, warp)

        pens = {}

        def pen(rgba: int, width: float, style=Qt.PenStyle.SolidLine):
            key = (rgba, width, style)
            p = pens.get(key)
            if p is None:
                p = pens[key] = QPen(QColor.fromRgba(rgba), width, style, Qt.PenCapStyle.RoundCap)
            return p

        def draw(target: QPainter, pair) -> None:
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
                    pm, half = self.handle_pixmap(fill, active, isinstance(pair, PointPair))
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
            pm, origin = self.label_pixmap(label, font, QColor("white") if selected else colour)
            target.drawPixmap(QPointF(anchor.x() - origin.x(), anchor.y() - origin.y()), pm)

        # Pairs that are not being edited are drawn once into a layer at screen resolution and
        # blitted afterwards: during a drag only the dragged pair is drawn again, which keeps
        # the GUI thread's Python work (and its hold on the GIL, which the solver needs) small.
        active_id = sel.pair_id if sel is not None else None
        pairs = edits.all_pairs(session)
        live, still = [], []
        for p in pairs:  # drawn live: the edited pair, pairs in error, ghosts that follow the warp
            edited = p.id == active_id or p.id in error_ids or edits.pair_points(p, side) is None
            (live if edited else still).append(p)
        vp = self.view.viewport()
        ratio = vp.devicePixelRatioF()
        key = (T.m11(), T.m12(), T.m21(), T.m22(), T.dx(), T.dy(), vp.width(), vp.height(), ratio, tuple(still))
        if key != self._layer_key:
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

    def _paint_residuals(self, painter, dev, session, warp) -> None:
        residuals = warp.residuals
        small = QFont(painter.font())
        small.setPixelSize(11)
        small.setBold(False)
        for pair in edits.all_pairs(session):
            if not pair.enabled:
                continue
            colour = pair_colour(pair.id)
            if isinstance(pair, LinePair):
                t = np.linspace(0.0, 1.0, 24)[:, None]
                a, b = np.asarray(pair.moving, dtype=float)
                img = warp(a[None] * (1 - t) + b[None] * t)
                pen = QPen(colour.lighter(140), 1.2, Qt.PenStyle.DotLine)
                painter.setPen(pen)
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
                path = self.text_path(text, small).translated(QPointF(mid.x() + 6, mid.y() - 6))
                painter.strokePath(path, QPen(QColor(0, 0, 0, 200), 3))
                good = abs(agreed.offset) < 1.0 or agreed.confidence < 0.4
                painter.fillPath(path, QColor(170, 230, 170) if good else QColor(255, 170, 70))
            value = residuals.get(pair.id)
            if value is not None and value >= 0.05:  # hard constraints hold to ~0: say only what misses
                mid = dev(np.mean(ends, axis=0))
                painter.setFont(small)
                text = f"{value:.2f} px"
                path = self.text_path(text, small).translated(QPointF(mid.x() + 6, mid.y() + 14))
                painter.strokePath(path, QPen(QColor(0, 0, 0, 200), 3))
                painter.fillPath(path, QColor(255, 230, 120))


class Loupe(QWidget):
    """A magnifier of the scene around a point, shown in a corner while an endpoint is dragged."""

    SIZE = 168
    ZOOM = 4.0

    def __init__(self, view: PhotoView):
        super().__init__(view.viewport())
        self.view = view
        self.centre = QPointF()
        self.resize(self.SIZE, self.SIZE)
        self.setAttribute(Qt.WidgetAttribute.WA_TransparentForMouseEvents)
        self.hide()

    GAP = 36  # screen px between the endpoint and the loupe's nearest corner

    def show_at(self, scene_pt: QPointF, cursor_in_view: QPointF | None = None) -> None:
        """Show the loupe beside the endpoint (above-right of it, flipped where it would not fit),
        near where the eye already is, never over the endpoint itself."""
        self.centre = QPointF(scene_pt)
        vp = self.view.viewport()
        at = self.view.viewportTransform().map(QPointF(scene_pt))
        x = at.x() + self.GAP
        if x + self.SIZE > vp.width():
            x = at.x() - self.GAP - self.SIZE
        y = at.y() - self.GAP - self.SIZE
        if y < 0:
            y = at.y() + self.GAP
        x = min(max(0.0, x), max(0.0, vp.width() - self.SIZE))
        y = min(max(0.0, y), max(0.0, vp.height() - self.SIZE))
        self.move(int(x), int(y))
        if not self.isVisible():
            self.show()
        self.update()

    def paintEvent(self, event) -> None:
        """Draw the photo (and overlay) around the point straight from their images, then the pair."""
        painter = QPainter(self)
        painter.fillRect(self.rect(), QColor(20, 20, 20))
        view = self.view
        scale = max(1.0, abs(view.transform().m11()) * self.ZOOM)
        half = self.SIZE / 2 / scale
        cx, cy = self.centre.x(), self.centre.y()
        source = QRectF(cx - half, cy - half, 2 * half, 2 * half)
        painter.save()
        painter.translate(self.SIZE / 2, self.SIZE / 2)
        painter.scale(scale, scale)
        painter.translate(-cx, -cy)
        pm = view.photo_item.pixmap()
        if not pm.isNull():
            area = source.intersected(QRectF(-0.5, -0.5, pm.width(), pm.height()))
            if not area.isEmpty():
                painter.drawPixmap(area, pm, area.translated(0.5, 0.5))
        result = view.model.good_result
        opts = view.options
        if view.side == "reference" and result is not None and result.image is not None and opts.show_overlay:
            s = result.overlay_scale
            img = result.image
            area = source.intersected(QRectF(-0.5, -0.5, img.width() / s, img.height() / s))
            if not area.isEmpty():
                painter.setOpacity(opts.opacity if opts.mode == "blend" else 0.5)
                src = QRectF((area.left() + 0.5) * s, (area.top() + 0.5) * s, area.width() * s, area.height() * s)
                painter.drawImage(area, img, src)
                painter.setOpacity(1.0)
        painter.restore()
        sel = view.model.selection
        pair = edits.find_pair(view.model.session, sel.pair_id) if sel is not None and view.model.session else None
        pts = edits.pair_points(pair, view.side) if pair is not None else None
        to_loupe = lambda p: QPointF((p[0] - cx) * scale + self.SIZE / 2, (p[1] - cy) * scale + self.SIZE / 2)  # noqa: E731
        if pts:
            painter.setRenderHint(QPainter.RenderHint.Antialiasing, True)
            painter.setPen(QPen(pair_colour(pair.id), 1.2))
            if len(pts) == 2:
                painter.drawLine(to_loupe(pts[0]), to_loupe(pts[1]))
            for p in pts:
                d = to_loupe(p)
                painter.drawEllipse(d, 3, 3)
        c = self.SIZE / 2
        painter.setPen(QPen(QColor(255, 255, 0, 200), 1))
        painter.drawLine(QPointF(c - 14, c), QPointF(c - 5, c))
        painter.drawLine(QPointF(c + 5, c), QPointF(c + 14, c))
        painter.drawLine(QPointF(c, c - 14), QPointF(c, c - 5))
        painter.drawLine(QPointF(c, c + 5), QPointF(c, c + 14))
        painter.setPen(QPen(QColor("white"), 2))
        painter.drawRect(QRect(1, 1, self.SIZE - 2, self.SIZE - 2))
        # on a dark band: white text alone vanished on sky and white walls
        painter.fillRect(QRect(2, self.SIZE - 22, self.SIZE - 4, 20), QColor(0, 0, 0, 190))
        painter.setPen(QColor("white"))
        painter.drawText(QRect(6, self.SIZE - 20, self.SIZE - 12, 16), Qt.AlignmentFlag.AlignLeft,
                         f"{cx:.1f}, {cy:.1f}   \u00d7{scale:.1f}")
        painter.end()


class PhotoView(QGraphicsView):
    """One photo with its pairs; the reference view adds the warped overlay and comparison modes.

    Signals
    -------
    viewChanged() : zoom or scroll changed (for linked views).
    painted(int) : the viewport finished painting; the request id of the overlay it showed.
    """

    viewChanged = Signal()
    painted = Signal(int)
    filesDropped = Signal(list)
    refused = Signal(str)  # an edit was refused (e.g. a click off the photo): a one-line message
    #: shortest time between two repaints caused by mouse moves alone
    REPAINT_MS = 16.0

    def __init__(self, model: SessionModel, options: ViewOptions, side: str, commit, detected_lines=None,
                 parent=None):
        super().__init__(parent)
        self.model = model
        self.options = options
        self.side = side
        self.setObjectName(f"{side}_view")
        self.controller = CanvasController(model, options, side, commit, detected_lines)
        self.controller.refused = self.refused.emit
        self.setScene(QGraphicsScene(self))
        self.setBackgroundBrush(QColor(46, 46, 48))
        self.setFrameShape(QFrame.Shape.NoFrame)
        self.setTransformationAnchor(QGraphicsView.ViewportAnchor.AnchorUnderMouse)
        self.setResizeAnchor(QGraphicsView.ViewportAnchor.AnchorViewCenter)
        # repaints are asked for explicitly (request_repaint, at most ~70 Hz during a drag):
        # scene-driven updates would add a full repaint per item change on top
        self.setViewportUpdateMode(QGraphicsView.ViewportUpdateMode.NoViewportUpdate)
        self.setDragMode(QGraphicsView.DragMode.NoDrag)
        self.setHorizontalScrollBarPolicy(Qt.ScrollBarPolicy.ScrollBarAlwaysOff)
        self.setVerticalScrollBarPolicy(Qt.ScrollBarPolicy.ScrollBarAlwaysOff)
        self.setMouseTracking(True)
        self.setFocusPolicy(Qt.FocusPolicy.StrongFocus)
        self.setAcceptDrops(True)
        self.viewport().setAcceptDrops(True)
        self.setRenderHint(QPainter.RenderHint.SmoothPixmapTransform, True)
        self.photo_item = QGraphicsPixmapItem()
        self.photo_item.setOffset(-0.5, -0.5)
        self.photo_item.setTransformationMode(Qt.TransformationMode.SmoothTransformation)
        self.photo_item.setShapeMode(QGraphicsPixmapItem.ShapeMode.BoundingRectShape)
        # the photo only changes on zoom: keep it scaled at screen resolution, so a repaint
        # during a drag blits it instead of smooth-scaling the whole photo again
        self.photo_item.setCacheMode(QGraphicsItem.CacheMode.DeviceCoordinateCache)
        self.scene().addItem(self.photo_item)
        self.overlay_item = OverlayItem(self) if side == "reference" else None
        self.mesh_item = MeshItem(self)
        self.pairs_item = PairsItem(self)
        z = 1
        for item in (self.overlay_item, self.mesh_item, self.pairs_item):
            if item is not None:
                item.setZValue(z)
                self.scene().addItem(item)
                z += 1
        self.loupe = Loupe(self)
        self._loupe_timer = QTimer(self)
        self._loupe_timer.setSingleShot(True)
        self._loupe_timer.timeout.connect(lambda: self.loupe.hide() if self.controller.drag is None else None)
        self.last_paint_ms = 0.0
        self._last_paint_at = 0.0
        self._repaint_timer = QTimer(self)
        self._repaint_timer.setSingleShot(True)
        self._repaint_timer.setTimerType(Qt.TimerType.PreciseTimer)
        self._repaint_timer.timeout.connect(self.viewport().update)
        self._drawn_state = None
        self._drawn_error = False
        self._pan = None  # (start viewport pos, h value, v value)
        self._space = False
        self._swipe_drag = False
        self._fitted = False
        self._flicker = QTimer(self)
        self._flicker.timeout.connect(self._toggle_flicker)
        self.horizontalScrollBar().valueChanged.connect(self.viewChanged)
        self.verticalScrollBar().valueChanged.connect(self.viewChanged)
        model.events.session.connect(self._on_session)
        model.events.selection.connect(self._on_any)
        model.events.result.connect(self._on_result)
        model.events.photos.connect(self._on_photos)
        model.events.agreement.connect(self._on_any)
        options.events.changed.connect(self._on_option)

    def disconnect_model(self) -> None:
        self.model.events.agreement.disconnect(self._on_any)
        self.model.events.session.disconnect(self._on_session)
        self.model.events.selection.disconnect(self._on_any)
        self.model.events.result.disconnect(self._on_result)
        self.model.events.photos.disconnect(self._on_photos)
        self.options.events.changed.disconnect(self._on_option)
        self._flicker.stop()
        self._repaint_timer.stop()

    # --- model events ----------------------------------------------------------------------
    def _side_state(self, session):
        """What this view draws of a session: changes of anything else need no repaint."""
        if session is None:
            return None
        return (tuple((p.id, p.enabled, getattr(p, "kind", None), p.moving if self.side == "moving" else p.reference)
                      for p in edits.all_pairs(session)), session.method if self.side == "moving" else None)

    def _on_session(self, session, phase) -> None:
        state = self._side_state(session)
        ghosts = self.side == "reference" and any(
            p.reference is None for p in (session.line_pairs if session is not None else ()))
        if state == self._drawn_state and not ghosts and phase == "changing":
            return  # e.g. a drag in the other view: nothing here moved
        self._drawn_state = state
        if phase == "changed" or self._bounds_stale(session):
            self._update_bounds()
        self.request_repaint(urgent=phase == "changed")

    def _bounds_stale(self, session) -> bool:
        if session is None:
            return False
        r = self.sceneRect()
        for pair in edits.all_pairs(session):
            for p in edits.pair_points(pair, self.side) or ():
                if not r.contains(QPointF(p[0], p[1])):
                    return True
        return False

    def request_repaint(self, urgent: bool = True) -> None:
        """Repaint now, or (not urgent: a mouse move) at most about 60 times a second."""
        wait = self.REPAINT_MS - (time.perf_counter() - self._last_paint_at) * 1e3
        if urgent or wait <= 0:
            self._repaint_timer.stop()
            self.viewport().update()
        elif not self._repaint_timer.isActive():
            self._repaint_timer.start(max(1, int(wait)))

    def _on_any(self, *args) -> None:
        self.viewport().update()

    def _invalidate_overlay(self) -> None:
        if self.overlay_item is not None:
            self.overlay_item.update()

    def _on_result(self, result) -> None:
        self._invalidate_overlay()
        if self.side == "reference" or self.options.show_mesh or not (result is None or result.ok) \
                or self._drawn_error:
            self._drawn_error = result is not None and not result.ok
            # through the same ~70 Hz limiter as mouse moves: results arrive faster than a
            # screen refreshes during a drag, and each paint competes with the solver for CPU
            self.request_repaint(urgent=False)

    def _on_photos(self, side) -> None:
        self._invalidate_overlay()
        photo = self.model.photos.get(self.side)
        if side != self.side:
            return
        if photo is None:
            self.photo_item.setPixmap(QPixmap())
            return
        self.photo_item.setPixmap(QPixmap.fromImage(array_to_qimage(photo.display)))
        self._update_bounds()
        self.fit()

    def _on_option(self, name, value) -> None:
        self._invalidate_overlay()
        if name in ("mode", "flicker_hz"):
            self._sync_flicker()
        self.viewport().update()

    def _sync_flicker(self) -> None:
        if self.overlay_item is None:
            return
        if self.options.mode == "flicker":
            self._flicker.start(max(20, int(500 / max(0.1, self.options.flicker_hz))))
        else:
            self._flicker.stop()
            self.overlay_item.flicker_on = True

    def _toggle_flicker(self) -> None:
        self.overlay_item.flicker_on = not self.overlay_item.flicker_on
        self._invalidate_overlay()
        self.viewport().update()

    def _update_bounds(self) -> None:
        photo = self.model.photos.get(self.side)
        if photo is None:
            return
        rect = _photo_rect(photo)
        session = self.model.session
        if session is not None:
            pts = [p for pair in edits.all_pairs(session) for p in (edits.pair_points(pair, self.side) or [])]
            if pts:
                a = np.asarray(pts)
                rect = rect.united(QRectF(QPointF(*a.min(axis=0)), QPointF(*a.max(axis=0))))
        if self.side == "reference" and self.model.warp is not None:
            x0, y0, x1, y1 = self.model.warp.bounds()
            rect = rect.united(QRectF(x0, y0, x1 - x0, y1 - y0))
        margin = 0.6 * max(rect.width(), rect.height())
        big = rect.adjusted(-margin, -margin, margin, margin)
        for item in (self.overlay_item, self.mesh_item, self.pairs_item):
            if item is not None:
                item.set_bounds(big)
        self.setSceneRect(big)

    # --- geometry helpers ------------------------------------------------------------------
    def photo_rect(self) -> QRectF | None:
        photo = self.model.photos.get(self.side)
        return None if photo is None else _photo_rect(photo)

    def zoom(self) -> float:
        return abs(self.transform().m11())

    def swipe_x(self) -> float:
        ref = self.model.photos["reference"]
        w = ref.width if ref is not None else 1
        return -0.5 + self.options.swipe * w

    def checker_side(self) -> float:
        if self.options.checker_px > 0:
            return float(self.options.checker_px)
        ref = self.model.photos["reference"]
        return max(8.0, max(ref.width, ref.height) / 10.0) if ref is not None else 64.0

    def to_scene(self, pos: QPointF) -> QPointF:
        inv, _ = self.viewportTransform().inverted()
        return inv.map(QPointF(pos))

    def pointer(self, event, button=None) -> Pointer:
        p = self.to_scene(event.position())
        mods = event.modifiers()
        return Pointer(
            p.x(), p.y(), button,
            shift=bool(mods & Qt.KeyboardModifier.ShiftModifier),
            ctrl=bool(mods & Qt.KeyboardModifier.ControlModifier),
            alt=bool(mods & Qt.KeyboardModifier.AltModifier),
            tolerance=7.0 / max(self.zoom(), 1e-9),
        )

    # --- view commands ---------------------------------------------------------------------
    def fit(self) -> None:
        rect = self.photo_rect()
        if rect is None or self.viewport().width() < 2:
            return
        self.fitInView(rect, Qt.AspectRatioMode.KeepAspectRatio)
        self._fitted = True
        self.viewChanged.emit()

    def one_to_one(self) -> None:
        centre = self.to_scene(QPointF(self.viewport().width() / 2, self.viewport().height() / 2))
        self.setTransform(QTransform())
        self.centerOn(centre)
        self._fitted = False
        self.viewChanged.emit()

    def zoom_by(self, factor: float, anchor: QPointF | None = None) -> None:
        z = self.zoom()
        factor = min(max(factor, 0.01 / z), 64.0 / z)
        if anchor is not None:
            before = self.to_scene(anchor)
            self.setTransformationAnchor(QGraphicsView.ViewportAnchor.NoAnchor)
            self.scale(factor, factor)
            after = self.to_scene(anchor)
            d = after - before
            self.translate(d.x(), d.y())
            self.setTransformationAnchor(QGraphicsView.ViewportAnchor.AnchorUnderMouse)
        else:
            self.scale(factor, factor)
        self._fitted = False
        self.viewChanged.emit()

    def centre_scene(self) -> QPointF:
        return self.to_scene(QPointF(self.viewport().width() / 2, self.viewport().height() / 2))

    def set_zoom_and_centre(self, zoom: float, centre: QPointF) -> None:
        self.setTransform(QTransform.fromScale(zoom, zoom))
        self.centerOn(centre)
        self._fitted = False

    # --- Qt events -------------------------------------------------------------------------
    def scrollContentsBy(self, dx: int, dy: int) -> None:
        # NoViewportUpdate mode: a scroll (pan, linked view, zoom anchor) would otherwise leave
        # the old picture on screen until something else repaints
        super().scrollContentsBy(dx, dy)
        self.viewport().update()

    def resizeEvent(self, event) -> None:
        super().resizeEvent(event)
        if self._fitted:  # still showing the whole photo: keep doing so
            self.fit()

    def showEvent(self, event) -> None:
        super().showEvent(event)
        self.fit()

    def paintEvent(self, event) -> None:
        t0 = self._last_paint_at = time.perf_counter()
        super().paintEvent(event)
        self.last_paint_ms = (time.perf_counter() - t0) * 1e3
        self.painted.emit(self.overlay_item.drawn_request_id if self.overlay_item is not None else -1)

    def drawForeground(self, painter: QPainter, rect: QRectF) -> None:
        """The swipe divider: a line across the photo with a grip in the middle."""
        if self.side != "reference" or self.options.mode != "swipe" or not self.model.ready:
            return
        photo = self.photo_rect()
        x = self.swipe_x()
        T = painter.transform()
        top, bottom = T.map(QPointF(x, photo.top())), T.map(QPointF(x, photo.bottom()))
        painter.save()
        painter.resetTransform()
        painter.setRenderHint(QPainter.RenderHint.Antialiasing, True)
        painter.setPen(QPen(QColor(0, 0, 0, 160), 4))
        painter.drawLine(top, bottom)
        painter.setPen(QPen(QColor("white"), 2))
        painter.drawLine(top, bottom)
        mid = (top + bottom) / 2
        painter.setBrush(QColor(255, 255, 255, 230))
        painter.setPen(QPen(QColor(0, 0, 0, 180), 1.5))
        painter.drawEllipse(mid, 9, 9)
        painter.setPen(QPen(QColor(40, 40, 40), 1.5))
        for sgn in (-1, 1):
            painter.drawLine(mid + QPointF(sgn * 2, -4), mid + QPointF(sgn * 6, 0))
            painter.drawLine(mid + QPointF(sgn * 6, 0), mid + QPointF(sgn * 2, 4))
        painter.restore()

    def wheelEvent(self, event) -> None:
        delta = event.angleDelta().y() or event.angleDelta().x()
        if delta:
            self.zoom_by(1.0015 ** delta, event.position())
        event.accept()

    def _near_divider(self, ev: Pointer) -> bool:
        return (self.side == "reference" and self.options.mode == "swipe" and self.model.ready
                and abs(ev.x - self.swipe_x()) <= ev.tolerance * 1.2)

    def mousePressEvent(self, event) -> None:
        btn = event.button()
        if btn == Qt.MouseButton.MiddleButton or (btn == Qt.MouseButton.LeftButton and self._space):
            self._pan = (event.position(), self.horizontalScrollBar().value(), self.verticalScrollBar().value())
            self.viewport().setCursor(Qt.CursorShape.ClosedHandCursor)
            event.accept()
            return
        if btn == Qt.MouseButton.LeftButton:
            ev = self.pointer(event, "left")
            if self.controller.hit_test(ev.xy, ev.tolerance) is None and self._near_divider(ev):
                self._swipe_drag = True
                event.accept()
                return
            self.setFocus(Qt.FocusReason.MouseFocusReason)
            if self.controller.press(ev):
                self._show_loupe(event)
                event.accept()
                return
        super().mousePressEvent(event)

    def mouseMoveEvent(self, event) -> None:
        if self._pan is not None:
            start, h, v = self._pan
            d = event.position() - start
            self.horizontalScrollBar().setValue(int(h - d.x()))
            self.verticalScrollBar().setValue(int(v - d.y()))
            self._fitted = False
            event.accept()
            return
        ev = self.pointer(event, "left")
        if self._swipe_drag:
            ref = self.model.photos["reference"]
            self.options.swipe = min(1.0, max(0.0, (ev.x + 0.5) / ref.width))
            event.accept()
            return
        if self.controller.move(ev):
            self._show_loupe(event)
            event.accept()
            return
        self._take_focus_from_twin()
        self._hover_cursor(ev)
        super().mouseMoveEvent(event)

    def mouseReleaseEvent(self, event) -> None:
        if self._pan is not None and event.button() in (Qt.MouseButton.MiddleButton, Qt.MouseButton.LeftButton):
            self._pan = None
            self.viewport().setCursor(Qt.CursorShape.OpenHandCursor if self._space else Qt.CursorShape.ArrowCursor)
            event.accept()
            return
        if self._swipe_drag and event.button() == Qt.MouseButton.LeftButton:
            self._swipe_drag = False
            event.accept()
            return
        if event.button() == Qt.MouseButton.LeftButton and self.controller.release(self.pointer(event, "left")):
            self.loupe.hide()
            self.viewport().update()
            event.accept()
            return
        super().mouseReleaseEvent(event)

    def _show_loupe(self, event) -> None:
        d = self.controller.drag
        if not self.options.loupe or d is None or d["kind"] not in ("endpoint", "draw"):
            return
        if d["kind"] == "draw" and d["pair_id"] is None:
            return
        sel = self.model.selection
        pair = edits.find_pair(self.model.session, sel.pair_id) if sel is not None else None
        pts = edits.pair_points(pair, self.side) if pair is not None else None
        if not pts or sel.part is None:
            return
        p = pts[sel.part]
        self.loupe.show_at(QPointF(p[0], p[1]), event.position())

    def _show_loupe_for_nudge(self) -> None:
        """Arrow keys move an endpoint by a pixel or less: show where it went, briefly."""
        sel = self.model.selection
        if not self.options.loupe or sel is None or sel.part is None or self.model.session is None:
            return
        pair = edits.find_pair(self.model.session, sel.pair_id)
        pts = edits.pair_points(pair, self.side) if pair is not None else None
        if not pts:
            return
        p = pts[sel.part]
        self.loupe.show_at(QPointF(p[0], p[1]))
        self._loupe_timer.start(1200)

    def _hover_cursor(self, ev: Pointer) -> None:
        if self._space:
            return
        if not self.model.ready:
            self.viewport().setCursor(Qt.CursorShape.ArrowCursor)
            return
        hit = self.controller.hit_test(ev.xy, ev.tolerance)
        if hit is not None:
            shape = Qt.CursorShape.PointingHandCursor if hit.part is not None else Qt.CursorShape.SizeAllCursor
        elif self._near_divider(ev):
            shape = Qt.CursorShape.SplitHCursor
        else:
            shape = Qt.CursorShape.CrossCursor
        self.viewport().setCursor(shape)

    def keyPressEvent(self, event) -> None:
        key = event.key()
        if key == Qt.Key.Key_Space and not event.isAutoRepeat():
            self._space = True
            self.viewport().setCursor(Qt.CursorShape.OpenHandCursor)
            event.accept()
            return
        if key == Qt.Key.Key_Escape and self.controller.cancel():
            self.loupe.hide()
            event.accept()
            return
        steps = {Qt.Key.Key_Left: (-1, 0), Qt.Key.Key_Right: (1, 0), Qt.Key.Key_Up: (0, -1), Qt.Key.Key_Down: (0, 1)}
        if key in steps:
            mods = event.modifiers()
            amount = 10.0 if mods & Qt.KeyboardModifier.ShiftModifier else (
                0.1 if mods & Qt.KeyboardModifier.AltModifier else 1.0)
            dx, dy = steps[key]
            if self.controller.nudge(dx * amount, dy * amount):
                self._show_loupe_for_nudge()
                event.accept()
                return
        super().keyPressEvent(event)

    def keyReleaseEvent(self, event) -> None:
        if event.key() == Qt.Key.Key_Space and not event.isAutoRepeat():
            self._space = False
            self.viewport().setCursor(Qt.CursorShape.CrossCursor)
            event.accept()
            return
        super().keyReleaseEvent(event)

    def _take_focus_from_twin(self) -> None:
        """Keys (space to pan, zoom, arrows) act on the photo under the cursor: take the focus from
        the other photo view (never from a text field or a dialog)."""
        from PySide6.QtWidgets import QApplication

        focused = QApplication.focusWidget()
        if isinstance(focused, PhotoView) and focused is not self and focused.window() is self.window():
            if focused._pan is None and focused.controller.drag is None:
                focused._space = False
                self.setFocus(Qt.FocusReason.MouseFocusReason)

    def enterEvent(self, event) -> None:
        self._take_focus_from_twin()
        super().enterEvent(event)

    def focusOutEvent(self, event) -> None:
        self._space = False
        super().focusOutEvent(event)

    def event(self, event) -> bool:
        # arrows and Tab would otherwise move focus or scroll before keyPressEvent sees them
        if event.type() == QEvent.Type.ShortcutOverride and event.key() in (
            Qt.Key.Key_Left, Qt.Key.Key_Right, Qt.Key.Key_Up, Qt.Key.Key_Down, Qt.Key.Key_Space
        ):
            event.accept()
            return True
        return super().event(event)

    # --- dropping photos -------------------------------------------------------------------
    def dragEnterEvent(self, event) -> None:
        if event.mimeData().hasUrls():
            event.acceptProposedAction()
        else:
            super().dragEnterEvent(event)

    def dragMoveEvent(self, event) -> None:
        if event.mimeData().hasUrls():
            event.acceptProposedAction()
        else:
            super().dragMoveEvent(event)

    def dropEvent(self, event) -> None:
        paths = [u.toLocalFile() for u in event.mimeData().urls() if u.isLocalFile()]
        if paths:
            self.filesDropped.emit(paths)
            event.acceptProposedAction()
        else:
            super().dropEvent(event)

