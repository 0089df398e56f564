"""Tests of tetheropt.geometry (ConvexPolyhedron, box) and the GJK kernels in tetheropt.sim.gjk.

The oracles are plain numpy, independent of the code under test: exact point-triangle and
segment-triangle distances over the hull's triangles (from scipy's ConvexHull), the hull's own
plane equations for inside/outside, and all face-line crossings for the deepest point of a
segment.
"""

import numba
import numpy as np
import pytest
from hypothesis import given, seed, settings
from hypothesis import strategies as st
from scipy.spatial import ConvexHull
from scipy.spatial.transform import Rotation

from tetheropt.errors import GeometryError, ProblemError
from tetheropt.geometry import ConvexPolyhedron, box
from tetheropt.sim import gjk

SEED = 20240613
PROPERTY = settings(max_examples=60, deadline=None)
REL = 1e-9  # distance tolerance relative to the polytope's size


# ------------------------------------------------------------------------------------ oracles


def _point_segment_dist(p, a, b):
    """Exact distances from point p (3,) to segments a_k-b_k (K, 3)."""
    d = b - a
    dd = np.einsum("ij,ij->i", d, d)
    t = np.where(dd > 0, np.einsum("ij,ij->i", p - a, d) / np.where(dd > 0, dd, 1.0), 0.0)
    t = np.clip(t, 0.0, 1.0)
    return np.linalg.norm(a + t[:, None] * d - p, axis=1)


def _point_triangle_dist(p, tri):
    """Exact distances from p (3,) to triangles tri (T, 3, 3): plane if the foot is inside."""
    a, b, c = tri[:, 0], tri[:, 1], tri[:, 2]
    n = np.cross(b - a, c - a)
    n /= np.linalg.norm(n, axis=1, keepdims=True)
    h = np.einsum("ij,ij->i", p - a, n)
    q = p - h[:, None] * n
    inside = np.ones(len(tri), bool)
    for u, v in ((a, b), (b, c), (c, a)):
        inside &= np.einsum("ij,ij->i", np.cross(v - u, q - u), n) >= 0.0
    edge = np.min([_point_segment_dist(p, a, b), _point_segment_dist(p, b, c),
                   _point_segment_dist(p, c, a)], axis=0)
    return np.where(inside, np.abs(h), edge)


def _segment_segment_dist(a, b, c, d):
    """Exact distances between segment a-b (3,) and segments c_k-d_k (K, 3).

    The squared distance is a convex quadratic on [0, 1]^2: its minimum is the interior
    stationary point when that lies inside, else on the boundary (point-segment distances).
    """
    e1 = b - a
    e2 = d - c
    bound = np.min([_point_segment_dist(a, c, d), _point_segment_dist(b, c, d),
                    np.array([_point_segment_dist(ci, a[None], b[None])[0] for ci in c]),
                    np.array([_point_segment_dist(di, a[None], b[None])[0] for di in d])], axis=0)
    r = a - c
    A = e1 @ e1
    B = e2 @ e1
    C = np.einsum("ij,ij->i", e2, e2)
    D = r @ e1
    E = np.einsum("ij,ij->i", r, e2)
    den = A * C - B * B
    ok = den > 1e-14 * A * C
    s = np.where(ok, (B * E - C * D) / np.where(ok, den, 1.0), -1.0)
    t = np.where(ok, (A * E - B * D) / np.where(ok, den, 1.0), -1.0)
    interior = ok & (s > 0) & (s < 1) & (t > 0) & (t < 1)
    pi = a + s[:, None] * e1
    qi = c + t[:, None] * e2
    return np.where(interior, np.minimum(np.linalg.norm(pi - qi, axis=1), bound), bound)


def _hull_oracle(verts):
    hull = ConvexHull(verts)
    return verts[hull.simplices], hull.equations


def _oracle_point(p, tris, eqs):
    """(signed distance, max plane violation) of p: |d| = min over triangles, sign by planes."""
    viol = np.max(eqs[:, :3] @ p + eqs[:, 3])
    d = np.min(_point_triangle_dist(p, tris))
    return (d if viol > 0 else -d), viol


