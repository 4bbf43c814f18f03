"""A sparse symmetric positive definite factorisation, solved many times.

CHOLMOD through the ``cholespy`` wheel is used when it imports (measured faster to solve than
SuperLU here: 0.27 ms vs 1.05 ms for one right-hand side at 61^2 vertices, 9 ms vs 12 ms at
201^2); scipy's SuperLU is the fallback, so the core still works without it.
"""
from __future__ import annotations

import atexit
import threading
import weakref

import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as spla

__all__ = ["SPDFactor"]

try:  # pragma: no cover - exercised whichever way the machine is set up
    from cholespy import CholeskySolverD, MatrixType

    HAVE_CHOLMOD = True
except ImportError:  # pragma: no cover
    HAVE_CHOLMOD = False


_LIVE: weakref.WeakSet[SPDFactor] = weakref.WeakSet()
#: CHOLMOD calls are serialised across threads.  This was not what crashed the GUI suite (a
#: QThread collected while it ran, and Qt widgets destroyed by a garbage collection that a worker's
#: allocation triggered: see app.qt.worker and app.qt.gcguard); separate factors solved from two threads
#: at once ran clean in a stress test.  Kept as cheap insurance: one cholespy object is not
#: documented as safe to share between threads, and the lock costs nothing when one thread solves
_CHOLMOD_LOCK = threading.RLock()  # re-entrant: a collection may free a factor inside a locked call


@atexit.register
def _release_all() -> None:
    # nanobind reports every cholespy object still alive when the interpreter ends as a
    # "leak" (objects held by threads or GUI objects until then); free them first.
    for factor in list(_LIVE):
        factor._solver = None


class SPDFactor:
    """Factor ``K`` once; :meth:`solve` right-hand sides of shape (n,) or (n, k)."""

    def __init__(self, matrix: sp.spmatrix, backend: str | None = None):
        k = sp.coo_matrix(matrix)
        if k.shape[0] != k.shape[1]:
            raise ValueError("matrix must be square")
        self.n = k.shape[0]
        self.backend = backend or ("cholmod" if HAVE_CHOLMOD else "superlu")
        if self.backend == "cholmod":
            if not HAVE_CHOLMOD:
                raise RuntimeError("cholespy is not installed")
            with _CHOLMOD_LOCK:
                self._solver = CholeskySolverD(
                    self.n, k.row.astype(np.int32), k.col.astype(np.int32), k.data.astype(np.float64), MatrixType.COO
                )
            _LIVE.add(self)
        elif self.backend == "superlu":
            self._lu = spla.splu(k.tocsc(), permc_spec="MMD_AT_PLUS_A", diag_pivot_thresh=0.0)
        else:
            raise ValueError(f"unknown backend {backend!r}")

    def __del__(self):
        # freeing the factor is a CHOLMOD call too: under the lock, whichever thread collects it
        solver = getattr(self, "_solver", None)
        if solver is not None:
            with _CHOLMOD_LOCK:
                self._solver = None
                del solver

    def solve(self, rhs: np.ndarray) -> np.ndarray:
        b = np.ascontiguousarray(rhs, dtype=np.float64)
        if b.shape[0] != self.n:
            raise ValueError(f"right-hand side has {b.shape[0]} rows, expected {self.n}")
        if b.size == 0:
            return np.zeros_like(b)
        if self.backend == "cholmod":
            if self._solver is None:
                raise RuntimeError("the factorisation was released at interpreter exit")
            x = np.zeros_like(b)
            with _CHOLMOD_LOCK:
                self._solver.solve(b, x)
            return x
        return self._lu.solve(b)
