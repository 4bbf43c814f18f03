"""``auto``: the warp chosen per session by leave-one-line-out on the user's own lines.

The ground-truth evaluation (``rephoto evaluate``, ``docs/default-method.md``) found no single
method within 1.1x of the better of the homography and AAAP on both planar facades and
parallax scenes; choosing per session does.  Candidates, simplest first (:data:`CANDIDATES`):
the global homography, AAAP-H with soft lines of 4 px and of 1 px, and plain AAAP with soft
lines of 1 px.  Each line in turn is left out, the candidate solved on the others, and the
left-out line's rows (endpoints and sliding samples, px) measured against that solve
(:func:`~asapcore.methods.softsolve.loo_misses`: one saddle inversion per candidate).  The
first candidate whose RMS miss is within 10 % + 0.05 px of the best is taken: a more flexible
warp must earn its freedom.  With fewer than :data:`MIN_LINES` lines leave-one-out is too noisy
to choose by, and AAAP-H with 4 px lines is taken.

Choosing costs one saddle inversion per candidate (0.1-0.9 s at 16 lines), so the GUI chooses
when an edit settles and keeps that choice during a drag (``solve(..., choice=index)``).

Soft lines absorb contradictions: every solve also runs the exact AAAP of the same
constraints, and the pairs it finds contradicting are the transform's ``conflicts`` (with their
miss in the warp shown), so the GUI marks them as it does for an exact method.
"""
from __future__ import annotations

import time

import numpy as np

from ..mesh.grid import Grid
from .softsolve import GridModel, fit_homography, homography_points, loo_misses

__all__ = ["CANDIDATES", "MIN_LINES", "FALLBACK", "MARGIN", "ABSOLUTE_MARGIN_PX", "loo_choice",
           "candidate_label", "AutoMethod"]

#: what ``auto`` chooses between, simplest first: (registry method, parameters)
CANDIDATES: tuple[tuple[str, dict[str, float]], ...] = (
    ("homography", {}),
    ("aaap-h", {"precision": 4.0}),
    ("aaap-h", {"precision": 1.0}),
    ("aaap", {"precision": 1.0}),
)
#: with fewer lines than this, leave-one-out is too noisy to choose by: take FALLBACK
MIN_LINES = 5
#: index into CANDIDATES of the choice for few lines (AAAP-H, soft 4 px)
FALLBACK = 1
#: a more flexible candidate must beat the simplest within this fraction of the best score ...
MARGIN = 0.1
#: ... plus this many px: differences far below a pixel are not evidence for either
ABSOLUTE_MARGIN_PX = 0.05


def candidate_label(candidate) -> str:
    """``"aaap-h soft 4 px"``, ``"homography"``: how the GUI and the reports name a candidate."""
    name, params = candidate
    precision = params.get("precision")
    return name if not precision else f"{name} soft {precision:g} px"


def loo_choice(model_for, pairs, points=(), candidates=CANDIDATES, margin=MARGIN):
    """The index of the candidate that predicts left-out lines best, and every candidate's score.

    Parameters
    ----------
    model_for : callable ``beta -> GridModel``: the factorised grid energy (kept by the caller,
        so that it is built once per photo size).
    pairs, points : the session's line pairs and point pairs.
    candidates : ``(name, params)`` pairs, simplest first.
    margin : the first candidate within ``margin`` (+ 0.05 px) of the best score is taken.

    Returns
    -------
    (index, scores) : ``scores`` maps candidate index to the RMS leave-one-line-out miss in px;
        empty when there are fewer than :data:`MIN_LINES` lines (then ``index`` is FALLBACK).
    """
    pairs = list(pairs)
    points = list(points)
    if len(pairs) < MIN_LINES:
        return FALLBACK, {}
    scores = {}
    rows_by_beta = {}  # candidates sharing an energy share their rows and Green's functions
    refits = [fit_homography(*homography_points(pairs[:k] + pairs[k + 1:], points)) for k in range(len(pairs))]
    for ci, (name, params) in enumerate(candidates):
        beta = float(params.get("beta", 1e-3))
        model = model_for(beta)
        if beta not in rows_by_beta:
            C, d, owner = model.rows(pairs, points)
            rows_by_beta[beta] = [C, d, owner, None]
        entry = rows_by_beta[beta]
        C, d, owner, prep = entry
        if prep is None and name != "homography":
            prep = entry[3] = model.prepare(C)
        sigma = float(params.get("precision") or 0.0)
        if name == "homography":
            miss = np.concatenate([C[owner == k] @ model.base(refits[k]) - d[owner == k] for k in range(len(pairs))])
        else:
            bases = None
            if name == "aaap-h":  # AAAP-H refits its homography without the left-out line
                bases = [model.base(H) for H in refits]
                bases += [None] * (int(owner.max()) + 1 - len(bases))  # point constraints keep the full fit
            miss = loo_misses(prep, d, owner, sigma, bases)
            miss = miss[owner < len(pairs)]
        scores[ci] = float(np.sqrt(np.mean(miss**2))) if len(miss) else 0.0
    low = min(scores.values())
    best = next(ci for ci in sorted(scores) if scores[ci] <= low * (1 + margin) + ABSOLUTE_MARGIN_PX)
    return best, scores