def _oracle_segment_disjoint(a, b, tris):
    """min over triangles of the segment-triangle distance, for a segment missing the solid."""
    best = min(np.min(_point_triangle_dist(a, tris)), np.min(_point_triangle_dist(b, tris)))
    for k in range(3):
        c, d = tris[:, k], tris[:, (k + 1) % 3]
        best = min(best, np.min(_segment_segment_dist(a, b, c, d)))
    return best


def _oracle_segment_depth(a, b, eqs):
    """max_s min_f (h_f - n_f . (a + s(b - a))) exactly: the maximum of a concave piecewise-
    linear function is at s = 0, s = 1 or a crossing of two face lines; try them all."""
    n = eqs[:, :3]
    h = -eqs[:, 3]
    alpha = h - n @ a
    beta = n @ (b - a)
    i, j = np.triu_indices(len(h), 1)
    den = beta[i] - beta[j]
    ok = np.abs(den) > 0
    cross = (alpha[i][ok] - alpha[j][ok]) / den[ok]
    s = np.concatenate([[0.0, 1.0], cross[(cross > 0) & (cross < 1)]])
    return np.max(np.min(alpha[None, :] - s[:, None] * beta[None, :], axis=1))


# ------------------------------------------------------------------------- random polytopes


def _random_polytope(rng):
    kind = rng.integers(4)
    centre = rng.normal(size=3) * rng.uniform(0.0, 2.0)
    if kind == 0:  # points on a sphere, possibly stretched into an ellipsoid
        n = rng.integers(4, 61)
        p = rng.normal(size=(n, 3))
        p /= np.linalg.norm(p, axis=1, keepdims=True)
        p *= rng.uniform(0.3, 3.0) * rng.uniform(0.5, 1.5, size=3)
    elif kind == 1:  # points in a ball (many interior ones are dropped)
        n = rng.integers(8, 80)
        p = rng.normal(size=(n, 3))
        p *= (rng.uniform(size=(n, 1)) ** (1 / 3)) / np.linalg.norm(p, axis=1, keepdims=True)
        p *= rng.uniform(0.3, 3.0)
    elif kind == 2:  # a rotated box
        size = rng.uniform(0.2, 3.0, size=3)
        p = box(size).vertices @ Rotation.random(random_state=rng).as_matrix().T
    else:  # a random tetrahedron
        p = rng.normal(size=(4, 3)) * rng.uniform(0.3, 3.0)
    p = p + centre
    keep = ConvexHull(p).vertices
    return ConvexPolyhedron(p[keep])


def _query_points(rng, poly, k):
    """Points inside (convex combinations), outside (far and near) and near the surface."""
    v = poly.vertices
    c = poly.centroid
    r = poly.bounding_radius
    out = []
    for _ in range(k):
        kind = rng.integers(3)
        if kind == 0:
            w = rng.dirichlet(np.ones(len(v)) * 0.3)
            out.append(c + rng.uniform(0.0, 1.0) * (w @ v - c))
        elif kind == 1:
            d = rng.normal(size=3)
            out.append(c + d / np.linalg.norm(d) * r * rng.uniform(0.2, 3.0))
        else:  # within 1e-3 R of a surface point, on either side
            w = rng.dirichlet(np.ones(len(v)) * 0.1)
            q = w @ v
            d = rng.normal(size=3)
            out.append(q + d / np.linalg.norm(d) * 1e-3 * r)
    return np.array(out)


def _arrays(poly):
    return poly.vertices, poly.face_normals, poly.face_offsets


# ------------------------------------------------------------------------- property tests


