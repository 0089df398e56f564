"""GJK distance and face-plane penetration queries against a convex polytope (paper §3.2).

The paper models the target as a convex polyhedron and uses "GJK collision detection ... to
calculate the penetration depth" of tether nodes and segments. This module holds the numba
kernels the simulator calls in its substep loop:

- :func:`point_query` — a tether node (point) against the polytope,
- :func:`segment_query` — a tether segment (capsule axis) against the polytope,
- :func:`points_signed_distance` — a vectorised helper used by
  :meth:`tetheropt.geometry.ConvexPolyhedron.signed_distance`.

Outside the polytope the Gilbert-Johnson-Keerthi algorithm gives the exact distance, using the
signed-volumes distance sub-algorithm of Montanari, Petrinic & Barbieri (ACM TOG 36(3), 2017).
When GJK finds the query enclosed (or touching) the penetration comes from the face planes:
``depth = min_f (h_f - n_f . p)`` for a point, and the deepest point of the segment for a
segment (an exact 1-D linear programme over the face lines).

Polytope data are plain arrays in the body frame:

- ``verts``  (V, 3) float64 vertex positions, m
- ``face_n`` (F, 3) float64 outward unit face normals
- ``face_h`` (F,)   float64 face offsets, m: inside <=> ``face_n @ x <= face_h`` for all faces
- ``warm``   (5,)   int64 ``[count, i0, i1, i2, i3]``: support indices of the last final
  simplex (warm start), updated in place. ``count = 0`` means cold start. For
  :func:`point_query` the indices are vertex indices; for :func:`segment_query` they are
  ``2 * vertex + endpoint`` (endpoint 0 is ``a``, 1 is ``b``).

The query functions allocate nothing: all work is in scalar locals and the caller's arrays.
"""

import numba
import numpy as np

MAX_ITERATIONS = 64
"""Cap on GJK support evaluations per query."""

EPS_REL = 1e-12
"""GJK stops when ``|v|^2 - v.w <= EPS_REL |v|^2`` (relative duality gap of the distance)."""

TOUCH_DIST_M = 1e-12
"""Below this GJK distance the query counts as touching and the face planes decide."""

_TOUCH2 = TOUCH_DIST_M * TOUCH_DIST_M


# ----------------------------------------------------------------------------------------------
# Small vector helpers on 3-tuples (kept in registers by LLVM).


@numba.njit(cache=True, _nrt=False)  # no allocation: no reference counting (see kernels.advance)
def _dot(a, b):
    return a[0] * b[0] + a[1] * b[1] + a[2] * b[2]


@numba.njit(cache=True, _nrt=False)  # no allocation: no reference counting (see kernels.advance)
def _sub(a, b):
    return (a[0] - b[0], a[1] - b[1], a[2] - b[2])


@numba.njit(cache=True, _nrt=False)  # no allocation: no reference counting (see kernels.advance)
def _cross(a, b):
    return (a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0])


@numba.njit(cache=True, _nrt=False)  # no allocation: no reference counting (see kernels.advance)
def _triple(a, b, c):
    return _dot(a, _cross(b, c))


@numba.njit(cache=True, _nrt=False)  # no allocation: no reference counting (see kernels.advance)
def _comb2(l0, p0, l1, p1):
    return (l0 * p0[0] + l1 * p1[0], l0 * p0[1] + l1 * p1[1], l0 * p0[2] + l1 * p1[2])


@numba.njit(cache=True, _nrt=False)  # no allocation: no reference counting (see kernels.advance)
def _comb3(l0, p0, l1, p1, l2, p2):
    return (
        l0 * p0[0] + l1 * p1[0] + l2 * p2[0],
        l0 * p0[1] + l1 * p1[1] + l2 * p2[1],
        l0 * p0[2] + l1 * p1[2] + l2 * p2[2],
    )