class AutoMethod:
    """``auto`` prepared for one photo size: the grid energy for scoring and the candidates.

    Parameters
    ----------
    image_size : (width, height) of the moving photo.
    cells, beta, samples_per_cell : the grid of every grid candidate (60 cells, beta 1e-3).
    """

    def __init__(self, image_size, cells: int = 60, beta: float = 1e-3, samples_per_cell: float = 1.0):
        width, height = (int(v) for v in image_size)
        self.image_size = (width, height)
        self.cells, self.beta, self.samples_per_cell = int(cells), float(beta), float(samples_per_cell)
        self.grid = Grid.for_image(width, height, cells=self.cells)
        self.params = {"cells": self.cells, "beta": self.beta, "samples_per_cell": self.samples_per_cell}
        self.candidates = tuple((name, {**params, **self._grid_params(name)}) for name, params in CANDIDATES)
        self._models: dict = {}
        self._prepared: dict = {}
        self._exact = None
        # prepared once per photo size, here: a session's first choice must not pay for four
        # factorisations inside a solve
        self.model(self.beta)
        for index in range(len(self.candidates)):
            self.candidate(index)
        self.exact()
        import scipy.optimize  # noqa: F401  (the homography's refinement: 0.7 s to import on first use)

    def _grid_params(self, name):
        if name == "homography":
            return {}
        return {"cells": self.cells, "beta": self.beta, "samples_per_cell": self.samples_per_cell}

    def model(self, beta: float) -> GridModel:
        if beta not in self._models:
            self._models[beta] = GridModel(self.grid, 1.0, beta, self.samples_per_cell)
        return self._models[beta]

    def candidate(self, index: int):
        """The prepared registry method of candidate ``index`` (built on first use)."""
        if index not in self._prepared:
            from . import prepare

            name, params = self.candidates[index]
            self._prepared[index] = prepare(name, self.image_size, **params)
        return self._prepared[index]

    def exact(self):
        """The paper's exact AAAP on the same grid: the judge of which constraints contradict."""
        if self._exact is None:
            from . import prepare

            self._exact = prepare("aaap", self.image_size, cells=self.cells, beta=self.beta,
                                  samples_per_cell=self.samples_per_cell)
        return self._exact

    def disagreements(self, pairs, points, shown, drag: bool = False) -> dict:
        """``{pair id: miss in px}`` of the constraints that contradict one another.

        Soft lines (and the homography's least squares) absorb a contradiction silently; the
        exact AAAP solve of the same constraints names the pairs that cannot all hold (the
        engine's criterion, ``Warp.conflicts``), and each is reported with its miss in the warp
        that is shown (``shown.residuals``), so that the GUI marks them as for an exact method.
        ``drag``: a drag frame (the choice kept), whose judge leaves the fold rule (4-6 more
        solves) to the settled solve after it, as the engine's own drag frames do.
        """
        from ..errors import ConstraintError

        try:
            hard = self.exact().solve(list(pairs), list(points), fold_rule=False if drag else None)
        except (ConstraintError, np.linalg.LinAlgError, ValueError):
            return {}
        return {k: float(shown.residuals.get(k, v)) for k, v in hard.conflicts.items()}

    def choose(self, pairs, points=()) -> tuple[int, dict]:
        """``(candidate index, {index: LOO RMS px})`` for these constraints (see :func:`loo_choice`)."""
        from ..solve.constraints import LinePair

        lines = [p for p in pairs if isinstance(p, LinePair)]
        pts = [p for p in pairs if not isinstance(p, LinePair)] + list(points)
        try:
            return loo_choice(self.model, lines, pts, self.candidates)
        except (np.linalg.LinAlgError, ValueError, FloatingPointError):
            return FALLBACK, {}  # scoring failed (degenerate lines): the safe candidate

    def solve(self, pairs, points=(), choice: int | None = None):
        """The chosen candidate's transform, reporting the choice in ``info["auto"]``.

        ``choice`` keeps a candidate chosen before (the GUI during a drag) instead of choosing.
        """
        t0 = time.perf_counter()
        kept = choice is not None
        scores: dict
        if choice is not None:
            index, scores = int(choice), {}
        else:
            index, scores = self.choose(pairs, points)
        choose_ms = (time.perf_counter() - t0) * 1e3
        t = self.candidate(index).solve(list(pairs), list(points))
        n_lines = sum(1 for p in pairs if hasattr(p, "kind"))
        reason = ("kept from the last settled edit" if kept else
                  f"fewer than {MIN_LINES} lines" if not scores else "leave-one-line-out")
        report = {
            "index": index,
            "choice": candidate_label(self.candidates[index]),
            "method": self.candidates[index][0],
            "params": dict(self.candidates[index][1]),
            "reason": reason,
            "lines": n_lines,
            "loo_rms_px": {candidate_label(self.candidates[i]): s for i, s in sorted(scores.items())},
            "choose_ms": choose_ms,
        }
        conflicts = self.disagreements(pairs, points, t, drag=kept)
        report["disagreeing"] = dict(conflicts)
        return t._with_report(method="auto", params={**self.params, "choice": report["choice"]},
                              conflicts=conflicts, solve_time_ms=(time.perf_counter() - t0) * 1e3,
                              info={**t.info, "auto": report})