@seed(SEED)
@PROPERTY
@given(st.integers(0, 2**32 - 1))
def test_point_query_matches_brute_force(s):
    """point_query = exact distance (min over hull triangles) outside and the face-plane
    depth inside (§3.2); n = (p - c)/|p - c| outside, c on the surface, sign by the planes."""
    rng = np.random.default_rng(s)
    poly = _random_polytope(rng)
    tris, eqs = _hull_oracle(poly.vertices)
    verts, fn, fh = _arrays(poly)
    r = poly.bounding_radius
    warm = np.zeros(5, np.int64)
    for p in _query_points(rng, poly, 12):
        if rng.uniform() < 0.5:
            warm[0] = 0
        d, nx, ny, nz, cx, cy, cz = gjk.point_query(p[0], p[1], p[2], verts, fn, fh, warm)
        n = np.array([nx, ny, nz])
        c = np.array([cx, cy, cz])
        ref, viol = _oracle_point(p, tris, eqs)
        assert np.isfinite([d, *n, *c]).all()
        assert abs(d - ref) <= REL * r, (p, d, ref)
        assert abs(np.linalg.norm(n) - 1.0) <= 1e-12
        assert abs(np.max(fn @ c - fh)) <= REL * r  # c lies on the surface
        if abs(viol) > REL * r:
            assert (d > 0) == (viol > 0)
        if d > REL * r:
            assert np.allclose(n, (p - c) / np.linalg.norm(p - c), atol=1e-9)
            assert abs(np.linalg.norm(p - c) - d) <= REL * r
        elif d < -REL * r:
            assert np.allclose(c, p - d * n, atol=REL * r)


@seed(SEED + 1)
@PROPERTY
@given(st.integers(0, 2**32 - 1))
def test_point_normal_is_gradient_of_distance(s):
    """The returned normal is the finite-difference gradient of the oracle's signed distance
    (outside: smooth Euclidean distance; inside: the nearest face plane)."""
    rng = np.random.default_rng(s)
    poly = _random_polytope(rng)
    tris, eqs = _hull_oracle(poly.vertices)
    r = poly.bounding_radius
    h = 1e-6 * r
    for p in _query_points(rng, poly, 4):
        d, n = poly.signed_distance(p)
        if abs(d) < 10 * h:
            continue
        grad = np.array([(_oracle_point(p + h * e, tris, eqs)[0]
                          - _oracle_point(p - h * e, tris, eqs)[0]) / (2 * h) for e in np.eye(3)])
        if d < 0:  # skip points equidistant from two faces (the gradient jumps there)
            depths = np.sort(-(eqs[:, :3] @ p + eqs[:, 3]))
            gap = depths[np.searchsorted(depths, depths[0] + 1e-9 * r):]
            if len(gap) and gap[0] - depths[0] < 10 * h:
                continue
        assert np.allclose(n, grad, atol=1e-4), (p, n, grad)


@seed(SEED + 2)
@PROPERTY
@given(st.integers(0, 2**32 - 1))
def test_segment_query_matches_brute_force(s):
    """segment_query: disjoint = exact min segment-triangle distance with consistent witnesses;
    intersecting = max_s min_f (h_f - n_f.x(s)) over all face-line crossings (face-plane depth)."""
    rng = np.random.default_rng(s)
    poly = _random_polytope(rng)
    tris, eqs = _hull_oracle(poly.vertices)
    verts, fn, fh = _arrays(poly)
    r = poly.bounding_radius
    pts = _query_points(rng, poly, 16)
    warm = np.zeros(5, np.int64)
    for k in range(8):
        a = pts[2 * k]
        if rng.uniform() < 0.5:
            b = pts[2 * k + 1]
        else:  # a short tether segment
            d = rng.normal(size=3)
            b = a + d / np.linalg.norm(d) * r * rng.uniform(0.0, 0.2)
        if rng.uniform() < 0.5:
            warm[0] = 0
        dist, nx, ny, nz, sp, cx, cy, cz = gjk.segment_query(*a, *b, verts, fn, fh, warm)
        n = np.array([nx, ny, nz])
        c = np.array([cx, cy, cz])
        q = a + sp * (b - a)
        assert np.isfinite([dist, sp, *n, *c]).all()
        assert 0.0 <= sp <= 1.0
        assert abs(np.linalg.norm(n) - 1.0) <= 1e-12
        assert abs(np.max(fn @ c - fh)) <= REL * r  # c on the surface
        depth = _oracle_segment_depth(a, b, eqs)
        if depth < -REL * r:  # disjoint
            ref = _oracle_segment_disjoint(a, b, tris)
            assert abs(dist - ref) <= REL * r, (a, b, dist, ref)
            assert abs(np.linalg.norm(q - c) - dist) <= REL * r
            assert np.allclose(n, (q - c) / np.linalg.norm(q - c), atol=1e-8)
        elif depth > REL * r:  # intersecting
            assert abs(-dist - depth) <= 1e-9 * r, (a, b, dist, depth)
            g = np.min(fh - fn @ q)
            assert abs(g - depth) <= 1e-9 * r  # q is a deepest point
            assert np.allclose(c, q + depth * n, atol=1e-9 * r)
            f = np.argmax(fn @ n)  # n is a face attaining the min at q
            assert np.allclose(fn[f], n, atol=1e-12) and abs(fh[f] - fn[f] @ q - depth) <= REL * r


