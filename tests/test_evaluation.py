"""The ground-truth evaluation: data directions, scene geometry, solvers and the command."""
import io
from pathlib import Path

import numpy as np
import pytest

from asapcore import Grid, LinePair, Warper, cli
from asapcore.evaluation import cases, data, lines, methods, scene
from asapcore.methods import softsolve

DATA = Path(__file__).resolve().parents[1].parent / "shared" / "data"
needs_data = pytest.mark.skipif(not (DATA / "hpatches_v_dogman").is_dir(), reason="shared data folder absent")


@needs_data
def test_cmp_direction_maps_a_to_b_on_the_manual_points():
    """The CMP model maps B -> A; the loader's H must send the 8 manual A points onto B."""
    pair = next(p for p in data.planar_pairs(DATA, sets=("cmp",)) if p.name.startswith("adam"))
    rows = np.loadtxt(DATA / "cmp_homogr_subset" / "adam_pts.txt")
    gt = rows[rows[:, 6] == 1]
    err = np.linalg.norm(data.apply_homography(pair.H, gt[:, 0:2]) - gt[:, 3:5], axis=1)
    assert err.max() < 3.0
    wrong = np.linalg.norm(data.apply_homography(np.linalg.inv(pair.H), gt[:, 0:2]) - gt[:, 3:5], axis=1)
    assert wrong.max() > 30.0


def test_read_matrix_without_xml_prolog(tmp_path):
    f = tmp_path / "H"
    f.write_text("<opencv_storage><H type_id='opencv-matrix'><data>1 2 3 4 5 6 7 8 9</data></H></opencv_storage>")
    assert np.array_equal(data.read_matrix(f), np.arange(1, 10).reshape(3, 3))
    f.write_text("1 2 3")
    with pytest.raises(data.DataError, match="3 numbers"):
        data.read_matrix(f)


def test_scene_correspondence_is_the_plane_induced_homography():
    """Pixels on one plane must move by H = K2 R2 (I - (c2 - c1) n^T / (n . (p0 - c1))) R1^T K1^-1."""
    sc = scene.default_scenes(200, 150)[0]
    a, b = sc.first, sc.second
    rng = np.random.default_rng(1)
    px = rng.uniform([0, 0], [199, 149], size=(400, 2))
    uv, ok = sc.correspondences(px)
    idx = sc.cast(a, px)[0]
    checked = 0
    for k, pl in enumerate(sc.planes):
        m = ok & (idx == k)
        if m.sum() < 5:
            continue
        n = pl.normal
        c1, c2 = np.asarray(a.centre), np.asarray(b.centre)
        dist = n @ (np.asarray(pl.origin) - c1)
        # X = c1 + s r (r = R1^T K1^-1 p);  x2 ~ K2 R2 (X - c2) = K2 R2 (I - (c2 - c1) n^T / dist) s r
        H = b.K @ b.R @ (np.eye(3) - np.outer(c2 - c1, n) / dist) @ a.R.T @ np.linalg.inv(a.K)
        assert np.allclose(data.apply_homography(H, px[m]), uv[m], atol=1e-6)
        checked += 1
    assert checked >= 2


def test_camera_projection_matches_the_matrix_form():
    cam = scene.Camera((1.0, -2.0, 0.5), scene.look_rotation(10, -5, 3), 640.0, 300, 200)
    X = np.array([[0.0, 0.0, 10.0], [3.0, 1.0, 25.0]])
    P = cam.K @ np.c_[cam.R, -cam.R @ np.asarray(cam.centre)]
    q = np.c_[X, np.ones(2)] @ P.T
    uv, depth = cam.project(X)
    assert np.allclose(uv, q[:, :2] / q[:, 2:3])
    # a ray through a pixel passes through the point that projects there
    r = cam.rays(uv)
    assert np.allclose(np.cross(r, X - np.asarray(cam.centre)), 0, atol=1e-9)


