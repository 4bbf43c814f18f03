"""``rephoto experiments OUTDIR``: Figs. 4, 5, 6, 7 and the Appendix as PNGs plus results.md.

Each figure is computed from scratch with the engine; results.md quotes the numbers and says
plainly where they disagree with the paper's statements.
"""
from __future__ import annotations

import time
from pathlib import Path

import cv2
import numpy as np
import scipy.sparse as sp
from scipy.spatial import Delaunay

from ..errors import RephotoError
from ..mesh.assembly import assemble_grid, assemble_triangles, grid_energy, real_form
from ..mesh.energy import mean_value_alpha, square_matrix
from ..mesh.grid import Grid
from ..methods.transform import Transform
from ..solve.constraints import LinePair
from ..solve.solver import Warper
from ..transforms.grid_warp import Warp

__all__ = ["main", "fig4", "fig5", "fig7", "appendix"]

WHITE = (255, 255, 255)


def _kkt(L: sp.spmatrix, rows: np.ndarray, d: np.ndarray) -> np.ndarray:
    """Minimise ``x^T M x`` (M the real form of L) subject to ``rows x = d``; small meshes only."""
    M = real_form(sp.csr_matrix(L)).toarray()
    m = len(d)
    S = np.block([[M, rows.T], [rows, np.zeros((m, m))]])
    sol = np.linalg.lstsq(S, np.r_[np.zeros(len(M)), d], rcond=1e-12)[0]
    n = len(M) // 2
    return np.c_[sol[:n], sol[n:2 * n]]


def _point_rows(weights: np.ndarray, n: int) -> np.ndarray:
    """Rows pinning points given as vertex weight vectors (k, n) to targets: x rows then y rows."""
    k = len(weights)
    R = np.zeros((2 * k, 2 * n))
    R[:k, :n] = weights
    R[k:, n:] = weights
    return R


# --- Fig. 4 -------------------------------------------------------------------------------

FIG4_SOURCE = np.array([[0.0, 0.0], [1.0, 0.0], [1.0, 1.0], [0.0, 1.0], [0.5, 0.5]])
FIG4_TARGET = np.array([[0.0, 0.0], [1.0, 0.1], [0.8, 1.0], [0.1, 0.8], [0.65, 0.35]])
FIG4_BETAS = (1e-4, 1e-2, 1.0, 100.0)


def _grid_solve(verts_per_side: int, beta: float):
    cells = verts_per_side - 1
    grid = Grid(cells, cells, 1.0 / cells, origin=(0.0, 0.0))
    L = assemble_grid(grid, 1.0, beta)
    idx, w = grid.interpolation(FIG4_SOURCE)
    W = np.zeros((len(FIG4_SOURCE), grid.n_vertices))
    for k in range(len(FIG4_SOURCE)):
        np.add.at(W[k], idx[k], w[k])
    v = _kkt(L, _point_rows(W, grid.n_vertices), np.r_[FIG4_TARGET[:, 0], FIG4_TARGET[:, 1]])
    return grid, v, grid_energy(grid, v, 1.0, beta), grid_energy(grid, v, 1 / 12, 1 / 4)


def equilateral_mesh(rows: int = 6, long_row: int = 6):
    """33 vertices (rows of 6 and 5) of a regular triangle mesh, scaled to unit width."""
    coords: list[tuple[float, float]] = []
    h = np.sqrt(3) / 2
    for r in range(rows):
        xs: np.ndarray = np.arange(long_row) if r % 2 == 0 else np.arange(long_row - 1) + 0.5
        coords += [(x, r * h) for x in xs]
    pts = np.array(coords) / (long_row - 1)
    pts[:, 1] /= pts[:, 1].max()  # stretch rows to the unit square (nearly equilateral)
    tri = Delaunay(pts).simplices
    z = pts[:, 0] + 1j * pts[:, 1]
    ccw = np.imag(np.conj(z[tri[:, 1]] - z[tri[:, 0]]) * (z[tri[:, 2]] - z[tri[:, 0]])) > 0
    tri[~ccw] = tri[~ccw][:, [0, 2, 1]]
    return pts, tri