@numba.njit(cache=True, _nrt=False)  # no allocation: no reference counting (see kernels.advance)
def _proj2(p, k):
    """Coordinates of ``p`` in the plane orthogonal to axis ``k``, (i, j, k) cyclic."""
    if k == 0:
        return p[1], p[2]
    if k == 1:
        return p[2], p[0]
    return p[0], p[1]


@numba.njit(cache=True, _nrt=False)  # no allocation: no reference counting (see kernels.advance)
def _area2(a, b, c):
    return (b[0] - a[0]) * (c[1] - a[1]) - (b[1] - a[1]) * (c[0] - a[0])


# ----------------------------------------------------------------------------------------------
# Signed-volumes distance sub-algorithm (Montanari et al. 2017): closest point of a 1-, 2- or
# 3-simplex to the origin as barycentric weights; zero weight = vertex dropped from the simplex.


@numba.njit(cache=True, _nrt=False)  # no allocation: no reference counting (see kernels.advance)
def _s1d(p0, p1):
    """Closest point of segment p0-p1 to the origin: weights (l0, l1)."""
    t = _sub(p1, p0)
    tt = _dot(t, t)
    if tt <= 1e-30 * (_dot(p0, p0) + _dot(p1, p1)) or tt == 0.0:
        if _dot(p0, p0) <= _dot(p1, p1):
            return 1.0, 0.0
        return 0.0, 1.0
    u = -_dot(p0, t) / tt
    if u <= 0.0:
        return 1.0, 0.0
    if u >= 1.0:
        return 0.0, 1.0
    return 1.0 - u, u


@numba.njit(cache=True, _nrt=False)  # no allocation: no reference counting (see kernels.advance)
def _s2d(p0, p1, p2):
    """Closest point of triangle p0 p1 p2 to the origin: weights (l0, l1, l2)."""
    e1 = _sub(p1, p0)
    e2 = _sub(p2, p0)
    n = _cross(e1, e2)
    nn = _dot(n, n)
    c0 = True
    c1 = True
    c2 = True
    if nn > 1e-24 * _dot(e1, e1) * _dot(e2, e2) and nn > 0.0:
        t = _dot(p0, n) / nn
        po = (n[0] * t, n[1] * t, n[2] * t)  # projection of the origin onto the plane
        ax = abs(n[0])
        ay = abs(n[1])
        az = abs(n[2])
        k = 0
        if ay > ax and ay >= az:
            k = 1
        elif az > ax and az > ay:
            k = 2
        mu = n[k]
        q0 = _proj2(p0, k)
        q1 = _proj2(p1, k)
        q2 = _proj2(p2, k)
        qo = _proj2(po, k)
        a0 = _area2(qo, q1, q2)
        a1 = _area2(q0, qo, q2)
        a2 = _area2(q0, q1, qo)
        c0 = not (a0 * mu > 0.0)
        c1 = not (a1 * mu > 0.0)
        c2 = not (a2 * mu > 0.0)
        if not (c0 or c1 or c2):
            s = a0 + a1 + a2
            return a0 / s, a1 / s, a2 / s
    # The origin projects outside (or the triangle is degenerate): best edge facing it.
    best = np.inf
    r0 = 1.0
    r1 = 0.0
    r2 = 0.0
    if c0:
        l1, l2 = _s1d(p1, p2)
        v = _comb2(l1, p1, l2, p2)
        d = _dot(v, v)
        if d < best:
            best = d
            r0, r1, r2 = 0.0, l1, l2
    if c1:
        l0, l2 = _s1d(p0, p2)
        v = _comb2(l0, p0, l2, p2)
        d = _dot(v, v)
        if d < best:
            best = d
            r0, r1, r2 = l0, 0.0, l2
    if c2:
        l0, l1 = _s1d(p0, p1)
        v = _comb2(l0, p0, l1, p1)
        d = _dot(v, v)
        if d < best:
            best = d
            r0, r1, r2 = l0, l1, 0.0
    return r0, r1, r2


