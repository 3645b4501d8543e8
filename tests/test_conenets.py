"""Double cone-nets (Appendix D) and second-directrix support structures (Appendix C)."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import ctubes
from ctubes.errors import DegenerateConstructionError, InvalidInputError
from ctubes.variants.conenets import (
    conical_plane_normals,
    double_cone_net,
    homogeneous_apices,
    node_axes,
    ruling_concurrency,
    second_directrix,
    support_apex_residual,
    torsion_residual,
)

X_HELIX = ctubes.sample_spline(ctubes.sample_curve("helix", 8), 60, closed=False)
X_TREFOIL = ctubes.sample_spline(ctubes.sample_curve("trefoil", 12), 120, closed=True)
APICES = [[0.0, 0.0, 8.0], [0.0, 0.0, 1.0, 0.0], [3.0, 3.0, -6.0], [-4.0, 1.0, 0.5]]


def test_open_double_cone_net_has_conical_strips_both_ways():
    apex = 1.0 + 0.03 * np.sin(np.linspace(0, 4, len(X_HELIX)))
    V = double_cone_net(X_HELIX, APICES, [0.3, 0.4, 0.3, -0.35], apex=apex)
    assert ctubes.max_quad_nonplanarity(V, False) < 1e-10
    assert support_apex_residual(V, X_HELIX, APICES).max() < 1e-9  # support strips: cones/cylinder at V_i
    assert ruling_concurrency(V, closed_generatrix=False).max() < 1e-9  # boundary strips: cones too


def test_an_ordinary_c_tube_is_not_a_double_cone_net():
    tube = ctubes.build_tube(X_HELIX, ctubes.regular_polygon(4, 0.3), apex=1 + 0.03 * np.sin(np.arange(60) / 9))
    assert tube.metrics()["max_quad_nonplanarity"] < 1e-10  # consecutive rulings meet (planar quads) ...
    assert ruling_concurrency(tube.vertices, True).min() > 1e-3  # ... but not all in one point


def test_tubular_double_cone_net_with_cylinders():
    # All apices at infinity: every support strip a cylinder; the boundary strips are cylinders or cones.
    directions = [[np.cos(k), np.sin(k), 0.3, 0.0] for k in np.linspace(0, 2 * np.pi, 5)[:-1] + 0.4]
    V = double_cone_net(X_TREFOIL[:40], directions, [0.3] * 4)
    assert ctubes.max_quad_nonplanarity(V, True) < 1e-10
    assert support_apex_residual(V, X_TREFOIL[:40], directions).max() < 1e-9
    assert ruling_concurrency(V, closed_generatrix=True).max() < 1e-9


@settings(max_examples=15, deadline=None)
@given(st.lists(st.tuples(st.floats(-6, 6), st.floats(-6, 6), st.floats(-6, 6), st.sampled_from([0.0, 1.0])),
                min_size=4, max_size=4, unique=True),
       st.floats(0.2, 0.5), st.floats(-0.05, 0.05))
def test_double_cone_net_property(apices, length, slope):
    H = [list(a) for a in apices]
    if any(h[3] == 0 and np.linalg.norm(h[:3]) < 0.5 for h in H):
        return
    finite = np.array([h[:3] for h in H if h[3] == 1.0]).reshape(-1, 3)
    gaps = np.linalg.norm(finite[:, None] - finite[None], axis=-1)[np.triu_indices(len(finite), 1)]
    if gaps.size and gaps.min() < 0.5:
        return  # nearly coincident apices: vanishing rulings
    apex = 1.0 + slope * np.linspace(-1, 1, len(X_HELIX))
    try:
        V = double_cone_net(X_HELIX[:30], H, [length] * len(H), apex=apex[:30])
        scale = np.linalg.norm(np.ptp(V.reshape(-1, 3), axis=0))
        if not np.isfinite(V).all() or scale > 1e3:
            return
        # Skinny quads near an edge of regression lose digits; the property itself is exact.
        assert ruling_concurrency(V, closed_generatrix=False).max() < 1e-6
        assert support_apex_residual(V, X_HELIX[:30], H).max() < 1e-6
    except DegenerateConstructionError:
        return  # apex on the directrix, two apices on one axis, ...: refused, not wrong


def test_plane_normals_contain_the_axes():
    P = conical_plane_normals(X_HELIX, APICES)
    H = homogeneous_apices(APICES)
    axis = np.where(H[None, :, 3:] != 0, H[None, :, :3] - X_HELIX[:, None, :], H[None, :, :3])
    np.testing.assert_allclose(np.einsum("jik,jik->ji", P, axis), 0, atol=1e-12)
    np.testing.assert_allclose(np.linalg.norm(P, axis=-1), 1, atol=1e-12)


@pytest.mark.parametrize("start_offset", [[0, 0.05, 0.1], [0.1, -0.08, 0.0]])
def test_second_directrix_gives_the_same_tube_and_another_torsion_free_support(start_offset):
    a = 1 + 0.05 * np.sin(np.linspace(0, 2 * np.pi, len(X_TREFOIL)))
    tube = ctubes.build_tube(X_TREFOIL, ctubes.regular_polygon(4, 0.3), apex=a)
    Y, P, b = second_directrix(tube.vertices, X_TREFOIL, a, tube.plane_normals, X_TREFOIL[0] + start_offset)
    again = ctubes.construct(Y, tube.vertices[0], P, b)
    assert np.abs(again - tube.vertices).max() < 1e-9
    assert np.abs(Y - X_TREFOIL).max() > 0.05  # a really different directrix ...
    assert np.abs(b - a).max() > 1e-3  # ... with a different apex function
    # Both support structures are torsion-free, and they differ.
    assert torsion_residual(tube.vertices, X_TREFOIL) < 1e-9
    assert torsion_residual(tube.vertices, Y) < 1e-9
    axes_a, axes_b = node_axes(tube.vertices, X_TREFOIL), node_axes(tube.vertices, Y)
    assert np.abs(axes_a[:, :, 0] - axes_b[:, :, 0]).max() > 0.05
    # The cone apices are the same: both directrices' edge lines pass through C_j.
    real = np.abs(1 - a[1:]) > 1e-3  # apices at (nearly) infinity are checked by the tube itself
    C = (X_TREFOIL[:-1] + (X_TREFOIL[1:] - X_TREFOIL[:-1]) / (1 - a[1:, None]))[real]
    e = (Y[1:] - Y[:-1])[real]
    dist = np.linalg.norm(np.cross(C - Y[:-1][real], e), axis=1) / np.linalg.norm(e, axis=1)
    assert real.sum() > 100 and dist.max() < 1e-9 * np.abs(C).max()


def test_second_directrix_of_an_m_tube_with_given_steps():
    tube = ctubes.build_tube(X_TREFOIL, ctubes.regular_polygon(3, 0.3))
    steps = np.full(len(X_TREFOIL), 1.1)
    Y, P, b = second_directrix(tube.vertices, X_TREFOIL, tube.apex, tube.plane_normals,
                               X_TREFOIL[0] + [0.02, 0.03, 0.0], steps=steps)
    np.testing.assert_allclose(b, 1.0)  # cylinders stay cylinders: a = 1 keeps a~ = 1
    np.testing.assert_allclose(np.diff(Y, axis=0), 1.1 * np.diff(X_TREFOIL, axis=0), atol=1e-12)
    assert np.abs(ctubes.construct(Y, tube.vertices[0], P, b) - tube.vertices).max() < 1e-9


def test_validation():
    with pytest.raises(InvalidInputError, match="zero vector"):
        homogeneous_apices([[0, 0, 0, 0]])
    with pytest.raises(InvalidInputError, match="entry 1"):
        homogeneous_apices([[0, 0, 1], [1, 2]])
    with pytest.raises(DegenerateConstructionError, match="coincides with a directrix vertex"):
        conical_plane_normals(X_HELIX, [X_HELIX[5]])
    tube = ctubes.build_tube(X_TREFOIL, ctubes.regular_polygon(3, 0.3))
    with pytest.raises(DegenerateConstructionError, match="gluing-curve vertex"):
        second_directrix(tube.vertices, X_TREFOIL, tube.apex, tube.plane_normals, tube.vertices[0, 0])
