"""icosphere.edges: the faces' edges once each, as a (2, E) edge_index."""

import numpy as np
import pytest

import icosphere as ico


def _slow_edges(F):
    """The faces' edges by a plain loop: a set of (small, large) pairs."""
    seen = set()
    for a, b, c in F.tolist():
        for i, j in ((a, b), (b, c), (c, a)):
            seen.add((min(i, j), max(i, j)))
    return sorted(seen)


@pytest.mark.parametrize("r", range(4))
def test_edges_are_the_faces_edges_once_each(r):
    E = ico.edges(r)
    assert E.shape == (2, 30 * 4**r) and E.dtype == np.int64 and E.flags.c_contiguous
    assert [tuple(x) for x in E.T.tolist()] == _slow_edges(ico.icosphere(r)[1])


@pytest.mark.parametrize("r", range(4))
def test_edges_agree_with_the_one_rings(r):
    """An independent route: every vertex's one-ring (icosphere.neighbors) is the set of its edge partners."""
    E = ico.edges(r)
    N = ico.neighbors(r)
    partners = [set() for _ in range(len(N))]
    for i, j in E.T.tolist():
        partners[i].add(j)
        partners[j].add(i)
    assert all(partners[v] == {int(x) for x in N[v] if x >= 0} for v in range(len(N)))


def test_edges_are_read_only_and_checked():
    with pytest.raises(ValueError, match="read-only"):
        ico.edges(1)[0, 0] = 5
    with pytest.raises(ValueError, match="r must be in 0..10"):
        ico.edges(11)
    with pytest.raises(TypeError, match="r must be an int"):
        ico.edges(1.0)
