"""Polyhedral inner approximation of a thrust norm ball ``|F| <= F_max`` (second-order-cone free).

``G F <= h`` with unit facet normals ``G (f, 3)`` and one offset ``h`` chosen so that every vertex
of the polytope lies on the ball: the polytope is inside the ball (a command it allows can be
flown) and touches it at its vertices. The price is the inradius ``h``: in the worst direction
only ``h`` of ``F_max`` is available. Facet families: 6 (cube, inradius 0.577), 8 (octahedron,
0.577), 14 (cube + octahedron normals, 0.807), 26 (+ the 12 edge normals, 0.886); other counts
(>= 12): a Fibonacci spherical lattice of normals.
"""

from __future__ import annotations

import itertools
import math

import numpy as np


def facet_normals(count: int) -> np.ndarray:
    """(count, 3) unit facet normals."""
    axes = [np.array(v, float) for v in itertools.product((-1, 0, 1), repeat=3) if any(v)]
    by_kind = {1: [], 2: [], 3: []}
    for v in axes:
        by_kind[int(np.count_nonzero(v))].append(v / np.linalg.norm(v))
    if count == 6:
        g = by_kind[1]
    elif count == 8:
        g = by_kind[3]
    elif count == 14:
        g = by_kind[1] + by_kind[3]
    elif count == 26:
        g = by_kind[1] + by_kind[2] + by_kind[3]
    else:
        i = np.arange(count) + 0.5
        phi = np.arccos(1 - 2 * i / count)
        theta = math.pi * (1 + 5 ** 0.5) * i
        g = list(np.stack([np.cos(theta) * np.sin(phi), np.sin(theta) * np.sin(phi), np.cos(phi)], axis=1))
    return np.asarray(g, float)


def inner_polytope(count: int) -> tuple[np.ndarray, float]:
    """``(G, h)``: ``{F : G F <= h}`` has its vertices on the unit sphere (scale ``h`` by ``F_max``).

    ``h`` is the inradius (fraction of the ball guaranteed in every direction)."""
    from scipy.spatial import HalfspaceIntersection

    G = facet_normals(count)
    hs = HalfspaceIntersection(np.hstack([G, -np.ones((len(G), 1))]), np.zeros(3))
    rho = float(np.max(np.linalg.norm(hs.intersections, axis=1)))  # vertex radius of {G F <= 1}
    return G, 1.0 / rho


def paired_normals(G: np.ndarray, tol: float = 1e-12) -> tuple[np.ndarray, bool]:
    """``(G_rows, two_sided)``: for a centrally symmetric facet set (every normal's opposite is a
    normal too) one normal of each opposite pair, so that ``G F <= h`` is ``−h <= G_rows F <= h``
    (half the rows, the same polytope); otherwise ``(G, False)``."""
    rows, used = [], np.zeros(len(G), bool)
    for a in range(len(G)):
        if used[a]:
            continue
        d = np.linalg.norm(G + G[a], axis=1)
        d[used] = np.inf
        d[a] = np.inf
        b = int(np.argmin(d))
        if d[b] > tol:
            return G, False
        used[a] = used[b] = True
        rows.append(G[a])
    return np.asarray(rows), True