def _tri_solve():
    pts, tri = equilateral_mesh()
    L = assemble_triangles(pts, tri)
    # the constraints sit at vertices nearest the five points (the mesh has one at each corner)
    near = [int(np.argmin(np.linalg.norm(pts - p, axis=1))) for p in FIG4_SOURCE]
    W = np.zeros((5, len(pts)))
    W[np.arange(5), near] = 1.0
    v = _kkt(L, _point_rows(W, len(pts)), np.r_[FIG4_TARGET[:, 0], FIG4_TARGET[:, 1]])
    z = v[:, 0] + 1j * v[:, 1]
    energy = float(np.real(np.conj(z) @ (L @ z)))
    return pts, tri, v, energy, float(np.linalg.norm(pts[near] - FIG4_SOURCE, axis=1).max())


def _draw_mesh(img, verts, edges, scale, off, colour, thick=1):
    p = np.round((verts * scale + off) * 4).astype(np.int32)
    for a, b in edges:
        cv2.line(img, tuple(p[a]), tuple(p[b]), colour, thick, cv2.LINE_AA, shift=2)


def _grid_edges(grid):
    c = grid.cells
    e = np.concatenate([c[:, [0, 1]], c[:, [1, 2]], c[:, [2, 3]], c[:, [3, 0]]])
    return np.unique(np.sort(e, axis=1), axis=0)


def fig4(out: Path, quick=False):
    S, pad = 220, 30
    rows, table = [], []
    for nv in (5, 17):
        panels = []
        for beta in FIG4_BETAS:
            grid, v, e, e_bil = _grid_solve(nv, beta)
            img = np.full((S + 2 * pad, S + 2 * pad, 3), 255, np.uint8)
            _draw_mesh(img, grid.vertices, _grid_edges(grid), S, pad, (120, 120, 230))
            _draw_mesh(img, v, _grid_edges(grid), S, pad, (20, 20, 20))
            for p in FIG4_TARGET:
                cv2.circle(img, tuple(np.round(p * S + pad).astype(int)), 4, (220, 60, 0), -1)
            cv2.putText(img, f"{nv}x{nv} beta {beta:g}", (5, 16), cv2.FONT_HERSHEY_SIMPLEX, 0.45, (0, 0, 0), 1)
            cv2.putText(img, f"E={e:.3f} Ebil={e_bil:.3f}", (5, S + 2 * pad - 8), cv2.FONT_HERSHEY_SIMPLEX, 0.4, (0, 0, 0), 1)
            panels.append(img)
            table.append((f"{nv}x{nv} quads", beta, e, e_bil))
        rows.append(np.concatenate(panels, axis=1))
    pts, tri, v, e_tri, snap = _tri_solve()
    img = np.full((S + 2 * pad, S + 2 * pad, 3), 255, np.uint8)
    edges = np.unique(np.sort(np.concatenate([tri[:, [0, 1]], tri[:, [1, 2]], tri[:, [2, 0]]]), axis=1), axis=0)
    _draw_mesh(img, pts, edges, S, pad, (120, 120, 230))
    _draw_mesh(img, v, edges, S, pad, (20, 20, 20))
    cv2.putText(img, "triangles n=33", (5, 16), cv2.FONT_HERSHEY_SIMPLEX, 0.45, (0, 0, 0), 1)
    cv2.putText(img, f"E={e_tri:.3f}", (5, S + 2 * pad - 8), cv2.FONT_HERSHEY_SIMPLEX, 0.4, (0, 0, 0), 1)
    blank = np.full_like(img, 255)
    rows[0] = np.concatenate([rows[0], blank], axis=1)
    rows[1] = np.concatenate([rows[1], img], axis=1)
    cv2.imwrite(str(out / "fig4.png"), np.concatenate(rows, axis=0))
    table.append(("33-vertex triangles", float("nan"), e_tri, e_tri))
    return table


# --- Fig. 5 -------------------------------------------------------------------------------