def test_noise_keeps_shared_endpoints_shared():
    seg = np.array([[[0, 0], [100, 0]], [[100, 0], [100, 80]], [[10, 50], [60, 70]]], dtype=float)
    mv, rf = lines.add_noise(seg, seg + 5, 1.0, np.random.default_rng(0))
    assert np.array_equal(mv[0, 1], mv[1, 0]) and np.array_equal(rf[0, 1], rf[1, 0])
    assert not np.allclose(mv, seg) and not np.allclose(rf, seg + 5)
    assert np.std(rf - (seg + 5)) == pytest.approx(1.0, abs=0.8)


def test_snap_merges_close_endpoints_only():
    seg = np.array([[[0, 0], [100, 0]], [[101, 1], [100, 80]], [[10, 50], [60, 70]]], dtype=float)
    s = lines.snap_endpoints(seg, tolerance=3.0)
    assert np.array_equal(s[0, 1], s[1, 0]) and np.allclose(s[0, 1], [100.5, 0.5])
    assert np.array_equal(s[2], seg[2])


def _square_pairs(H, kind="flexible"):
    pts = np.array([[60, 50], [560, 40], [580, 400], [40, 420], [300, 200], [200, 330]], float)
    seg = np.array([[pts[0], pts[1]], [pts[1], pts[2]], [pts[2], pts[3]], [pts[3], pts[0]], [pts[4], pts[5]], [pts[0], pts[2]]])
    return lines.make_pairs(seg, data.apply_homography(H, seg.reshape(-1, 2)).reshape(seg.shape), kind)


H_TEST = np.array([[1.05, 0.08, 12.0], [-0.03, 0.97, 20.0], [2e-4, -1e-4, 1.0]])


def test_hard_grid_solve_equals_the_engine():
    """The evaluation's Schur solve with sigma = 0 is problem (4): it must match the Warper."""
    pairs = _square_pairs(H_TEST)
    grid = Grid.for_image(640, 480, cells=24)
    ref = Warper(grid, 1.0, 1e-3).solve(pairs)
    model = softsolve.GridModel(grid, 1.0, 1e-3)
    C, d, _ = model.rows(pairs)
    v = model.prepare(C).solve(d, 0.0)
    assert np.abs(v - ref.vertices).max() < 1e-6


def test_aaap_h_reproduces_a_homography_and_soft_tends_to_it():
    pairs = _square_pairs(H_TEST)
    grid = Grid.for_image(640, 480, cells=24)
    truth = data.apply_homography(H_TEST, grid.vertices)
    model = softsolve.GridModel(grid, 1.0, 1e-3)
    C, d, _ = model.rows(pairs)
    prep = model.prepare(C)
    H = softsolve.fit_homography(*softsolve.homography_points(pairs))
    assert np.abs(H / H[2, 2] - H_TEST).max() < 1e-5
    # exact up to the bilinear cells: H-mapped vertices interpolate the H-image of a line to
    # within ~0.02 px at 27 px cells, and the soft affine modes spread that a little
    err = np.abs(prep.solve(d, 0.0, H) - truth).max()
    assert err < 0.3
    plain = Warper(grid, 1.0, 1e-3).solve(pairs).vertices
    assert np.abs(plain - truth).max() > 10 * err  # plain AAAP is far from it
    # with contradicting (noisy) lines, a huge sigma leaves the fitted homography unbent: only
    # the similarity motions (free in the energy) still follow the rows
    noisy = lines.make_pairs(*lines.add_noise(
        np.array([p.moving for p in pairs]), np.array([p.reference for p in pairs]), 2.0, np.random.default_rng(3)))
    C, d, _ = model.rows(noisy)
    Hn = softsolve.fit_homography(*softsolve.homography_points(noisy))
    v = model.prepare(C).solve(d, 1e4, Hn)
    dv = v - data.apply_homography(Hn, grid.vertices)
    flat = np.r_[dv[:, 0], dv[:, 1]]
    assert np.abs(flat - model.N @ (model.N.T @ flat)).max() < 1e-3
    # and a small sigma holds the rows to about sigma^2 times the multipliers: close to exact
    tight = model.prepare(C).solve(d, 1e-3, Hn)
    x = np.r_[tight[:, 0], tight[:, 1]]
    assert np.abs(C @ x - d).max() < 1e-2