@numba.njit(cache=True, _nrt=False)  # no allocation: no reference counting (see kernels.advance)
def _s3d(p0, p1, p2, p3):
    """Closest point of tetrahedron p0..p3 to the origin: (l0, l1, l2, l3, enclosed)."""
    e1 = _sub(p1, p0)
    e2 = _sub(p2, p0)
    e3 = _sub(p3, p0)
    det = _triple(e1, e2, e3)
    scale = np.sqrt(_dot(e1, e1) * _dot(e2, e2) * _dot(e3, e3))
    c0 = True
    c1 = True
    c2 = True
    c3 = True
    if abs(det) > 1e-12 * scale and det != 0.0:
        # Signed volumes of the tetrahedra with vertex j replaced by the origin.
        v0 = _triple(p1, p2, p3)
        v1 = -_triple(p0, p2, p3)
        v2 = _triple(p0, p1, p3)
        v3 = -_triple(p0, p1, p2)
        c0 = not (v0 * det > 0.0)
        c1 = not (v1 * det > 0.0)
        c2 = not (v2 * det > 0.0)
        c3 = not (v3 * det > 0.0)
        if not (c0 or c1 or c2 or c3):
            s = v0 + v1 + v2 + v3
            return v0 / s, v1 / s, v2 / s, v3 / s, True
    best = np.inf
    r0 = 1.0
    r1 = 0.0
    r2 = 0.0
    r3 = 0.0
    if c0:
        l1, l2, l3 = _s2d(p1, p2, p3)
        v = _comb3(l1, p1, l2, p2, l3, p3)
        d = _dot(v, v)
        if d < best:
            best = d
            r0, r1, r2, r3 = 0.0, l1, l2, l3
    if c1:
        l0, l2, l3 = _s2d(p0, p2, p3)
        v = _comb3(l0, p0, l2, p2, l3, p3)
        d = _dot(v, v)
        if d < best:
            best = d
            r0, r1, r2, r3 = l0, 0.0, l2, l3
    if c2:
        l0, l1, l3 = _s2d(p0, p1, p3)
        v = _comb3(l0, p0, l1, p1, l3, p3)
        d = _dot(v, v)
        if d < best:
            best = d
            r0, r1, r2, r3 = l0, l1, 0.0, l3
    if c3:
        l0, l1, l2 = _s2d(p0, p1, p2)
        v = _comb3(l0, p0, l1, p1, l2, p2)
        d = _dot(v, v)
        if d < best:
            best = d
            r0, r1, r2, r3 = l0, l1, l2, 0.0
    return r0, r1, r2, r3, False


# ----------------------------------------------------------------------------------------------
# GJK on the configuration-space obstacle  A - S  (A the polytope, S = {a} or segment a-b).


@numba.njit(cache=True, _nrt=False)  # no allocation: no reference counting (see kernels.advance)
def _wpt(k, verts, a, b, seg):
    """Configuration-space point of support index ``k``: vertex ``k >> seg`` minus endpoint
    ``k & seg`` (seg = 0 for a point, 1 for a segment)."""
    iv = k >> seg
    if (k & seg) == 0:
        return (verts[iv, 0] - a[0], verts[iv, 1] - a[1], verts[iv, 2] - a[2])
    return (verts[iv, 0] - b[0], verts[iv, 1] - b[1], verts[iv, 2] - b[2])


@numba.njit(cache=True, _nrt=False)  # no allocation: no reference counting (see kernels.advance)
def _put(m, k, lam, q0, q1, q2, q3, m0, m1, m2, m3):
    """Store (k, lam) in slot m of the compacted simplex."""
    if m == 0:
        q0 = k
        m0 = lam
    elif m == 1:
        q1 = k
        m1 = lam
    elif m == 2:
        q2 = k
        m2 = lam
    else:
        q3 = k
        m3 = lam
    return q0, q1, q2, q3, m0, m1, m2, m3


