"""The 5-chart atlas of the subdivided icosahedron (Cohen et al. 2019, icoCNN layout).

Chart ``c`` in 0..4 is a parallelogram of ``H = 2^r`` rows and ``W = 2^(r+1)`` columns of pixels made of four
icosahedron faces. In axial (hex) lattice coordinates ``(h, w)`` the +w direction points at 0° and +h at
120° in the chart picture (h up); the six neighbours of a pixel, counter-clockwise from +w, are the
*lattice directions*

    e0 = (0, +1), e1 = (+1, +1), e2 = (+1, 0), e3 = (0, -1), e4 = (-1, -1), e5 = (-1, 0).

Corner positions of chart ``c`` (only row 0 and column 0 are stored in chart ``c``)::

      h = H  N ---------- U(c+1) -------- L(c+1)
              \\         / \\            / \\
               \\       /   \\          /   \\
                \\     /     \\        /     \\
      h = 0     U(c) ------- L(c) ----------- S
               (0,0)        (0,H)          (0,2H)

``U(c)`` is the upper-ring icosahedron vertex at azimuth 72°·c, ``L(c)`` the lower-ring vertex at azimuth
36° + 72°·c, ``N``/``S`` the poles. Vertex ids are ``c·H·W + h·W + w`` for the ``10·4^r`` atlas pixels, then
the north pole ``10·4^r`` and the south pole ``10·4^r + 1``.
"""

from __future__ import annotations

from functools import lru_cache

import numpy as np

from ._checks import check_level, readonly

__all__ = ["atlas_shape", "n_vertices", "n_faces", "pixel_to_vertex", "vertex_to_pixel", "padded_index",
           "LATTICE_DIRECTIONS"]

#: The six lattice directions ``(dh, dw)`` counter-clockwise from +w (0°, 60°, ..., 300°).
LATTICE_DIRECTIONS = np.array([(0, 1), (1, 1), (1, 0), (0, -1), (-1, -1), (-1, 0)], dtype=np.int64)
readonly(LATTICE_DIRECTIONS)


def atlas_shape(r: int) -> tuple[int, int, int]:
    """Shape ``(5, H, W)`` of the atlas at level ``r``: ``H = 2^r``, ``W = 2^(r+1)``.

    Examples
    --------
    >>> atlas_shape(2)
    (5, 4, 8)
    """
    r = check_level(r)
    return 5, 2**r, 2 ** (r + 1)


def n_vertices(r: int) -> int:
    """Number of vertices ``10·4^r + 2`` of the level-``r`` icosphere.

    Examples
    --------
    >>> n_vertices(6)
    40962
    """
    return 10 * 4 ** check_level(r) + 2


def n_faces(r: int) -> int:
    """Number of triangles ``20·4^r`` of the level-``r`` icosphere.

    Examples
    --------
    >>> n_faces(6)
    81920
    """
    return 20 * 4 ** check_level(r)


@lru_cache(maxsize=None)
def pixel_to_vertex(r: int) -> np.ndarray:
    """Vertex id of every atlas pixel.

    Returns
    -------
    P : (5, H, W) int64 array
        ``P[c, h, w] = c·H·W + h·W + w`` (read-only).

    Examples
    --------
    >>> pixel_to_vertex(0).tolist()
    [[[0, 1]], [[2, 3]], [[4, 5]], [[6, 7]], [[8, 9]]]
    """
    C, H, W = atlas_shape(r)
    return readonly(np.arange(C * H * W, dtype=np.int64).reshape(C, H, W))


@lru_cache(maxsize=None)
def vertex_to_pixel(r: int) -> np.ndarray:
    """Atlas pixel ``(c, h, w)`` of every vertex, ``-1`` for the two poles.

    Returns
    -------
    Q : (N_v, 3) int64 array
        Rows ``(c, h, w)``; the last two rows (north, south pole) are ``(-1, -1, -1)`` (read-only).

    Examples
    --------
    >>> vertex_to_pixel(0)[[0, 3, 10, 11]].tolist()
    [[0, 0, 0], [1, 0, 1], [-1, -1, -1], [-1, -1, -1]]
    """
    C, H, W = atlas_shape(r)
    c, h, w = np.meshgrid(np.arange(C), np.arange(H), np.arange(W), indexing="ij")
    Q = np.full((C * H * W + 2, 3), -1, dtype=np.int64)
    Q[:-2] = np.stack([c.ravel(), h.ravel(), w.ravel()], axis=1)
    return readonly(Q)