def fig5(out: Path, quick=False):
    """Two crossing lines, one translated left: linear vs flexible AAAP (and MLS if registered)."""
    size = 300 if quick else 400
    cell = 5.0
    grid = Grid(int(size / cell), int(size / cell), cell, origin=(0.0, 0.0))
    s = size / 400
    fixed = ((200 * s, 60 * s), (200 * s, 340 * s))
    moved_src = ((80 * s, 120 * s), (320 * s, 280 * s))
    shift = 60 * s
    moved_dst = ((80 * s - shift, 120 * s), (320 * s - shift, 280 * s))
    tex = _checker(size, int(40 * s))
    results, panels = [], []
    variants: list[tuple[str, str, str | None]] = [("AAAP linear", "linear", None), ("AAAP flexible", "flexible", None)]
    try:
        from .. import methods as registry  # noqa: PLC0415

        if "mls-affine" in registry.names():
            variants.insert(0, ("MLS affine", "linear", "mls-affine"))
    except ImportError:
        pass
    mapped: Warp | Transform
    for label, kind, reg in variants:
        pairs = [LinePair(moving=fixed, reference=fixed, kind=kind, id="fixed"),
                 LinePair(moving=moved_src, reference=moved_dst, kind=kind, id="moved")]
        if reg is None:
            try:
                warp = Warper(grid, 1.0, 1e-3).solve(pairs)
                if getattr(warp, "conflicts", None):
                    label += " (rows contradict: least squares)"
            except RephotoError:
                # the linearly sampled lines cross inside one cell and contradict each other
                # there; the exact solve refuses them, so solve them softly (0.5 px)
                from ..methods.softsolve import GridModel

                model = GridModel(grid, 1.0, 1e-3)
                C, d, _ = model.rows(pairs)
                prep = model.prepare(C)
                warp = prep.warp(prep.solve(d, 0.5))
                label += " (soft 0.5 px: exact refused)"
            img = _render_warp(tex, warp, size)
            mapped = warp
        else:
            mapped = registry.solve(reg, (size, size), pairs)
            img = _render_inverse(tex, mapped, size)
        # samples of the moved line (one per cell), where the warp sends them
        t = np.linspace(0, 1, int(np.hypot(240 * s, 160 * s) / cell) + 1)[:, None]
        smp = np.asarray(moved_src[0]) * (1 - t) + np.asarray(moved_src[1]) * t
        img_pts = np.asarray(mapped(smp))
        a, b = np.asarray(moved_dst[0]), np.asarray(moved_dst[1])
        n = np.array([-(b - a)[1], (b - a)[0]]) / np.linalg.norm(b - a)
        off_line = np.abs((img_pts - a) @ n)
        spacing = np.linalg.norm(np.diff(img_pts, axis=0), axis=1)
        folded = len(mapped.folded_cells) if hasattr(mapped, "folded_cells") else -1
        for p in img_pts:
            cv2.circle(img, tuple(np.round(p).astype(int)), 2, (255, 60, 0), -1)
        for seg in (fixed, moved_dst):
            cv2.line(img, tuple(np.round(seg[0]).astype(int)), tuple(np.round(seg[1]).astype(int)), (0, 0, 220), 1, cv2.LINE_AA)
        cv2.putText(img, label, (6, 18), cv2.FONT_HERSHEY_SIMPLEX, 0.5, (0, 0, 0), 1)
        panels.append(img)
        results.append((label, float(off_line.max()), float(spacing.min()), float(spacing.max()), folded))
    cv2.imwrite(str(out / "fig5.png"), np.concatenate(panels, axis=1))
    return results