@numba.njit(cache=True, _nrt=False)  # no allocation: no reference counting (see kernels.advance)
def _reduce(n, k0, k1, k2, k3, verts, a, b, seg):
    """Closest point of the simplex to the origin; drop the vertices with zero weight.

    Returns ``(n, k0..k3, l0..l3, v, enclosed)`` with the kept simplex first.
    """
    p0 = _wpt(k0, verts, a, b, seg)
    p1 = p0
    p2 = p0
    p3 = p0
    if n >= 2:
        p1 = _wpt(k1, verts, a, b, seg)
    if n >= 3:
        p2 = _wpt(k2, verts, a, b, seg)
    if n >= 4:
        p3 = _wpt(k3, verts, a, b, seg)
    enclosed = False
    l0 = 1.0
    l1 = 0.0
    l2 = 0.0
    l3 = 0.0
    if n == 2:
        l0, l1 = _s1d(p0, p1)
    elif n == 3:
        l0, l1, l2 = _s2d(p0, p1, p2)
    elif n == 4:
        l0, l1, l2, l3, enclosed = _s3d(p0, p1, p2, p3)
    v = (
        l0 * p0[0] + l1 * p1[0] + l2 * p2[0] + l3 * p3[0],
        l0 * p0[1] + l1 * p1[1] + l2 * p2[1] + l3 * p3[1],
        l0 * p0[2] + l1 * p1[2] + l2 * p2[2] + l3 * p3[2],
    )
    m = 0
    q0 = 0
    q1 = 0
    q2 = 0
    q3 = 0
    m0 = 0.0
    m1 = 0.0
    m2 = 0.0
    m3 = 0.0
    if l0 > 0.0:
        q0, q1, q2, q3, m0, m1, m2, m3 = _put(m, k0, l0, q0, q1, q2, q3, m0, m1, m2, m3)
        m += 1
    if l1 > 0.0:
        q0, q1, q2, q3, m0, m1, m2, m3 = _put(m, k1, l1, q0, q1, q2, q3, m0, m1, m2, m3)
        m += 1
    if l2 > 0.0:
        q0, q1, q2, q3, m0, m1, m2, m3 = _put(m, k2, l2, q0, q1, q2, q3, m0, m1, m2, m3)
        m += 1
    if l3 > 0.0:
        q0, q1, q2, q3, m0, m1, m2, m3 = _put(m, k3, l3, q0, q1, q2, q3, m0, m1, m2, m3)
        m += 1
    if m == 0:  # cannot happen with finite input; keep one vertex so the state stays valid
        m = 1
        q0 = k0
        m0 = 1.0
    return m, q0, q1, q2, q3, m0, m1, m2, m3, v, enclosed


