"""A session's method as a registry call: which method, with which parameters."""
from __future__ import annotations

from . import check_params, names, prepare, solve, spec

__all__ = ["registry_call", "solve_session", "prepare_session", "method_with"]

#: the session's Method fields that are also parameters of the grid methods
_FIELDS = ("alpha", "beta", "cells", "samples_per_cell", "border")


def registry_call(method) -> tuple[str, dict]:
    """``(name, params)`` for :func:`asapcore.methods.solve` from a session's
    :class:`~asapcore.io.session.Method`.

    A name the registry does not know (a label for custom alpha and beta) is the quad grid with
    those weights, as before the registry.  The Method's fields fill the parameters the method
    has; ``method.params`` adds the rest.  Parameters the method does not have are left out
    (a newer file's), so that such a session still solves.
    """
    name = method.name if method.name in names() else "aaap"
    known = {p.name for p in spec(name).params}
    params = {f: getattr(method, f) for f in _FIELDS if f in known}
    params.update({k: v for k, v in method.params.items() if k in known})
    return name, params


def prepare_session(session, image_size):
    name, params = registry_call(session.method)
    return prepare(name, image_size, **params)


def solve_session(session, image_size=None):
    """The transform of ``session``'s enabled pairs, solved by the session's own method.

    The one way to solve a session (``asapcore.solve_session``): the method named in the
    session (``auto``, ``homography``, a grid preset, ...) through the registry.

    Parameters
    ----------
    session : :class:`~asapcore.io.session.Session`.
    image_size : (width, height) of the moving photo when known; else read from its header.

    Raises
    ------
    PhotoError : the moving photo cannot be found or read.
    SessionError : beyond the limits of ``Session.check_limits`` (checked first: refusing
        should be quick), or out of memory.
    ConstraintError, ConstraintConflict : from the solver, naming the pairs concerned.
    """
    from .. import limits
    from ..errors import RephotoError
    from ..io.session_schema import _problem

    session.check_limits()
    if image_size is None:
        image_size = limits.photo_size(session.moving_path, "moving")
    name, params = registry_call(session.method)
    try:
        check_params(name, params)
    except ValueError as exc:
        raise _problem("method", str(exc)) from None
    if "border" in params:  # a grid method: some vertex must be free to move
        _check_free_vertex(image_size, params["cells"], params["border"])
    try:
        return solve(name, image_size, session.enabled_pairs(), (), **params)
    except MemoryError:
        raise _problem("lines", "not enough memory to set up and solve these cells, lines and points; "
                       "use fewer cells or lines") from None
    except RuntimeError as exc:  # e.g. the energy found not positive definite by the factorisation
        if isinstance(exc, RephotoError):
            raise
        m = session.method
        energy = f"the energy (alpha {m.alpha:g}, beta {m.beta:g})" if "alpha" in params else f"the method {name!r}"
        raise _problem("method", f"{energy} cannot be solved: {exc}") from None


def _check_free_vertex(image_size, cells: int, border: str) -> None:
    import numpy as np

    from ..io.session_schema import _problem
    from ..mesh.grid import Grid
    from ..solve.solver import fixed_dofs

    grid = Grid.for_image(int(image_size[0]), int(image_size[1]), cells=int(cells))
    if len(np.unique(fixed_dofs(grid, border))) >= 2 * grid.n_vertices:
        raise _problem("method.cells", f"with {grid.nx} x {grid.ny} cells and the {border} border no grid "
                       "vertex is free to move; use more cells or the free border")


def method_with(method, name: str, **params):
    """``method`` switched to registry method ``name`` with ``params`` (checked), keeping its grid
    fields; a grid preset's alpha and beta come from the preset unless given."""
    from dataclasses import replace

    from ..mesh.energy import PRESET_NAMES, preset

    s = spec(name)
    known = {p.name for p in s.params}
    fields = {f: params.pop(f) for f in _FIELDS if f in params}
    if name in PRESET_NAMES and not ("alpha" in fields and "beta" in fields):
        energy = preset(name)  # the mean-value preset's alpha is computed here, once
        fields.setdefault("alpha", energy.alpha)
        fields.setdefault("beta", energy.beta)
    extra = {k: v for k, v in dict(method.params).items() if k in known and k not in _FIELDS}
    extra.update(params)
    checked = check_params(name, {**{f: getattr(method, f) for f in _FIELDS if f in known}, **fields, **extra})
    return replace(method, name=name, **fields,
                   params={k: checked[k] for k in extra})
