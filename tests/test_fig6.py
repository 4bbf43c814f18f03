"""The paper's Fig. 6, measured: what the text implies and the numbers confirm.

Measured here (32 x 32 cells of 20 px, trapezoid with the top side at half width):

===========  ======  ====================  ===================  =============
boundary     beta    RMS to homography px  RMS to bilinear px   max bend px
===========  ======  ====================  ===================  =============
linear       1e-4    79.50                 0.000                0.000
linear       3       79.50                 0.000                0.000
flexible     1e-4    69.99                 9.55                 0.33
flexible     3       58.82                 23.08                28.18
===========  ======  ====================  ===================  =============

So: linear boundaries give the bilinear map for every beta (exactly, as the interior rows of
L annihilate any global bilinear map); flexible AAAP keeps grid lines straight (a homography
does too) while ASAP bends them.  "A close approximation to the perspective warp" is *not*
borne out: flexible AAAP is only ~12 % nearer the homography than the bilinear map, and ASAP
is nearer still in RMS; AAAP does not reproduce the homography's uneven spacing.
"""
import pytest

from asapcore.experiments.fig6 import FIG6_CASES, run_fig6


@pytest.fixture(scope="module")
def results():
    return {(kind, beta): run_fig6(kind, beta) for kind, beta in FIG6_CASES}


def test_every_run_meets_its_constraints(results):
    for r in results.values():
        assert r.warp.max_residual < 1e-5


def test_linear_boundary_gives_the_bilinear_map_for_every_beta(results):
    for beta in (1e-4, 3.0):
        r = results[("linear", beta)]
        assert r.rms_to_bilinear < 1e-5
        assert r.max_bend < 1e-5


def test_aaap_keeps_grid_lines_straighter_than_asap(results):
    aaap, asap = results[("flexible", 1e-4)], results[("flexible", 3.0)]
    assert aaap.max_bend < 1.0  # px, on a 640 px square
    assert asap.max_bend > 20 * aaap.max_bend
    assert aaap.homography_bend < 1e-9  # the truth has straight lines


def test_flexible_aaap_is_nearer_the_homography_than_the_bilinear_map(results):
    assert results[("flexible", 1e-4)].rms_to_homography < results[("linear", 1e-4)].rms_to_homography


def test_flexible_aaap_is_not_a_close_approximation_of_the_homography(results):
    # Recorded, not hidden: tens of px from the homography on a 640 px square, and further in
    # RMS than ASAP.  If the solver ever gets this near the truth, revisit the README claim.
    aaap, asap = results[("flexible", 1e-4)], results[("flexible", 3.0)]
    assert aaap.rms_to_homography > 30.0
    assert asap.rms_to_homography < aaap.rms_to_homography