def test_leave_one_out_shortcut_equals_refitting():
    pairs = lines.make_pairs(*lines.add_noise(
        np.array([p.moving for p in _square_pairs(H_TEST)]),
        np.array([p.reference for p in _square_pairs(H_TEST)]), 1.0, np.random.default_rng(5)))
    grid = Grid.for_image(640, 480, cells=24)
    model = softsolve.GridModel(grid, 1.0, 1e-3)
    C, d, owner = model.rows(pairs)
    prep = model.prepare(C)
    fast = softsolve.loo_misses(prep, d, owner, 1.0)
    for k in range(len(pairs)):
        v = prep.solve(d, 1.0, None, keep=owner != k)
        x = np.r_[v[:, 0], v[:, 1]]
        assert np.allclose(fast[owner == k], (C @ x - d)[owner == k], atol=1e-8)


@needs_data
def test_homography_method_is_exact_on_a_planar_pair_with_exact_lines():
    pair = next(p for p in data.planar_pairs(DATA, sets=("hpatches",)) if p.name == "dogman 1->3")
    case = cases.planar_case(pair, 8, np.random.default_rng(0), heldout=200)
    assert len(case.segments) == 8
    # the carried segments are the ground truth's images
    assert np.allclose(case.carried.reshape(-1, 2), data.apply_homography(pair.H, case.segments.reshape(-1, 2)))
    tr = methods.solve("homography", case.size, lines.make_pairs(case.segments, case.carried))
    err = np.linalg.norm(tr(case.heldout_src) - case.heldout_dst, axis=1)
    assert np.sqrt(np.mean(err**2)) < 1e-3
    # ... and the paper's AAAP is not (the finding), so the measure can tell them apart
    aaap = methods.solve("aaap", case.size, lines.make_pairs(case.segments, case.carried))
    assert np.sqrt(np.mean(np.linalg.norm(aaap(case.heldout_src) - case.heldout_dst, axis=1) ** 2)) > 1.0


@needs_data
def test_evaluate_command_quick(tmp_path):
    out, err = io.StringIO(), io.StringIO()
    code = cli.main(["evaluate", str(DATA), "--quick", "--output-dir", str(tmp_path)], out, err)
    assert code == 0, err.getvalue()
    md = (tmp_path / "evaluation-quick.md").read_text()
    import csv

    with open(tmp_path / "evaluation-quick.csv", newline="") as f:
        rows = list(csv.DictReader(f))
    assert md.strip() == out.getvalue().strip()
    assert "## planar" in md and "## parallax" in md and "ratio to the better" in md
    homog = [float(r["rms"]) for r in rows if r["method"] == "homography" and r["family"] == "planar" and float(r["noise"]) == 0]
    assert homog and max(homog) < 0.01
    # on the parallax scene no single homography is exact
    par = [float(r["rms"]) for r in rows if r["method"] == "homography" and r["family"] == "parallax" and float(r["noise"]) == 0]
    assert min(par) > 0.5


def test_evaluate_command_refuses_a_missing_folder(tmp_path):
    out, err = io.StringIO(), io.StringIO()
    code = cli.main(["evaluate", str(tmp_path / "nowhere"), "--quick", "--output-dir", str(tmp_path)], out, err)
    assert code == 2 and "does not exist" in err.getvalue()