@seed(SEED + 3)
@PROPERTY
@given(st.integers(0, 2**32 - 1))
def test_degenerate_segment_is_point_query(s):
    """segment_query with a == b returns point_query's distance, normal and closest point."""
    rng = np.random.default_rng(s)
    poly = _random_polytope(rng)
    verts, fn, fh = _arrays(poly)
    for p in _query_points(rng, poly, 6):
        rp = gjk.point_query(*p, verts, fn, fh, np.zeros(5, np.int64))
        rs = gjk.segment_query(*p, *p, verts, fn, fh, np.zeros(5, np.int64))
        assert rs[4] == 0.0
        assert np.allclose(rp[:4], rs[:4], atol=1e-12 * poly.bounding_radius, rtol=0)
        assert np.allclose(rp[4:], rs[5:], atol=1e-12 * poly.bounding_radius, rtol=0)


@seed(SEED + 4)
@PROPERTY
@given(st.integers(0, 2**32 - 1))
def test_mass_properties_of_random_polytopes(s):
    """Volume equals qhull's; inertia is symmetric positive definite, obeys the triangle
    inequality of principal moments, is invariant under translation and co-rotates."""
    rng = np.random.default_rng(s)
    poly = _random_polytope(rng)
    assert poly.volume == pytest.approx(ConvexHull(poly.vertices).volume, rel=1e-12)
    inertia = poly.inertia(3.0)
    ev = np.linalg.eigvalsh(inertia)
    assert np.allclose(inertia, inertia.T)
    assert ev[0] > 0 and ev[0] + ev[1] >= ev[2] * (1 - 1e-12)
    assert len(poly.vertices) - len(poly.edges) + len(poly.faces) == 2  # Euler
    moved = poly.translated([1.0, -2.0, 0.5])
    assert np.allclose(moved.centroid, poly.centroid + [1.0, -2.0, 0.5])
    assert np.allclose(moved.inertia(3.0), inertia, atol=1e-10 * np.abs(inertia).max())
    rot = Rotation.random(random_state=rng).as_matrix()
    turned = ConvexPolyhedron(poly.vertices @ rot.T)
    assert np.allclose(turned.inertia(3.0), rot @ inertia @ rot.T,
                       atol=1e-10 * np.abs(inertia).max())


# ---------------------------------------------------------------------------- warm start


def _path(poly, steps, rng):
    """A slowly moving point: a circle around the centroid crossing the surface."""
    c = poly.centroid
    r = poly.bounding_radius
    rot = Rotation.random(random_state=rng).as_matrix()
    t = np.linspace(0.0, 2 * np.pi, steps)
    rad = r * (0.75 + 0.5 * np.sin(3 * t))
    return c + np.column_stack([rad * np.cos(t), rad * np.sin(t), 0.2 * r * np.cos(2 * t)]) @ rot.T