@numba.njit(cache=True, _nrt=False)  # no allocation: no reference counting (see kernels.advance)
def _gjk(a, b, seg, verts, warm):
    """GJK between the polytope and the point a (seg=0) or the segment a-b (seg=1).

    Returns ``(inside, dist, n, s, c, iterations)``: ``inside`` when the origin is enclosed
    or within :data:`TOUCH_DIST_M`; else the distance, the unit normal from the polytope's
    closest point ``c`` toward the segment point ``a + s (b - a)``.
    """
    nv = verts.shape[0]
    nk = nv << seg
    n = warm[0]
    ok = 1 <= n <= 4
    if ok:
        for j in range(n):
            kj = warm[1 + j]
            if kj < 0 or kj >= nk:
                ok = False
    k0 = 0
    k1 = 0
    k2 = 0
    k3 = 0
    if ok:
        k0 = warm[1]
        k1 = warm[2]
        k2 = warm[3]
        k3 = warm[4]
    else:
        n = 1
    n, k0, k1, k2, k3, l0, l1, l2, l3, v, enclosed = _reduce(n, k0, k1, k2, k3, verts, a, b, seg)
    vv = _dot(v, v)
    iterations = 0
    while (not enclosed) and vv > _TOUCH2 and iterations < MAX_ITERATIONS:
        iterations += 1
        # Support of A - S in direction -v.
        best = -np.inf
        iv = 0
        for i in range(nv):
            sv = -(v[0] * verts[i, 0] + v[1] * verts[i, 1] + v[2] * verts[i, 2])
            if sv > best:
                best = sv
                iv = i
        kw = iv << seg
        if seg == 1 and _dot(v, b) > _dot(v, a):
            kw += 1
        w = _wpt(kw, verts, a, b, seg)
        if vv - _dot(v, w) <= EPS_REL * vv:
            break
        if kw == k0 or (n >= 2 and kw == k1) or (n >= 3 and kw == k2) or (n >= 4 and kw == k3):
            break
        if n == 1:
            k1 = kw
        elif n == 2:
            k2 = kw
        else:
            k3 = kw
        r = _reduce(n + 1, k0, k1, k2, k3, verts, a, b, seg)
        v2 = r[9]
        vv2 = _dot(v2, v2)
        if (not r[10]) and vv2 >= vv:
            break  # no progress in floating point: keep the previous simplex
        n, k0, k1, k2, k3, l0, l1, l2, l3, v, enclosed = r
        vv = vv2
    warm[0] = n
    warm[1] = k0
    warm[2] = k1
    warm[3] = k2
    warm[4] = k3
    if enclosed or not (vv > _TOUCH2):
        return True, 0.0, (0.0, 0.0, 0.0), 0.0, (0.0, 0.0, 0.0), iterations
    # Witnesses: c on the polytope, s along the segment.
    cx = 0.0
    cy = 0.0
    cz = 0.0
    s = 0.0
    for j in range(n):
        if j == 0:
            kj = k0
            lj = l0
        elif j == 1:
            kj = k1
            lj = l1
        elif j == 2:
            kj = k2
            lj = l2
        else:
            kj = k3
            lj = l3
        iv = kj >> seg
        cx += lj * verts[iv, 0]
        cy += lj * verts[iv, 1]
        cz += lj * verts[iv, 2]
        if (kj & seg) == 1:
            s += lj
    if s > 1.0:
        s = 1.0
    dist = np.sqrt(vv)
    nrm = (-v[0] / dist, -v[1] / dist, -v[2] / dist)
    return False, dist, nrm, s, (cx, cy, cz), iterations


# ----------------------------------------------------------------------------------------------
# Face-plane penetration (inside or touching).


@numba.njit(cache=True, _nrt=False)  # no allocation: no reference counting (see kernels.advance)
def _point_planes(px, py, pz, face_n, face_h):
    """Point penetration: depth = min_f (h_f - n_f . p); c is the projection on that face."""
    best = np.inf
    fb = 0
    for f in range(face_h.shape[0]):
        d = face_h[f] - (face_n[f, 0] * px + face_n[f, 1] * py + face_n[f, 2] * pz)
        if d < best:
            best = d
            fb = f
    nx = face_n[fb, 0]
    ny = face_n[fb, 1]
    nz = face_n[fb, 2]
    return -best, nx, ny, nz, px + best * nx, py + best * ny, pz + best * nz


@numba.njit(cache=True, _nrt=False)  # no allocation: no reference counting (see kernels.advance)
def _envelope_at(s, a, d, face_n, face_h, tol, c):
    """One pass over the face lines g_f(s) = alpha_f - s beta_f at s, beta_f = n_f . d + c (``c``
    tilts every line alike: a linear term subtracted from the depth).

    Returns ``(g, alpha_max, beta_max, alpha_min, beta_min, face, g_face)``: the min g, the
    active lines (within tol of the min) with the largest and the smallest beta, and the
    active face most parallel to the segment (smallest |beta|, then smallest g).
    """
    gm = np.inf
    amax = 0.0
    bmax = -np.inf
    amin = 0.0
    bmin = np.inf
    fb = 0
    abest = np.inf
    gbest = np.inf
    qx = a[0] + s * d[0]
    qy = a[1] + s * d[1]
    qz = a[2] + s * d[2]
    for f in range(face_h.shape[0]):
        g = face_h[f] - (face_n[f, 0] * qx + face_n[f, 1] * qy + face_n[f, 2] * qz) - s * c
        if g <= gm + tol:  # only lines at (or near) the running min need their slope
            be = face_n[f, 0] * d[0] + face_n[f, 1] * d[1] + face_n[f, 2] * d[2] + c
            al = g + s * be
            if g < gm - tol:  # a clearly lower line: the active set restarts with it
                gm = g
                amax = al
                bmax = be
                amin = al
                bmin = be
                fb = f
                abest = abs(be)
                gbest = g
            else:  # (near) tie with the active set
                if g < gm:
                    gm = g
                if be > bmax:
                    amax = al
                    bmax = be
                if be < bmin:
                    amin = al
                    bmin = be
                if abs(be) < abest or (abs(be) == abest and g < gbest):
                    fb = f
                    abest = abs(be)
                    gbest = g
    return gm, amax, bmax, amin, bmin, fb, gbest


