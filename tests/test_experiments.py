"""``rephoto experiments``: the figures are written and the numbers match independent truths."""
import io

import numpy as np
import pytest

from asapcore import cli
from asapcore.experiments import run as exp


def test_appendix_matrices_equal_quadrature_and_mean_value_alpha():
    mats, mv = exp.appendix()
    for _name, alpha, beta, _row, ev, worst in mats:
        assert worst < 1e-9  # q* S q equals the integrated conformal energy
        assert np.allclose(ev, [0, 0, 4 * alpha, 4 * beta], atol=1e-12)
    assert mv == pytest.approx(0.085516, abs=2e-6) and abs(mv - 62 / 725) < 1e-5


def test_equilateral_mesh_has_33_vertices_and_regular_triangles():
    pts, tri = exp.equilateral_mesh()
    assert len(pts) == 33
    z = pts[:, 0] + 1j * pts[:, 1]
    e = np.abs(z[tri] - z[np.roll(tri, 1, axis=1)])
    ratio = e.max(axis=1) / e.min(axis=1)
    # all but the side triangles filling the ragged borders are nearly equilateral (the rows
    # are stretched by 2/sqrt(3) to fill the unit square)
    assert np.sum(ratio < 1.2) >= 40 and len(tri) == 49


def test_cube_edges_are_carried_exactly():
    """The nine lines' reference endpoints are the cube corners seen by the second camera."""
    sc, corners, edges = exp.cube_scene((240, 180))
    assert len(edges) == 9 and len({c for e in edges for c in e}) == 7
    X = np.array([corners["C"]])
    uv, ok = sc.visible_in_second(X, np.array([0]))
    P = sc.second.K @ np.c_[sc.second.R, -sc.second.R @ np.asarray(sc.second.centre)]
    q = P @ np.r_[X[0], 1.0]
    assert ok[0] and np.allclose(uv[0], q[:2] / q[2])


def test_experiments_command_writes_figures_and_table(tmp_path):
    out, err = io.StringIO(), io.StringIO()
    code = cli.main(["experiments", str(tmp_path / "exp"), "--quick"], out, err)
    assert code == 0, err.getvalue()
    for f in ("fig4.png", "fig5.png", "fig6.png", "fig7.png", "results.md"):
        assert (tmp_path / "exp" / f).stat().st_size > 1000
    md = (tmp_path / "exp" / "results.md").read_text()
    for section in ("Fig. 4", "Fig. 5", "Fig. 6", "Fig. 7", "Appendix"):
        assert f"## {section}" in md
    # Fig. 7: the paper ranks MLS the worst on the cube; the text says so plainly when it is not
    fig7 = md.split("## Fig. 7")[1].split("## Appendix")[0]
    rms = {}
    for row in fig7.splitlines():
        cells = [c.strip() for c in row.split("|")[1:-1]]
        if len(cells) == 5 and cells[0] not in ("method", "---"):
            try:
                rms[cells[0]] = float(cells[1])
            except ValueError:
                pass
    best_mls = min(v for k, v in rms.items() if k.startswith("mls"))
    if best_mls < rms["asap"] or best_mls < rms["aaap"]:
        assert "disagrees with the paper" in fig7
    else:
        assert "as the paper says" in fig7
    # flexible lines hold the moved line's samples on it; linear sampling cannot (Fig. 5)
    rows = {r[0]: r for r in exp.fig5(tmp_path, quick=True)}
    flex = rows["AAAP flexible"]
    assert flex[1] < 0.05 and flex[4] == 0


def test_experiments_refuses_a_file_as_folder(tmp_path):
    f = tmp_path / "x.txt"
    f.write_text("keep")
    out, err = io.StringIO(), io.StringIO()
    assert cli.main(["experiments", str(f)], out, err) == 2
    assert f.read_text() == "keep"


def test_experiments_never_overwrite_without_asking(tmp_path):
    (tmp_path / "fig5.png").write_bytes(b"mine")
    out, err = io.StringIO(), io.StringIO()
    assert cli.main(["experiments", str(tmp_path), "--quick"], out, err) == 2
    assert "--overwrite" in err.getvalue() and (tmp_path / "fig5.png").read_bytes() == b"mine"