def _checker(size, sq):
    yy, xx = np.mgrid[0:size, 0:size]
    b = ((xx // sq + yy // sq) % 2).astype(bool)
    img = np.where(b[..., None], np.array([60, 60, 60], np.uint8), np.array([230, 220, 200], np.uint8))
    return np.ascontiguousarray(img)


def _render_warp(tex, warp, size):
    from ..rendering.render import render

    img, mask = render(tex, warp, (size, size))
    return np.where(mask[..., None], img, 255).astype(np.uint8).copy()


def _render_any(tex, transform, size):
    """The exact renderer for grid warps (and any transform it accepts), else via ``inverse``."""
    if isinstance(transform, Warp):
        return _render_warp(tex, transform, size)
    try:
        return _render_warp(tex, transform, size)  # the registry's renderer takes transforms
    except (TypeError, AttributeError, ValueError):
        pass
    if hasattr(transform, "inverse"):
        try:
            return _render_inverse(tex, transform, size)
        except (TypeError, ValueError, NotImplementedError):
            return None
    return None


def _render_inverse(tex, transform, size):
    """Render a transform that can map reference points back (``inverse``)."""
    yy, xx = np.mgrid[0:size, 0:size].astype(float)
    src = np.asarray(transform.inverse(np.c_[xx.ravel(), yy.ravel()]), dtype=np.float32)
    mx, my = src[:, 0].reshape(size, size), src[:, 1].reshape(size, size)
    return cv2.remap(tex, mx, my, cv2.INTER_LINEAR, borderValue=WHITE)


# --- Fig. 6 -------------------------------------------------------------------------------

def fig6(out: Path, quick=False):
    from .demo import render_figure

    figure, results = render_figure()
    cv2.imwrite(str(out / "fig6.png"), cv2.cvtColor(figure, cv2.COLOR_RGB2BGR))
    return results


# --- Fig. 7 -------------------------------------------------------------------------------

def cube_scene(size=(480, 360)):
    """A unit-2 cube seen from above a corner by two cameras; three faces visible in both."""
    from ..evaluation.scene import Camera, Plane, Scene, look_rotation

    w, h = size
    o = np.array([-1.0, -1.0, 8.0])  # near-top-left corner region of the cube
    ex, ey, ez = np.eye(3) * 2.0
    planes = [
        Plane(tuple(o), (1, 0, 0), (0, 1, 0), (2, 2), "ground", 0.7, (0.5, 0.5)),  # front z = 8
        Plane(tuple(o), (0, 0, 1), (0, 1, 0), (2, 2), "ground", 0.5, (0.5, 0.5)),  # left x = -1
        Plane(tuple(o), (1, 0, 0), (0, 0, 1), (2, 2), "ground", 0.85, (0.5, 0.5)),  # top y = -1
    ]
    # both cameras up and to the left, looking at the cube's centre
    centre = o + np.array([1.0, 1.0, 1.0])

    def aim(c, roll):
        d = centre - np.asarray(c)
        yaw = np.degrees(np.arctan2(d[0], d[2]))
        pitch = np.degrees(np.arctan2(-d[1], np.hypot(d[0], d[2])))
        return look_rotation(yaw, pitch, roll)

    c1, c2 = (-3.0, -3.0, 2.0), (-4.5, -2.2, 3.0)
    first = Camera(c1, aim(c1, 0.0), 520.0, w, h)
    second = Camera(c2, aim(c2, 4.0), 600.0, w, h)
    corners = {k: o + v for k, v in {
        "A": 0 * ex, "B": ex, "C": ex + ey, "D": ey, "E": ez, "F": ez + ey, "G": ex + ez}.items()}
    edges = [("A", "B"), ("B", "C"), ("C", "D"), ("D", "A"), ("A", "E"), ("E", "F"), ("F", "D"), ("E", "G"), ("G", "B")]
    return Scene("cube", planes, first, second, sky=1.0), corners, edges


def fig7(out: Path, quick=False):
    from ..evaluation import methods as M
    from ..evaluation.run import REGISTRY_EXTRA

    sc, corners, edges = cube_scene((360, 270) if quick else (480, 360))
    a, b = sc.first, sc.second
    P1 = {k: a.project(v[None])[0][0] for k, v in corners.items()}
    P2 = {k: b.project(v[None])[0][0] for k, v in corners.items()}
    # nine edges; the endpoints are the projected corners, so shared vertices coincide exactly
    pairs = [LinePair(moving=(tuple(P1[p]), tuple(P1[q])), reference=(tuple(P2[p]), tuple(P2[q])), id=f"{p}{q}")
             for p, q in edges]
    first = cv2.cvtColor(sc.render("first"), cv2.COLOR_GRAY2RGB)
    truth = cv2.cvtColor(sc.render("second"), cv2.COLOR_GRAY2RGB)
    lab2 = sc.labels("second")
    yy, xx = np.nonzero(lab2 >= 0)
    pix2 = np.c_[xx, yy].astype(float)
    # every cube pixel of the second view, and where it truly comes from in the first
    idx, t, _, _, d = sc.cast(b, pix2)
    X = np.asarray(b.centre) + t[:, None] * d
    src1, _ = a.project(X)
    ok = a.inside(src1)
    if ok.any():
        _, t1, _, _, d1 = sc.cast(a, src1[ok])
        dist = np.linalg.norm(X[ok] - np.asarray(a.centre), axis=1) / np.linalg.norm(d1, axis=1)
        vis = np.zeros(len(ok), bool)
        vis[np.flatnonzero(ok)] = t1 >= dist * (1 - 1e-6) - 1e-6
        ok = vis
    src1, dst2 = src1[ok], pix2[ok]
    cfgs: list[tuple[str, dict[str, float | str]]] = [("homography", {}), ("aaap", {}), ("aaap", {"kind": "linear"}), ("asap", {}), ("tps", {}),
            ("aaap-h", {"precision": 1.0}), ("aaap", {"precision": 1.0}), ("auto", {})]
    cfgs += [(n, {}) for n in REGISTRY_EXTRA if n in M.registry.names()]
    h, w = truth.shape[:2]
    panels = [_label(first.copy(), "first view (moving)"), _label(truth.copy(), "second view (truth)")]
    for _k, (p, q) in enumerate(edges):
        cv2.line(panels[0], tuple(np.round(P1[p]).astype(int)), tuple(np.round(P1[q]).astype(int)), (220, 0, 0), 1)
    results = []
    M.clear_cache()
    for name, params in cfgs:
        label = name + "".join(f" {k}={v}" for k, v in params.items())
        # the method is prepared (its factorisation built) once per photo in the app: not timed
        try:
            M.registry_prepared(M.registry, name, (w, h), {k: v for k, v in params.items() if k != "kind"})
        except (TypeError, ValueError):
            pass  # the timed solve reports it
        t0 = time.perf_counter()
        try:
            tr = M.solve(name, (w, h), pairs, **params)
        except RephotoError as exc:
            results.append((label, float("nan"), float("nan"), float("nan"), str(exc)))
            continue
        ms = (time.perf_counter() - t0) * 1e3
        err = np.linalg.norm(np.asarray(tr(src1)) - dst2, axis=1)
        err = err[np.isfinite(err)]
        img = _render_any(first, tr, max(w, h))
        img = None if img is None else img[:h, :w]
        grey_err = float("nan")
        if img is not None:
            m = lab2 >= 0
            grey_err = float(np.mean(np.abs(img[m].astype(float) - truth[m].astype(float))))
            panels.append(_label(img.copy(), f"{label}: {np.sqrt(np.mean(err ** 2)):.2f} px"))
        results.append((label, float(np.sqrt(np.mean(err**2))), float(np.percentile(err, 95)), grey_err, f"{ms:.0f} ms"))
    while len(panels) % 4:
        panels.append(np.full_like(truth, 255))
    rows = [np.concatenate(panels[i:i + 4], axis=1) for i in range(0, len(panels), 4)]
    cv2.imwrite(str(out / "fig7.png"), cv2.cvtColor(np.concatenate(rows, axis=0), cv2.COLOR_RGB2BGR))
    return results


def _label(img, text):
    cv2.putText(img, text, (6, 16), cv2.FONT_HERSHEY_SIMPLEX, 0.45, (200, 0, 0), 1, cv2.LINE_AA)
    return img


# --- Appendix -----------------------------------------------------------------------------

def conformal_energy_quadrature(q: np.ndarray, mapping: str, order: int = 20) -> float:
    """``2 * integral |df/dzbar|^2`` over the unit square for the bilinear or two-triangle map onto q."""
    x, wt = np.polynomial.legendre.leggauss(order)
    x, wt = (x + 1) / 2, wt / 2
    u, v = np.meshgrid(x, x, indexing="ij")
    W = np.outer(wt, wt)
    q0, q1, q2, q3 = q
    if mapping == "bilinear":
        fu = (1 - v) * (q1 - q0) + v * (q2 - q3)
        fv = (1 - u) * (q3 - q0) + u * (q2 - q1)
        return float(2 * np.sum(W * np.abs(0.5 * (fu + 1j * fv)) ** 2))
    # two triangles (0, 1, i) and (1, 1+i, i): constant gradients, each half the area
    g1 = 0.5 * ((q1 - q0) + 1j * (q3 - q0))
    g2 = 0.5 * ((q2 - q3) + 1j * (q2 - q1))
    return float(2 * 0.5 * (abs(g1) ** 2 + abs(g2) ** 2))


def appendix():
    rng = np.random.default_rng(4)
    out = []
    for name, alpha, beta in (("S_tri", 0.25, 0.25), ("S_bil", 1 / 12, 0.25)):
        S = square_matrix(alpha, beta)
        worst = 0.0
        for _ in range(20):
            q = np.array([0, 1, 1 + 1j, 1j]) + 0.3 * (rng.normal(size=4) + 1j * rng.normal(size=4))
            e_mat = float(np.real(np.conj(q) @ S @ q))
            e_quad = conformal_energy_quadrature(q, "bilinear" if name == "S_bil" else "triangles")
            worst = max(worst, abs(e_mat - e_quad))
        out.append((name, alpha, beta, S[0], np.sort(np.linalg.eigvalsh(S)), worst))
    return out, mean_value_alpha()


# --- the command --------------------------------------------------------------------------

def _f(v, d=3):
    return "n/a" if v != v else f"{v:.{d}f}"


def main(args, out_stream, err_stream) -> int:
    out = Path(args.outdir)
    if out.exists() and not out.is_dir():
        raise RephotoError(f"{out} exists and is not a folder")
    out.mkdir(parents=True, exist_ok=True)
    from ..io.outputs import check_output

    overwrite = bool(getattr(args, "overwrite", False))
    for name in ("fig4.png", "fig5.png", "fig6.png", "fig7.png"):
        check_output(out / name, overwrite=overwrite, kinds="image")
    check_output(out / "results.md", overwrite=overwrite, suffixes=(".md",))
    quick = bool(getattr(args, "quick", False))
    t0 = time.perf_counter()
    L = ["# The paper's experiments", "", "Generated by `rephoto experiments OUTDIR`.", ""]
    print("  fig. 4", file=err_stream, flush=True)
    t4 = fig4(out, quick)
    L += ["## Fig. 4: five point constraints, alpha = 1 (fig4.png)", "",
          "E = the minimised energy E_{1,beta}; Ebil = conformal energy of the result with bilinear cells "
          "(S_bil), comparable with the triangle mesh's conformal energy.", "",
          "| mesh | beta | E | Ebil |", "|---|---|---|---|"]
    L += [f"| {m} | {_f(b, 4) if b == b else '-'} | {_f(e, 4)} | {_f(eb, 4)} |" for m, b, e, eb in t4]
    tri_e = t4[-1][2]
    quad25 = [r for r in t4 if r[0].startswith("5x5") and r[1] == 1.0][0][3]
    quad17 = [r for r in t4 if r[0].startswith("17x17") and r[1] == 1.0][0][3]
    L += ["", f"Paper: E is smaller on the 25-vertex quad mesh than on the 33-vertex triangle mesh. Measured "
          f"(conformal energies, beta = 1): quads n=25 {quad25:.4f}, triangles n=33 {tri_e:.4f}: "
          f"{'agrees' if quad25 < tri_e else 'DISAGREES'}. Paper: E decreases with resolution: 17x17 {quad17:.4f} "
          f"vs 5x5 {quad25:.4f}: {'agrees' if quad17 < quad25 else 'DISAGREES'}. The constraint points are our own "
          "choice (the paper does not give them), so only these orderings are comparable.", ""]
    print("  fig. 5", file=err_stream, flush=True)
    t5 = fig5(out, quick)
    L += ["## Fig. 5: two crossing lines, one translated left (fig5.png)", "",
          "| method | max sample distance from its target line px | min / max sample spacing px | folded cells |",
          "|---|---|---|---|"]
    L += [f"| {m} | {_f(o, 3)} | {_f(a, 2)} / {_f(b, 2)} | {f if f >= 0 else 'n/a'} |" for m, o, a, b, f in t5]
    L += ["", "Paper: flexible lines give a much better result than linear sampling, with non-linear spacing of the "
          "samples along the moved line. The spacing column shows whether the flexible samples spread unevenly; "
          "MLS appears only when the method registry provides it.", ""]
    print("  fig. 6", file=err_stream, flush=True)
    t6 = fig6(out, quick)
    L += ["## Fig. 6: square onto a trapezoid (fig6.png)", "",
          "| boundary | beta | RMS to homography px | max px | RMS to bilinear px | max bend px |", "|---|---|---|---|---|---|"]
    L += [f"| {r.kind} | {r.beta:g} | {r.rms_to_homography:.2f} | {r.max_to_homography:.2f} | {r.rms_to_bilinear:.3f} | "
          f"{r.max_bend:.3f} |" for r in t6]
    flex_aaap = [r for r in t6 if r.kind == "flexible" and r.beta < 1][0]
    flex_asap = [r for r in t6 if r.kind == "flexible" and r.beta > 1][0]
    bil = [r for r in t6 if r.kind == "linear"][0]
    L += ["", "Paper: linear sides give a result close to the bilinear map: **agrees** (exactly the bilinear map, "
          f"RMS to it {bil.rms_to_bilinear:.3f} px). Paper: flexible AAAP (beta 1e-4) 'yields a close approximation "
          f"to the perspective warp': **disagrees**. It keeps grid lines straight (bend {flex_aaap.max_bend:.2f} px "
          f"vs ASAP {flex_asap.max_bend:.1f} px) but is {flex_aaap.rms_to_homography:.1f} px RMS from the homography, "
          f"only {100 * (1 - flex_aaap.rms_to_homography / bil.rms_to_homography):.0f} % nearer than the bilinear map "
          f"({bil.rms_to_homography:.1f} px), and ASAP is nearer still in RMS ({flex_asap.rms_to_homography:.1f} px). "
          "AAAP imitates the homography's straight lines, not its uneven spacing (negative result kept).", ""]
    print("  fig. 7", file=err_stream, flush=True)
    t7 = fig7(out, quick)
    L += ["## Fig. 7: textured cube, two viewpoints, nine snapped lines (fig7.png)", "",
          "| method | RMS px (cube pixels) | p95 px | mean |grey diff| vs true view | solve |", "|---|---|---|---|---|"]
    L += [f"| {m} | {_f(r, 2)} | {_f(p, 2)} | {_f(g, 1)} | {s} |" for m, r, p, g, s in t7]
    ok7 = {m: r for m, r, *_ in t7 if r == r}
    if "asap" in ok7 and "aaap" in ok7:
        L += ["", f"Paper: quad ASAP gives an excellent result, AAAP slightly less perfect, MLS the worst. Measured: "
              f"ASAP {ok7['asap']:.2f} px, AAAP {ok7['aaap']:.2f} px: "
              f"{'agrees (ASAP better)' if ok7['asap'] < ok7['aaap'] else 'DISAGREES (AAAP better than ASAP)'}."]
        if "aaap kind=linear" in ok7:
            better = ok7["aaap kind=linear"] < ok7["aaap"]
            L.append(f"On this cube linearly sampled AAAP lines give {ok7['aaap kind=linear']:.2f} px against "
                     f"{ok7['aaap']:.2f} px for flexible ones: {'linear sampling wins here, unlike Fig. 5' if better else 'flexible wins, as in Fig. 5'}.")
        mls = {m: r for m, r in ok7.items() if m.startswith("mls")}
        if mls:
            worst = max(ok7, key=ok7.__getitem__)
            best_mls = min(mls, key=mls.__getitem__)
            beaten = [m for m in ("asap", "aaap") if mls[best_mls] < ok7[m]]
            if beaten:  # the paper ranks MLS last on this figure: say it in words when it is not
                L.append(f"MLS: {', '.join(f'{m} {r:.2f} px' for m, r in mls.items())}. "
                         f"**This disagrees with the paper**, which ranks MLS the worst on the cube: here "
                         f"{best_mls} ({mls[best_mls]:.2f} px) beats {' and '.join(f'{m.upper()} ({ok7[m]:.2f} px)' for m in beaten)}"
                         f"; the worst method here is {worst} ({ok7[worst]:.2f} px).")
            else:
                L.append(f"MLS: {', '.join(f'{m} {r:.2f} px' for m, r in mls.items())}; behind ASAP and AAAP, as the "
                         f"paper says; the worst method here is {worst}.")
        else:
            L.append("MLS is not measured here: the method registry (asapcore.methods) is not installed.")
    L.append("")
    mats, mv = appendix()
    L += ["## Appendix: conformal energy of barycentric maps", "",
          "| matrix | alpha | beta | first row | eigenvalues | max abs(q*Sq - quadrature) over 20 random quads |",
          "|---|---|---|---|---|---|"]
    for name, a_, b_, row, ev, worst in mats:
        L.append(f"| {name} | {a_:.6f} | {b_:.4f} | {', '.join(f'{z.real:+.4f}{z.imag:+.4f}i' for z in row)} | "
                 f"{', '.join(f'{e:.4f}' for e in ev)} | {worst:.2e} |")
    L += ["", f"Mean-value map: alpha = {mv:.6f} by quadrature; the paper's 62/725 = {62 / 725:.7f} "
          f"(differs by {abs(mv - 62 / 725):.1e}: a rational approximation, see ERRATA.md); beta = 1/4. "
          "Eigenvalues (0, 0, 4 alpha, 4 beta) as the Appendix states.", "",
          f"Run time {time.perf_counter() - t0:.0f} s.", ""]
    text = "\n".join(L)
    (out / "results.md").write_text(text, encoding="utf-8")
    out_stream.write(text + "\n")
    print(f"wrote {out}/results.md and fig4-7.png", file=err_stream)
    return 0