@pytest.mark.parametrize("kind", ["box", "random"])
def test_warm_start_same_answer_fewer_iterations(kind):
    """Warm-starting from the last final simplex changes nothing in the answer along a moving
    path (points and segments) and needs fewer GJK iterations than cold starts."""
    rng = np.random.default_rng(7)
    if kind == "box":
        poly = box(1.15)
    else:
        p = rng.normal(size=(60, 3))
        poly = ConvexPolyhedron(p / np.linalg.norm(p, axis=1, keepdims=True))
    verts, fn, fh = _arrays(poly)
    path = _path(poly, 2000, rng)
    tol = 1e-9 * poly.bounding_radius
    warm = np.zeros(5, np.int64)
    warm_s = np.zeros(5, np.int64)
    it_warm = it_cold = 0
    its_warm = its_cold = 0
    seg = np.array([0.05, -0.03, 0.02]) * poly.bounding_radius
    for p in path:
        cold = np.zeros(5, np.int64)
        assert np.allclose(gjk.point_query(*p, verts, fn, fh, warm),
                           gjk.point_query(*p, verts, fn, fh, cold), atol=tol, rtol=0)
        probe = warm.copy()  # the query above left the new simplex in warm
        it_warm += gjk.point_query_iterations(*p, verts, probe)
        it_cold += gjk.point_query_iterations(*p, verts, np.zeros(5, np.int64))
        q = p + seg
        cold = np.zeros(5, np.int64)
        probe = warm_s.copy()
        its_warm += gjk.segment_query_iterations(*p, *q, verts, probe)
        its_cold += gjk.segment_query_iterations(*p, *q, verts, np.zeros(5, np.int64))
        rw = gjk.segment_query(*p, *q, verts, fn, fh, warm_s)
        rc = gjk.segment_query(*p, *q, verts, fn, fh, cold)
        assert np.allclose(np.delete(rw, 4), np.delete(rc, 4), atol=tol, rtol=0)
        if rw[0] > tol:  # s is unique unless the segment is parallel to the closest feature
            qw = p + rw[4] * (q - p)
            qc = p + rc[4] * (q - p)
            assert np.allclose(qw - np.array(rw[5:]), qc - np.array(rc[5:]), atol=tol)
    assert it_warm < 0.7 * it_cold
    assert its_warm < 0.7 * its_cold


def test_warm_start_tolerates_stale_or_invalid_simplex():
    """A warm simplex from another polytope, out-of-range indices or a bad count are ignored
    or repaired: the answer is the cold-start one."""
    poly = box([1.0, 2.0, 0.5])
    verts, fn, fh = _arrays(poly)
    ref = gjk.point_query(2.0, 0.3, 0.1, verts, fn, fh, np.zeros(5, np.int64))
    for warm in ([4, 0, 1, 2, 3], [3, 7, 7, 7, 0], [2, 99, -1, 0, 0], [9, 0, 0, 0, 0],
                 [-3, 0, 0, 0, 0]):
        w = np.array(warm, np.int64)
        assert np.allclose(gjk.point_query(2.0, 0.3, 0.1, verts, fn, fh, w), ref, atol=1e-12)
        assert 1 <= w[0] <= 4


@numba.njit
def _query_loop(pts, verts, fn, fh, warm, reps):
    acc = 0.0
    for _ in range(reps):
        for i in range(pts.shape[0] - 1):
            acc += gjk.point_query(pts[i, 0], pts[i, 1], pts[i, 2], verts, fn, fh, warm)[0]
            acc += gjk.segment_query(pts[i, 0], pts[i, 1], pts[i, 2], pts[i + 1, 0],
                                     pts[i + 1, 1], pts[i + 1, 2], verts, fn, fh, warm)[0]
    return acc


def test_query_kernels_do_not_allocate():
    """point_query and segment_query allocate nothing: numba's allocation counter grows by the
    same amount (argument handling only) for 1 and for 50 passes over inside and outside
    points and segments."""
    from numba.core.runtime import _nrt_python, rtsys

    rng = np.random.default_rng(3)
    poly = box(1.15)
    pts = rng.uniform(-1.2, 1.2, size=(200, 3))
    warm = np.zeros(5, np.int64)
    _query_loop(pts, *_arrays(poly), warm, 1)
    was_enabled = _nrt_python.memsys_stats_enabled()
    _nrt_python.memsys_enable_stats()
    try:
        s0 = rtsys.get_allocation_stats()
        _query_loop(pts, *_arrays(poly), warm, 1)
        s1 = rtsys.get_allocation_stats()
        _query_loop(pts, *_arrays(poly), warm, 50)
        s2 = rtsys.get_allocation_stats()
    finally:
        if not was_enabled:
            _nrt_python.memsys_disable_stats()
    assert s2.alloc - s1.alloc == s1.alloc - s0.alloc


