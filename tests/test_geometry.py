"""Body, contacts and wrench matrices against the paper (eq. 38-42; docs/design.md, errata 1-2)."""

import numpy as np
import pytest

from coop_env.geometry import (
    PAPER_PRINTED_W,
    force_closure_margin,
    grasp_matrix,
    is_force_closure,
    make_body,
    make_grasp,
    paper_triangle,
)

S3 = np.sqrt(3.0)


def test_paper_triangle_mass_and_inertia():
    b = paper_triangle()
    assert b.mass == pytest.approx(200 * 0.5 * 0.1 * 0.2 * np.cos(np.pi / 6))  # 1.732 kg
    assert b.inertia == pytest.approx(0.00385, abs=5e-6)  # paper prints 0.0037
    np.testing.assert_allclose(b.vertices.mean(axis=0), 0.0, atol=1e-15)


def test_paper_normals_tangents_and_contacts():
    g = make_grasp(paper_triangle())
    np.testing.assert_allclose(g.normals, [[0.5, -S3 / 2], [-S3 / 2, -0.5], [0, 1]], atol=1e-12)
    np.testing.assert_allclose(g.tangents, [[S3 / 2, 0.5], [0.5, -S3 / 2], [-1, 0]], atol=1e-12)
    np.testing.assert_allclose(g.points, [[-0.0167, 0.0289], [0.05, 0.0289], [-0.04, -0.0289]],
                               atol=5e-5)


def test_wrench_matrix_entries_that_match_the_print_and_those_that_do_not():
    W = make_grasp(paper_triangle()).W.reshape(3, 3, 2).transpose(1, 0, 2)  # (finger, row, col)
    # force rows of every W and all of W3 match the print
    np.testing.assert_allclose(W[:, :2], PAPER_PRINTED_W[:, :2], atol=1e-4)
    np.testing.assert_allclose(W[2], PAPER_PRINTED_W[2], atol=6e-4)
    # W1's tangential torque matches to rounding (-0.0334 vs printed -0.0333)
    assert W[0, 2, 1] == pytest.approx(PAPER_PRINTED_W[0, 2, 1], abs=2e-4)
    # misprints: W1's normal torque, both torque entries of W2
    assert W[0, 2, 0] == pytest.approx(0.0, abs=1e-12)  # printed 0.0476
    assert W[1, 2, 0] == pytest.approx(0.0, abs=1e-12)  # printed -0.0278
    assert W[1, 2, 1] == pytest.approx(-0.0577, abs=2e-4)  # printed 0.0481
    for computed, printed in [(W[0, 2, 0], 0.0476), (W[1, 2, 0], -0.0278), (W[1, 2, 1], 0.0481)]:
        assert abs(computed - printed) > 0.02


def test_grasp_matrix_rotates_force_rows_only():
    W = make_grasp(paper_triangle()).W
    G = grasp_matrix(W, np.array([0.3, -1.0]))
    assert G.shape == (2, 3, 6)
    c, s = np.cos(0.3), np.sin(0.3)
    np.testing.assert_allclose(G[0, 0], c * W[0] - s * W[1])
    np.testing.assert_allclose(G[0, 2], W[2])


def test_force_closure():
    body = paper_triangle()
    g = make_grasp(body, mu_f=0.8)
    assert is_force_closure(g.W, 0.8)
    two = [{"edge": 2, "s": 1 / 3}, {"edge": 1, "s": 2 / 3}]
    with pytest.raises(ValueError, match="force-closure"):
        make_grasp(body, two, mu_f=0.8)
    g2 = make_grasp(body, two, mu_f=0.8, require_force_closure=False)
    assert force_closure_margin(g2.W, 0.8) == 0.0
    with pytest.raises(ValueError, match="force-closure"):
        make_grasp(body, mu_f=1e-3)  # frictionless fingers cannot balance every wrench


@pytest.mark.parametrize("contacts,match", [
    ([(0.5, 0.5), (0, 0), (1, 1)], "off the nearest edge"),
    ([{"edge": 7, "s": 0.5}], "edge"),
    ([{"edge": 0, "s": 1.2}], "s must"),
    ([{"edge": 0}], "contacts\\[0\\]"),
    ([], "non-empty"),
])
def test_bad_contacts(contacts, match):
    with pytest.raises(ValueError, match=match):
        make_grasp(paper_triangle(), contacts)


@pytest.mark.parametrize("vertices,density,match", [
    ([[0, 0], [1, 0]], 1.0, "shape"),
    ([[0, 0], [1, 0], [2, 0]], 1.0, "degenerate"),
    ([[0, 0], [1, 0], [0.2, 0.2], [0, 1]], 1.0, "convex"),
    ([[0, 0], [1, 0], [0, 1]], -2.0, "density"),
    ([[0, 0], [1, 0], [0, np.nan]], 1.0, "finite"),
])
def test_bad_bodies(vertices, density, match):
    with pytest.raises(ValueError, match=match):
        make_body(vertices, density)


def test_square_body_properties():
    b = make_body([[0, 0], [0.1, 0], [0.1, 0.1], [0, 0.1]], density=100)
    assert b.mass == pytest.approx(1.0)
    assert b.inertia == pytest.approx(1.0 * (0.01 + 0.01) / 12)