def test_auto_keeps_the_homography_on_a_plane_and_bends_on_parallax():
    """Leave-one-line-out: a plane's lines are predicted by a homography; a street's are not."""
    choice, scores = methods.loo_choice((640, 480), _square_pairs(H_TEST) + _extra_planar_pairs())
    assert choice[0] == "homography" and scores[0] < 0.01  # bilinear cells: ~0.003 px
    sc = scene.default_scenes(400, 300)[2]  # street C: the facades' depths differ most
    case = cases.scene_case(sc, 8, np.random.default_rng(0), heldout=50)
    choice, scores = methods.loo_choice(case.size, lines.make_pairs(case.segments, case.carried))
    assert choice[0] != "homography"
    assert min(scores.values()) < 0.7 * scores[0]


def _extra_planar_pairs():
    seg = np.array([[[100, 300], [300, 420]], [[420, 100], [500, 300]]], dtype=float)
    dst = data.apply_homography(H_TEST, seg.reshape(-1, 2)).reshape(seg.shape)
    return [LinePair(moving=tuple(map(tuple, m)), reference=tuple(map(tuple, r)), id=f"x{k}") for k, (m, r) in enumerate(zip(seg, dst))]


def test_soft_solve_equals_the_engine_precision():
    """The evaluation's soft rows and the Warper's ``precision`` minimise the same energy."""
    src = np.array([p.moving for p in _square_pairs(H_TEST)])
    dst = np.array([p.reference for p in _square_pairs(H_TEST)])
    pairs = lines.make_pairs(*lines.add_noise(src, dst, 1.0, np.random.default_rng(5)))
    grid = Grid.for_image(640, 480, cells=24)
    model = softsolve.GridModel(grid, 1.0, 1e-3)
    C, d, _ = model.rows(pairs)
    for sigma in (0.5, 2.0):
        ref = Warper(grid, 1.0, 1e-3).solve(pairs, precision=sigma)
        assert np.abs(model.prepare(C).solve(d, sigma) - ref.vertices).max() < 1e-6


def test_noise_draws_do_not_depend_on_what_ran_before():
    """Each (case, lines, noise, draw) has its own seed: the same run gives the same numbers."""
    from asapcore.evaluation import run

    seg = np.array([[[10, 10], [200, 20]], [[300, 40], [310, 300]], [[20, 200], [250, 280]],
                    [[400, 100], [600, 120]], [[420, 300], [620, 420]]], dtype=float)
    case = cases.Case("toy", "planar", (640, 480), seg, data.apply_homography(H_TEST, seg.reshape(-1, 2)).reshape(seg.shape),
                      np.array([[320.0, 240.0]]), data.apply_homography(H_TEST, np.array([[320.0, 240.0]])))
    cfg = [run.Config("homography", "homography")]
    a = run.run_case(case, cfg, (5,), (1.0,), draws=3)
    b = run.run_case(case, cfg, (5,), (1.0,), draws=2)
    assert [r["rms"] for r in a[:2]] == [r["rms"] for r in b]
    assert len({r["rms"] for r in a}) == 3
    # draw 1 is the draw seeded by its own name, whatever came before it
    import zlib

    mv, rf = lines.add_noise(case.segments, case.carried, 1.0, np.random.default_rng(zlib.crc32(b"toy|5|1.0|1")))
    tr = methods.solve("homography", case.size, lines.make_pairs(mv, rf))
    assert a[1]["rms"] == pytest.approx(float(np.linalg.norm(tr(case.heldout_src) - case.heldout_dst)), rel=1e-12)


@needs_data
def test_evaluate_keeps_existing_tables_elsewhere_unless_told(tmp_path):
    (tmp_path / "evaluation-quick.md").write_text("mine")
    out, err = io.StringIO(), io.StringIO()
    assert cli.main(["evaluate", str(DATA), "--quick", "--output-dir", str(tmp_path)], out, err) == 2
    assert "--overwrite" in err.getvalue() and (tmp_path / "evaluation-quick.md").read_text() == "mine"