@lru_cache(maxsize=None)
def padded_index(r: int) -> tuple[np.ndarray, np.ndarray]:
    """Gather table and seam orientation shift of the one-pixel padded atlas.

    Padded pixel ``[c, h + 1, w + 1]`` holds the vertex at lattice position ``(h, w)`` of chart ``c`` for
    ``h`` in ``-1..H`` and ``w`` in ``-1..W``. Inside the chart that is the chart's own pixel; the padding
    ring is taken from the neighbouring charts (``c ± 1`` mod 5) and the poles::

              w=-1  0    1 .......... H ......... 2H-1  2H
        h=H    x    N   [c+1, H-w, 0] k=+1 | [c+1, 0, w-H] k=0   [c+1, 0, 2H-h] k=-1
        h=H-1  .                                                  .
         ...  [c-1, H-1, H-1-h]        chart c itself            [c+1, 0, 2H-h]
        h=0   k=-1                                                S
        h=-1   x   [c-1, H-1, H+w] k=0 | [c-1, 2H-1-w, 2H-1] k=+1   x

    (``x``: the three corner pixels ``(-1,-1)``, ``(-1,2H)``, ``(H,-1)`` that are no lattice neighbour of
    any non-vertex pixel: index ``-1``.)

    The shift ``k`` is the rotation, in units of +60° counter-clockwise, that maps the source chart's
    lattice directions onto this chart's: source direction ``e_j`` is this chart's ``e_(j+k) mod 6``.
    A regular (6-orientation) feature copied across the seam is re-indexed ``out[j] = in[(j + k) mod 6]``
    under the convention that orientation channel ``j`` holds the filter rotated by -60°·j (icoconv).
    Scalar fields are copied unchanged.

    Returns
    -------
    index : (5, H+2, W+2) int64 array
        Vertex ids (poles included), ``-1`` at the three unused corners of each chart (read-only).
    shift : (5, H+2, W+2) int64 array
        Orientation shift ``k`` in ``{-1, 0, +1}`` (read-only).

    Examples
    --------
    >>> index, shift = padded_index(1)
    >>> index.shape, int(index[0, 1, 1]), int(index[0, 3, 1])   # pixel (0,0,0) and the north pole
    ((5, 4, 6), 0, 40)
    """
    C, H, W = atlas_shape(r)
    P = pixel_to_vertex(r)
    north, south = C * H * W, C * H * W + 1
    index = np.full((C, H + 2, W + 2), -1, dtype=np.int64)
    shift = np.zeros((C, H + 2, W + 2), dtype=np.int64)
    index[:, 1:-1, 1:-1] = P
    cm = (np.arange(C) - 1) % C  # chart c - 1
    cp = (np.arange(C) + 1) % C  # chart c + 1
    a = np.arange(H)
    # bottom row, left half: h = -1, w = 0..H-1  <- (c-1, H-1, H+w), no shift
    index[:, 0, 1 : H + 1] = P[cm][:, H - 1, H + a]
    # bottom row, right half: h = -1, w = H..2H-1  <- (c-1, 2H-1-w, 2H-1), k = +1
    index[:, 0, H + 1 : 2 * H + 1] = P[cm][:, H - 1 - a, 2 * H - 1]
    shift[:, 0, H + 1 : 2 * H + 1] = 1
    # top row, left half: h = H, w = 1..H  <- (c+1, H-w, 0), k = +1
    index[:, H + 1, 2 : H + 2] = P[cp][:, H - 1 - a, 0]
    shift[:, H + 1, 2 : H + 2] = 1
    # top row, right half: h = H, w = H..2H-1  <- (c+1, 0, w-H), no shift (w = H is the vertex U(c+1))
    index[:, H + 1, H + 1 : 2 * H + 1] = P[cp][:, 0, a]
    shift[:, H + 1, H + 1 : 2 * H + 1] = 0
    # left column: w = -1, h = 0..H-1  <- (c-1, H-1, H-1-h), k = -1
    index[:, 1 : H + 1, 0] = P[cm][:, H - 1, H - 1 - a]
    shift[:, 1 : H + 1, 0] = -1
    # right column: w = 2H, h = 1..H  <- (c+1, 0, 2H-h), k = -1
    index[:, 2 : H + 2, W + 1] = P[cp][:, 0, 2 * H - 1 - a]
    shift[:, 2 : H + 2, W + 1] = -1
    # the poles
    index[:, H + 1, 1] = north
    index[:, 1, W + 1] = south
    return readonly(index), readonly(shift)
