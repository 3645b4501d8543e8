"""Bad input is refused with a message that says what is wrong, and where."""

import numpy as np
import pytest

import ctubes
from ctubes.errors import DegenerateConstructionError, InvalidInputError

X = np.c_[np.zeros(4), np.zeros(4), np.linspace(0.0, 0.3, 4)]
G0 = np.array([[1.0, 0, 0], [0, 1, 0], [-1, 0, 0]])


def test_zero_length_edge_names_the_index():
    bad = X.copy()
    bad[2] = bad[1]
    with pytest.raises(DegenerateConstructionError, match=r"j=1.*zero length") as info:
        ctubes.construct(bad, G0)
    assert info.value.j == 1


def test_denominator_near_zero_names_j_and_i():
    # Plane 1 is tilted so that the line from G[0, 0] towards the cone apex runs inside it (Fig. 7).
    P = np.array([[0, 0, 1.0], [1, 0, 1], [0, 0, 1], [0, 0, 1]])
    a = np.array([1.0, 0.0, 1.0, 1.0])
    a[1] = 1 - 0.1  # V = (a - 1)(1, 0, 0) + (0, 0, 0.1), orthogonal to P[1]
    with pytest.raises(DegenerateConstructionError, match=r"j=1, generatrix index i=0.*eq. \(3\) denominator") as info:
        ctubes.construct(X, G0, np.broadcast_to(P[:, None], (4, 3, 3)), a)
    assert (info.value.j, info.value.i) == (1, 0)


def test_plane_containing_incident_edge():
    P = np.tile([0, 0, 1.0], (4, 1))
    P[2] = [1.0, 0, 0]
    with pytest.raises(DegenerateConstructionError, match=r"j=2.*contains its incoming edge"):
        ctubes.construct(X, G0, P)


def test_plane_containing_edge_per_vertex_names_i():
    P = np.tile([0, 0, 1.0], (4, 3, 1))
    P[3, 2] = [0, 1.0, 0]
    with pytest.raises(DegenerateConstructionError, match=r"j=3, generatrix index i=2"):
        ctubes.construct(X, G0, P)


@pytest.mark.parametrize("field,kwargs", [
    ("directrix", {"directrix": np.where(np.arange(12).reshape(4, 3) == 4, np.nan, X)}),
    ("generatrix", {"generatrix": np.where(np.arange(9).reshape(3, 3) == 2, np.inf, G0)}),
    ("plane_normals", {"plane_normals": np.where(np.arange(12).reshape(4, 3) == 0, np.nan, 1.0)}),
    ("apex", {"apex": np.array([1, 1, np.nan, 1])}),
])
def test_non_finite_input_is_named(field, kwargs):
    args = {"directrix": X, "generatrix": G0, **kwargs}
    with pytest.raises(InvalidInputError, match=rf"{field}: entry .* is (nan|inf)"):
        ctubes.construct(**args)


@pytest.mark.parametrize("kwargs,message", [
    ({"directrix": X[:, :2]}, r"directrix: expected shape \(M, 3\), received \(4, 2\)"),
    ({"generatrix": G0[None]}, r"generatrix: expected shape \(N, 3\), received \(1, 3, 3\)"),
    ({"plane_normals": np.ones((3, 3))}, r"plane_normals: expected shape \(4, 3\) or \(4, 3, 3\).*received \(3, 3\)"),
    ({"apex": np.ones(5)}, r"apex: expected shape \(4,\), received \(5,\)"),
])
def test_wrong_shapes_say_expected_and_received(kwargs, message):
    args = {"directrix": X, "generatrix": G0, **kwargs}
    with pytest.raises(InvalidInputError, match=message):
        ctubes.construct(**args)


def test_generatrix_off_its_plane():
    with pytest.raises(DegenerateConstructionError, match=r"j=0, generatrix index i=1.*off its first construction"):
        ctubes.construct(X, G0 + [[0, 0, 0], [0, 0, 0.1], [0, 0, 0]])


def test_errors_are_value_errors():
    assert issubclass(DegenerateConstructionError, ValueError)
    assert issubclass(InvalidInputError, ValueError)


def test_never_returns_nan_for_exploding_apex():
    # apex far from 1 makes the cone apex sit on the directrix: refuse, don't return NaN or garbage.
    a = np.array([1.0, 1e300, 1.0, 1.0])
    with pytest.raises(DegenerateConstructionError):
        ctubes.construct(X, G0, None, a)