@numba.njit(cache=True, _nrt=False)  # no allocation: no reference counting (see kernels.advance)
def _segment_planes(a, b, face_n, face_h, c):
    """Deepest point of segment a-b inside the face planes (exact 1-D LP).

    Maximises the concave piecewise-linear ``g(s) = min_f (alpha_f - s beta_f)`` on [0, 1],
    ``alpha_f = h_f - n_f . a``, ``beta_f = n_f . (b - a) + c`` (``c = 0``: the depth itself; else
    the depth less ``s c``), by Kelley cutting planes: the
    face lines active at s = 0 (increasing) and s = 1 (decreasing) bound g from above; their
    crossing is evaluated and is optimal when g reaches the bound there or active lines of
    both slope signs meet; otherwise the active line replaces one of the two. Every step
    brings in a new face line, so the result is exact and finite (typically 2-3 passes over
    the faces). Returns ``(dist, nx, ny, nz, s, cx, cy, cz)`` with ``dist = -g(s*)``; among the
    faces attaining the min at s* it reports the one most parallel to the segment (smallest
    ``|beta_f|``), then the deepest.
    """
    d = _sub(b, a)
    tol = 1e-12 * (1.0 + np.sqrt(_dot(d, d)) + abs(a[0]) + abs(a[1]) + abs(a[2]))
    e0 = _envelope_at(0.0, a, d, face_n, face_h, tol, c)
    s = 0.0
    fb = e0[5]
    gb = e0[6]
    if e0[2] < 0.0:  # every line active at 0 increases: the optimum is to the right
        e1 = _envelope_at(1.0, a, d, face_n, face_h, tol, c)
        s = 1.0
        fb = e1[5]
        gb = e1[6]
        if e1[4] > 0.0:  # every line active at 1 decreases: interior optimum
            al0 = e0[1]
            be0 = e0[2]
            al1 = e1[3]
            be1 = e1[4]
            for _ in range(face_h.shape[0] + 2):
                s = (al0 - al1) / (be0 - be1)
                if s < 0.0:
                    s = 0.0
                elif s > 1.0:
                    s = 1.0
                gm, amax, bmax, amin, bmin, fb, gb = _envelope_at(s, a, d, face_n, face_h, tol, c)
                if gm >= al0 - s * be0 - tol or bmin <= 0.0 <= bmax:
                    break
                if bmax < 0.0:
                    al0 = amax
                    be0 = bmax
                else:
                    al1 = amin
                    be1 = bmin
    nx = face_n[fb, 0]
    ny = face_n[fb, 1]
    nz = face_n[fb, 2]
    qx = a[0] + s * d[0]
    qy = a[1] + s * d[1]
    qz = a[2] + s * d[2]
    return -gb, nx, ny, nz, s, qx + gb * nx, qy + gb * ny, qz + gb * nz


# ----------------------------------------------------------------------------------------------
# Public kernels.