# --------------------------------------------------------------------- degenerate queries


def test_queries_on_vertex_edge_face_and_parallel_segments():
    """Points exactly on a vertex, an edge or a face, coincident segment endpoints and segments
    parallel to or lying in a face give finite, exact answers (no NaN, no endless loop)."""
    poly = box([1.0, 2.0, 3.0])
    verts, fn, fh = _arrays(poly)
    w = np.zeros(5, np.int64)
    for p in ([0.5, 1.0, 1.5], [0.5, 1.0, 0.0], [0.5, 0.0, 0.0], [0.5, 0.3, -0.2]):
        d, nx, ny, nz, cx, cy, cz = gjk.point_query(*p, verts, fn, fh, w)
        assert abs(d) <= 1e-12 and np.allclose([cx, cy, cz], p, atol=1e-12)
        assert abs(np.hypot(nx, np.hypot(ny, nz)) - 1.0) < 1e-12
    # segment parallel to the +x face, outside at distance 0.25
    r = gjk.segment_query(0.75, -0.4, 0.2, 0.75, 0.6, 0.2, verts, fn, fh, w)
    assert r[0] == pytest.approx(0.25, abs=1e-12) and np.allclose(r[1:4], [1, 0, 0])
    # segment lying in the +x face plane, crossing the face: depth 0 on that face
    r = gjk.segment_query(0.5, -3.0, 0.2, 0.5, 3.0, 0.2, verts, fn, fh, w)
    assert abs(r[0]) <= 1e-12 and np.allclose(r[1:4], [1, 0, 0])
    # segment through two opposite vertices: deepest point at the centre
    r = gjk.segment_query(-0.6, -1.2, -1.8, 0.6, 1.2, 1.8, verts, fn, fh, np.zeros(5, np.int64))
    assert r[0] == pytest.approx(-0.5, abs=1e-12) and r[4] == pytest.approx(0.5, abs=1e-12)
    # segment through the box along x: deepest at x = 0, depth 0.5 to a +-x face
    r = gjk.segment_query(-2.0, 0.1, 0.2, 2.0, 0.1, 0.2, verts, fn, fh, np.zeros(5, np.int64))
    assert r[0] == pytest.approx(-0.5, abs=1e-12) and r[4] == pytest.approx(0.5, abs=1e-12)
    assert abs(abs(r[1]) - 1.0) < 1e-12
    # segment in a box corner region crossing the x and y faces: the kink of the envelope
    r = gjk.segment_query(0.7, 0.6, 0.0, 0.1, 1.2, 0.0, verts, fn, fh, np.zeros(5, np.int64))
    assert r[0] == pytest.approx(-0.1, abs=1e-12) and r[4] == pytest.approx(0.5, abs=1e-12)
    assert np.allclose(r[5:], [0.4, 1.0, 0.0]) or np.allclose(r[5:], [0.5, 0.9, 0.0])
    # coincident endpoints outside an edge
    r = gjk.segment_query(1.5, 2.0, 0.0, 1.5, 2.0, 0.0, verts, fn, fh, np.zeros(5, np.int64))
    assert r[0] == pytest.approx(np.hypot(1.0, 1.0)) and r[4] == 0.0
    # a point very far away, and a point at the centre (equidistant faces)
    r = gjk.point_query(1e6, 1e6, 1e6, verts, fn, fh, np.zeros(5, np.int64))
    assert r[0] == pytest.approx(np.linalg.norm(np.array([1e6, 1e6, 1e6]) - [0.5, 1, 1.5]))
    r = gjk.point_query(0.0, 0.0, 0.0, verts, fn, fh, np.zeros(5, np.int64))
    assert r[0] == pytest.approx(-0.5)


