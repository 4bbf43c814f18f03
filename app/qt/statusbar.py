"""The main window's status bar: solve and render times, the largest residual, the energy, folded
cells, and one sentence about what is wrong (a failed solve, nothing to export, contradicting
pairs)."""
from __future__ import annotations

import math

from PySide6.QtWidgets import QLabel, QStatusBar

from asapcore.solve.fold_rule import held_against_folding

from ..model.exporting import collapse_reason
from ..model.model import SessionModel

__all__ = ["SolveStatus", "problem_text"]


def problem_text(result) -> str:
    """The sentence the status bar shows for ``result`` (a SolveResult or None), "" when all is well."""
    if result is None:
        return ""
    if not result.ok:
        return f"Cannot solve: {result.error}. Showing the last warp that worked."
    reason = collapse_reason(result.warp) if result.warp is not None else None
    if reason:
        return f"Nothing to export yet: {reason}."
    conflicts = getattr(result.warp, "conflicts", None) if result.warp is not None else None
    if conflicts:
        names = ", ".join(str(i) for i in sorted(conflicts, key=lambda i: -conflicts[i]))
        if held_against_folding(result.warp):  # they could hold exactly, but only by folding the photo
            return f"Pairs {names} are held within {max(conflicts.values()):.2g} px to avoid folding the photo."
        return (f"Pairs {names} contradict each other (up to {max(conflicts.values()):.2g} px): "
                "met as closely as they allow.")
    return ""


class SolveStatus:
    """The permanent labels of ``bar`` (object names ``status_solve`` ... ``status_folds``,
    ``status_error``), updated from the model's results."""

    def __init__(self, bar: QStatusBar, model: SessionModel):
        self.model = model
        self.labels: dict[str, QLabel] = {}
        for name in ("solve", "render", "residual", "energy"):
            lab = QLabel("")
            lab.setObjectName(f"status_{name}")
            lab.setMinimumWidth(96)
            bar.addPermanentWidget(lab)
            self.labels[name] = lab
        self.folds = QLabel("")
        self.folds.setObjectName("status_folds")
        self.folds.setStyleSheet("QLabel { color: white; background: #c0392b; padding: 1px 6px; "
                                 "border-radius: 3px; font-weight: bold; }")
        self.folds.hide()
        bar.addPermanentWidget(self.folds)
        self.error = QLabel("")
        self.error.setObjectName("status_error")
        self.error.setStyleSheet("QLabel { color: #ff6b6b; font-weight: bold; }")
        bar.addWidget(self.error, 1)

    def show(self, result) -> None:
        """Show the latest result; the figures are those of the last good one."""
        lab = self.labels
        good = self.model.good_result
        if good is not None:
            lab["solve"].setText(f"solve {good.solve_ms:.1f} ms")
            lab["render"].setText("render \u2014" if math.isnan(good.render_ms) else f"render {good.render_ms:.1f} ms")
            lab["residual"].setText(f"max residual {good.max_residual:.2f} px")
            energy = getattr(good.warp, "energy", math.nan)
            lab["energy"].setText("energy \u2014" if math.isnan(energy) else f"energy {energy:.4g}")
            folds = good.folded
            self.folds.setText(f"\u26a0 {folds} cell{'s' if folds != 1 else ''} fold over")
            self.folds.setVisible(folds > 0)
        self.error.setText(problem_text(result))
