"""What the session commands share: a session loaded with the method options of the command
line, the output guard, and a solve whose contradicting pairs are said in one line."""
from __future__ import annotations

import dataclasses
import os
from pathlib import Path

from ..errors import RephotoError
from ..solve.fold_rule import held_against_folding

__all__ = ["CliError", "load_args", "load", "method_options", "check_output", "solve", "solved"]


class CliError(RephotoError):
    """A bad argument: printed as one line, exit status 2."""


def load_args(args):
    """The session of ``args.session`` with the method options applied."""
    return load(args.session, args.method, args.beta, getattr(args, "param", None), getattr(args, "precision", None))


def method_options(s, method, params, precision):
    """``--method`` (any registered method), ``--param KEY=VALUE`` and ``--precision``."""
    from .. import methods
    from ..methods.for_session import method_with

    values = {}
    for item in params or ():
        key, sep, value = item.partition("=")
        if not sep or not key.strip():
            raise CliError(f"--param expects KEY=VALUE, got {item!r}")
        values[key.strip()] = value.strip()
    if precision is not None:
        values["precision"] = precision
    name = method if method is not None else (s.method.name if s.method.name in methods.names() else "aaap")
    try:
        checked = {k: methods.spec(name).param(k).check(v) for k, v in values.items()}
    except KeyError as exc:
        known = ", ".join(p.name for p in methods.spec(name).params) or "none"
        raise CliError(f"method {name!r} has no parameter {exc.args[0]!r}; its parameters: {known}") from None
    except ValueError as exc:
        raise CliError(str(exc)) from None
    return dataclasses.replace(s, method=method_with(s.method, name, **checked))


def load(path: str, method: str | None = None, beta: float | None = None, params=None, precision=None):
    from .. import methods
    from ..io import session as sessions

    s = sessions.load(path)
    for _role, photo in s.missing.items():
        if os.path.lexists(photo):  # there, but a folder, a FIFO, a device, a dangling link
            from ..limits import check_regular_file

            check_regular_file(photo)
    if s.missing:
        names = ", ".join(f"the {role} photo {p}" for role, p in s.missing.items())
        raise CliError(f"cannot find {names} (open the session in the app to relink it)")
    if method is not None and method not in methods.names():
        raise CliError(f"unknown method {method!r}; known: {', '.join(methods.names())}")
    if method is not None or params or precision is not None:
        s = method_options(s, method, params, precision)
    if beta is not None:
        s = dataclasses.replace(s, method=dataclasses.replace(s.method, beta=beta))
    return s


def check_output(out: Path, overwrite: bool, inputs, kinds=("image",)) -> Path:
    """The shared output guard (:mod:`asapcore.io.outputs`): inputs are the job's photos and session."""
    from ..io.outputs import check_output

    return check_output(out, overwrite=overwrite, protected=inputs, kinds=kinds)



def solve(s):
    """The session's transform from the method registry (the quad grid's Warp behind the presets)."""
    from ..methods.for_session import solve_session

    try:
        return solve_session(s)
    except ValueError as exc:  # a method parameter out of range, from the registry
        raise CliError(str(exc)) from None


def solved(s, args, err_stream, warper=None):
    """Solve the session; contradicting pairs get a one-line warning, or exit 2 with --strict."""
    if warper is None:
        warp = solve(s)  # the registry: the session's own method
    else:  # ``rephoto info`` on a grid preset reports the Warper's own figures
        try:
            warp = warper.solve(s.enabled_pairs())
        except MemoryError:
            raise CliError("not enough memory to solve these lines and points; use fewer cells or lines") from None
    if warp.conflicts:
        worst = sorted(warp.conflicts, key=lambda i: -warp.conflicts[i])
        names = ", ".join(f"{i} ({warp.conflicts[i]:.2g} px)" for i in worst)
        if held_against_folding(warp):
            line = f"pairs {names} are held only within those misses: holding them exactly would fold the photo"
        else:
            line = f"pairs {names} contradict each other; they are met in the least-squares sense"
        if getattr(args, "strict", False):
            raise CliError(f"{line} (--strict: nothing written)")
        print(f"rephoto: warning: {line}", file=err_stream)
    return warp