def test_signed_distance_shapes_and_box_values():
    """ConvexPolyhedron.signed_distance: (P,) and (P, 3) for many points, scalars for one;
    box values by hand (face, edge and corner regions, inside)."""
    poly = box(2.0)
    d, n = poly.signed_distance([[3.0, 0, 0], [2.0, 2.0, 0], [2, 2, 2], [0.5, 0, 0]])
    assert d.shape == (4,) and n.shape == (4, 3)
    assert np.allclose(d, [2.0, np.sqrt(2), np.sqrt(3), -0.5])
    assert np.allclose(n, [[1, 0, 0], [2 ** -0.5, 2 ** -0.5, 0], [3 ** -0.5] * 3, [1, 0, 0]])
    d1, n1 = poly.signed_distance([3.0, 0, 0])
    assert isinstance(d1, float) and n1.shape == (3,)
    with pytest.raises(ProblemError, match="points"):
        poly.signed_distance([[1.0, 2.0]])


# ---------------------------------------------------------------------------- box, inertia


def test_box_faces_edges_volume_inertia():
    """box(a, b, c): 6 faces, 12 edges, 8 vertices, volume abc, centroid 0, bounding radius
    half the diagonal, inertia m(b^2 + c^2)/12 etc.; faces counter-clockwise from outside."""
    a, b, c = 1.0, 2.0, 3.0
    poly = box([a, b, c])
    assert len(poly.faces) == 6 and len(poly.edges) == 12 and len(poly.vertices) == 8
    assert poly.face_normals.shape == (6, 3) and poly.face_offsets.shape == (6,)
    assert poly.volume == pytest.approx(a * b * c, rel=1e-14)
    assert np.allclose(poly.centroid, 0.0, atol=1e-15)
    assert poly.bounding_radius == pytest.approx(0.5 * np.sqrt(a * a + b * b + c * c))
    m = 5.0
    assert np.allclose(poly.inertia(m), np.diag([m * (b * b + c * c) / 12, m * (a * a + c * c) / 12,
                                                 m * (a * a + b * b) / 12]), atol=1e-13)
    assert np.allclose(np.sort(np.abs(poly.face_offsets)), np.sort([a, a, b, b, c, c]) / 2)
    for f, n in zip(poly.faces, poly.face_normals):
        assert len(f) == 4
        p = poly.vertices[f]
        area = 0.5 * sum(np.cross(p[i], p[(i + 1) % 4]) for i in range(4))
        assert area @ n > 0  # counter-clockwise seen from outside
    cube = box(1.15)
    assert cube.volume == pytest.approx(1.15 ** 3) and "6 faces" in repr(cube)
    assert np.all(cube.face_normals @ np.zeros(3) <= cube.face_offsets)


def test_regular_tetrahedron_inertia_closed_form():
    """A solid regular tetrahedron of edge L has I = m L^2 / 20 about every centroidal axis."""
    L = 1.7
    v = np.array([[1, 1, 1], [1, -1, -1], [-1, 1, -1], [-1, -1, 1]], float) * L / np.sqrt(8)
    poly = ConvexPolyhedron(v + [0.3, -1.0, 2.0])
    assert poly.volume == pytest.approx(L ** 3 / (6 * np.sqrt(2)), rel=1e-13)
    assert np.allclose(poly.centroid, [0.3, -1.0, 2.0])
    assert np.allclose(poly.inertia(2.0), np.eye(3) * 2.0 * L * L / 20, atol=1e-13)
    assert len(poly.faces) == 4 and len(poly.edges) == 6


def test_random_tetrahedron_inertia_monte_carlo():
    """Inertia of an irregular tetrahedron against Monte-Carlo sampling (400k uniform points,
    tolerance 1.5% of the largest moment, about 5 standard errors)."""
    rng = np.random.default_rng(11)
    v = np.array([[0.0, 0, 0], [2.0, 0.1, 0], [0.3, 1.2, 0.2], [0.4, 0.5, 0.9]])
    poly = ConvexPolyhedron(v)
    w = rng.dirichlet(np.ones(4), size=400_000)
    x = w @ v - poly.centroid
    m = 4.0
    mc = m * (np.eye(3) * np.mean(np.einsum("ij,ij->i", x, x)) - x.T @ x / len(x))
    assert np.allclose(poly.inertia(m), mc, atol=0.015 * np.abs(mc).max())
    assert np.allclose(poly.centroid, v.mean(axis=0))


