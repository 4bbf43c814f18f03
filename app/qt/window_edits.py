"""The main window's Edit menu: every edit is one undo command; delete, enable, kind, tools and
the comparison mode, undo and redo (never in the middle of a drag), the pairs' context menu."""
from __future__ import annotations

from PySide6.QtCore import QPointF, Qt
from PySide6.QtWidgets import QMenu

from ..model import edits
from ..model.model import Selection
from .commands import push_edit
from .window_part import WindowPart

__all__ = ["EditMenu"]


class EditMenu(WindowPart):
    """Part of :class:`app.qt.main_window.MainWindow` (a mixin: it uses the window's model,
    views, options, actions and undo stack)."""

    # =================================================================== edits
    def commit(self, before, after, text: str, merge_key=None) -> None:
        """Every edit of the session: one command on the undo stack."""
        if before is None or after is None:
            return
        if after == before:
            if self.model.session is not before:
                self.model.set_session(before, "changed")
            return
        push_edit(self.undo_stack, self.model, before, after, text, merge_key)

    def _dragging(self) -> bool:
        return any(v.controller.drag is not None for v in self.views.values()) or self.method_panel.beta.isSliderDown()

    def undo(self) -> None:
        if not self._dragging():
            self.undo_stack.undo()

    def redo(self) -> None:
        if not self._dragging():
            self.undo_stack.redo()

    def _selected_pair(self):
        sel, session = self.model.selection, self.model.session
        return None if sel is None or session is None else edits.find_pair(session, sel.pair_id)

    def delete_selected(self) -> None:
        pair = self._selected_pair()
        if pair is not None and not self._dragging():
            before = self.model.session
            self.commit(before, edits.remove_pair(before, pair.id), f"Delete pair {pair.id}")

    def toggle_enabled(self) -> None:
        pair = self._selected_pair()
        if pair is None:
            self.act_enabled.setChecked(False)
            return
        before, on = self.model.session, not pair.enabled
        self.commit(before, edits.set_enabled(before, pair.id, on), f"{'Enable' if on else 'Disable'} pair {pair.id}")

    def set_kind_selected(self, kind: str) -> None:
        pair = self._selected_pair()
        if pair is None or not hasattr(pair, "kind"):
            self._on_selection(self.model.selection)
            return
        before = self.model.session
        self.commit(before, edits.set_kind(before, pair.id, kind, self.model.warp), f"Make pair {pair.id} {kind}")

    def set_tool(self, tool: str) -> None:
        self.options.tool = tool

    def set_mode(self, mode: str) -> None:
        self.options.mode = mode

    def _canvas_menu(self, side: str, pos) -> None:
        view = self.views[side]
        ev = view.pointer(_FakePos(QPointF(pos)), None)
        hit = view.controller.hit_test(ev.xy, ev.tolerance)
        if hit is not None:
            self.model.select(Selection(hit.pair_id, side, hit.part))
            self.build_pair_menu().exec(view.viewport().mapToGlobal(pos))

    def build_pair_menu(self) -> QMenu:
        menu = QMenu(self)
        if hasattr(self._selected_pair(), "kind"):
            km = menu.addMenu("Kind")
            for a in self.kind_actions.values():
                km.addAction(a)
        menu.addAction(self.act_enabled)
        menu.addAction(self.act_delete)
        return menu


class _FakePos:
    """Just enough of a mouse event for :meth:`PhotoView.pointer` (context menus)."""

    def __init__(self, pos: QPointF):
        self._pos = pos

    def position(self) -> QPointF:
        return self._pos

    def modifiers(self):
        return Qt.KeyboardModifier.NoModifier