@numba.njit(cache=True, _nrt=False)  # no allocation: no reference counting (see kernels.advance)
def point_query(px, py, pz, verts, face_n, face_h, warm):
    """Signed distance from point p (m, body frame) to the polytope (paper §3.2, GJK).

    Returns ``(dist, nx, ny, nz, cx, cy, cz)``. Outside: ``dist > 0`` is the Euclidean
    distance, ``n = (p - c)/|p - c|`` and ``c`` the closest point of the polytope. Inside or
    touching: ``dist = -depth`` with ``depth = min_f (h_f - n_f . p)``, ``n`` that face's
    outward normal and ``c = p + depth n`` on that face. ``warm`` (5,) int64 is read as a warm
    start when ``warm[0] > 0`` and overwritten with the final simplex (vertex indices).
    """
    p = (px, py, pz)
    inside, dist, nrm, s, c, it = _gjk(p, p, 0, verts, warm)
    if inside:
        return _point_planes(px, py, pz, face_n, face_h)
    return dist, nrm[0], nrm[1], nrm[2], c[0], c[1], c[2]


@numba.njit(cache=True, _nrt=False)  # no allocation: no reference counting (see kernels.advance)
def segment_query(ax, ay, az, bx, by, bz, verts, face_n, face_h, warm):
    """Signed distance from segment a-b (m, body frame) to the polytope (paper §3.2, GJK).

    Returns ``(dist, nx, ny, nz, s, cx, cy, cz)``: the segment point is ``a + s (b - a)``,
    ``c`` the polytope point and ``n`` the unit normal from ``c`` toward the segment point.
    Disjoint: GJK distance and witnesses. Intersecting: the deepest point of the segment by
    the face planes, ``dist = -depth``, ``n`` the face attaining the depth there and ``c`` the
    projection of the deepest point on that face. ``warm`` (5,) int64 as in
    :func:`point_query`, with support indices ``2 * vertex + endpoint``. ``a == b`` gives
    the answer of :func:`point_query` with ``s = 0``.
    """
    a = (ax, ay, az)
    b = (bx, by, bz)
    inside, dist, nrm, s, c, it = _gjk(a, b, 1, verts, warm)
    if inside:
        return _segment_planes(a, b, face_n, face_h, 0.0)
    if ax == bx and ay == by and az == bz:
        s = 0.0
    return dist, nrm[0], nrm[1], nrm[2], s, c[0], c[1], c[2]


@numba.njit(cache=True)
def points_signed_distance(points, verts, face_n, face_h, out_d, out_n):
    """Signed distance (P,) and outward normal (P, 3) of many points, into out_d and out_n.

    Consecutive points warm-start each other (one (5,) int64 buffer per call).
    """
    warm = np.zeros(5, np.int64)
    for i in range(points.shape[0]):
        d, nx, ny, nz, cx, cy, cz = point_query(
            points[i, 0], points[i, 1], points[i, 2], verts, face_n, face_h, warm
        )
        out_d[i] = d
        out_n[i, 0] = nx
        out_n[i, 1] = ny
        out_n[i, 2] = nz


@numba.njit(cache=True)
def point_query_iterations(px, py, pz, verts, warm):
    """Debug: number of GJK support evaluations :func:`point_query` makes (updates warm)."""
    p = (px, py, pz)
    return _gjk(p, p, 0, verts, warm)[5]


@numba.njit(cache=True, _nrt=False)  # no allocation: no reference counting (see kernels.advance)
def segment_query_iterations(ax, ay, az, bx, by, bz, verts, warm):
    """Debug: number of GJK support evaluations :func:`segment_query` makes (updates warm)."""
    return _gjk((ax, ay, az), (bx, by, bz), 1, verts, warm)[5]


@numba.njit(cache=True, _nrt=False)  # no allocation: no reference counting (see kernels.advance)
def max_face_violation(px, py, pz, face_n, face_h):
    """``max_f (n_f . p - h_f)``: the cheapest inside (<= 0) / outside test; not a distance."""
    m = -np.inf
    for f in range(face_h.shape[0]):
        g = face_n[f, 0] * px + face_n[f, 1] * py + face_n[f, 2] * pz - face_h[f]
        if g > m:
            m = g
    return m