def test_merged_faces_of_an_octagonal_prism():
    """Coplanar hull triangles merge: an octagonal prism has 10 faces, 24 edges and octagons
    ordered counter-clockwise from outside."""
    t = np.arange(8) * np.pi / 4
    ring = np.column_stack([np.cos(t), np.sin(t), np.zeros(8)])
    poly = ConvexPolyhedron(np.vstack([ring + [0, 0, -0.5], ring + [0, 0, 0.5]]))
    assert len(poly.faces) == 10 and len(poly.edges) == 24
    top = [f for f, n in zip(poly.faces, poly.face_normals) if n[2] > 0.9][0]
    p = poly.vertices[top]
    assert len(top) == 8
    assert np.all(np.cross(p - p.mean(0), np.roll(p, -1, 0) - p.mean(0))[:, 2] > 0)


# ------------------------------------------------------------------------------ validation

_CUBE = box(1.0).vertices


@pytest.mark.parametrize("points, words", [
    ([["a", "b", "c"]] * 4, "array of finite numbers"),
    ([[0, 0, 0], [1, 0], [0, 1, 0], [0, 0, 1]], "array of finite numbers"),
    (np.zeros((5, 2)), "shape (5, 2)"),
    (np.zeros(12), "shape (12,)"),
    (np.vstack([_CUBE[:7], [np.nan, 0, 0]]), "point 7 is not finite"),
    (np.vstack([_CUBE[:7], [np.inf, 0, 0]]), "point 7 is not finite"),
    (_CUBE[:3], "at least 4 points"),
    ([[0, 0, 0], [1, 0, 0], [0, 1, 0], [1, 1, 0]], "coplanar"),
    ([[0, 0, 0], [1, 0, 0], [2, 0, 0], [3, 0, 0]], "coplanar or collinear"),
    ([[0, 0, 0], [1, 0, 0], [0, 1, 0], [1, 1, 1e-12]], "coplanar"),
    (np.zeros((4, 3)), "coincide"),
    (np.vstack([_CUBE, _CUBE[2]]), "points 2 and 8 coincide"),
    (np.vstack([_CUBE, [0.1, 0.0, 0.2]]), "point 8"),
    (np.vstack([_CUBE, [0.5, 0.0, 0.1]]), "point 8"),  # on a face: redundant
    (np.vstack([_CUBE, [0.5, 0.5, 0.0]]), "point 8"),  # on an edge: redundant
    (np.vstack([[0.0, 0, 0], _CUBE]), "point 0"),  # interior point first
])
def test_invalid_vertices_raise_geometry_error(points, words):
    """Every invalid vertex set raises GeometryError naming the key path and the reason."""
    with pytest.raises(GeometryError) as info:
        ConvexPolyhedron(points, path="target.vertices_m")
    msg = str(info.value)
    assert msg.startswith("target.vertices_m: ") and words in msg, msg
    assert "\n" not in msg
    assert info.value.path == "target.vertices_m"
    assert isinstance(info.value, ValueError)


@pytest.mark.parametrize("size", [-1.0, 0.0, [1.0, 2.0], [1.0, np.nan, 1.0], "big", [1, 2, -3]])
def test_invalid_box_size_raises(size):
    """box() rejects non-positive, non-finite or wrongly shaped sizes with the key path."""
    with pytest.raises(GeometryError, match=r"^target\.size_m: "):
        box(size)


def test_invalid_mass_and_offset_raise():
    """inertia(mass) needs mass > 0; translated(offset) needs 3 finite numbers."""
    poly = box(1.0)
    with pytest.raises(ProblemError, match="mass_kg"):
        poly.inertia(0.0)
    with pytest.raises(ProblemError, match="offset"):
        poly.translated([1.0, 2.0])


def test_attributes_are_read_only_float64():
    """Geometry arrays are float64 (int64 for indices), C-contiguous and read-only."""
    poly = box(1.15)
    for a in (poly.vertices, poly.face_normals, poly.face_offsets, poly.centroid):
        assert a.dtype == np.float64 and a.flags.c_contiguous and not a.flags.writeable
    assert poly.edges.dtype == np.int64 and poly.edges.shape == (12, 2)
    assert np.all(poly.edges[:, 0] < poly.edges[:, 1])
    assert np.allclose(np.linalg.norm(poly.face_normals, axis=1), 1.0)
