"""Tangle measure of a trajectory: how many times the tether wraps the target, and itself.

Definitions (``docs/capture_metric.md``, "Tangle measure").

*Closed tether curves.* The tether graph of a tree topology ('x', 'star', 'line') has no closed
loops of its own. For each pair of robots ``i < j`` joined by the tether, the **robot loop**
``C_ij`` is the polygon robot_i → (the tether path through the graph) → robot_j, closed by the
straight chord robot_j → robot_i. A graph with cycles adds one loop per cycle of a cycle basis
(the fundamental cycles of a breadth-first spanning forest). An element stowed on a reel (rest
length ``inf``) has both its nodes at the robot: it is taken as zero length (the path's nodes
from the robot up to the last stowed one sit at the robot's position).

*Wraps.* The winding number of a loop about a body axis of the target, the axis taken as the
infinite line through the centre of mass: the total angle the loop's projection onto the plane
normal to the axis turns about the axis, over 2π (:func:`winding_about_line`, exact for polygons:
a straight segment turns through the signed angle between its ends' projections). It counts
as a wrap of the target when the loop

1. stays clear of the axis line by ``WRAP_CLEARANCE`` × the target's inscribed radius: on the
   line the integer is undefined, and a loop that passes close to it, such as every loop through
   the hub while the hub lies over the axis's end, has a winding that small offsets decide, which
   is no wrap of the target about that axis (a tether wrapped round the target lies outside it,
   further from the axis; the margin is a quarter of the inscribed radius, not all of it, since a
   soft contact lets the net sink into the target); and
2. reaches into the target's extent along the axis: a loop entirely in front of (or behind) the
   target, such as a flat net before contact, may wind about the line without being round the
   target.

``wraps`` is the largest ``|winding|`` over loops and the three axes that count, 0 when none
does.

*Links.* The Gauss linking number of two closed tether curves (:func:`linking_number`, exact for
polygons: the signed solid angle of each pair of segments, Klenin & Langowski 2000). Robot loops
of a tree all pass through its junction, where the integer is undefined, and the chords of
robots facing each other across the net cross in its middle; the pairs measured are the loops
of *neighbouring* robots (consecutive around the net's centre at the first sample) with no robot
in common, and the loops of the cycle basis, with every node two loops share cut out of both (the
loop passes straight from the node before it to the node after). A pair that shares an element,
or whose curves come within ``LINK_CLEARANCE`` × the median element rest length of each other
(where a touch decides the integer), is left out. ``links`` is the largest ``|Lk|``, 0 when no
pair is measured.
"""

from __future__ import annotations

import math
from collections import deque

import numpy as np
from numba import njit

from ..orbit import quat_matrix
from .self_contact import segment_closest
from .trajectory import Trajectory

WRAP_CLEARANCE = 0.25  # a loop closer to an axis than this share of the target's inscribed radius has no winding
LINK_CLEARANCE = 0.25  # pairs of loops closer than this share of the median element rest length are left out


# ----------------------------------------------------------------------------- exact formulas

@njit(cache=True)
def _seg_dist2(p1, p2, q1, q2):
    """Squared distance between the segments p1p2 and q1q2 (closest points, clamped)."""
    _, _, gx, gy, gz = segment_closest(p1[0], p1[1], p1[2], p2[0], p2[1], p2[2], q1[0], q1[1], q1[2],
                                       q2[0], q2[1], q2[2])
    return gx * gx + gy * gy + gz * gz


@njit(cache=True)
def _triangle_tan(ax, ay, az, la, bx, by, bz, lb, cx, cy, cz, lc):
    """(den, num) with tan(Ω/2) = num / den for the signed solid angle Ω of the spherical
    triangle of directions a, b, c (lengths la, lb, lc): Van Oosterom & Strackee (IEEE Trans.
    Biomed. Eng. 30 (1983) 125), num = a·(b × c), den = |a||b||c| + (a·b)|c| + (a·c)|b| + (b·c)|a|."""
    num = ax * (by * cz - bz * cy) + ay * (bz * cx - bx * cz) + az * (bx * cy - by * cx)
    den = (la * lb * lc + (ax * bx + ay * by + az * bz) * lc + (ax * cx + ay * cy + az * cz) * lb
           + (bx * cx + by * cy + bz * cz) * la)
    return den, num


@njit(cache=True)
def _quad_omega(a, la, b, lb, c, lc, d, ld):
    """Signed solid angle Ω of two segments p1→p2 and p3→p4, the area of the sphere swept by the
    direction from a point of the first to a point of the second (Klenin & Langowski 2000, eqs.
    13-16; the pair's Gauss integral is Ω / 4π): the spherical quadrilateral of a = r13, b = r14,
    c = r24, d = r23 (lengths la … ld), 0 for coplanar or degenerate pairs. Summed as the two
    triangles a b c and a c d, their half-angles added as the argument of the product of
    (den + i num); the quadrilateral lies in an open hemisphere (two skew segments are seen
    from each other along directions with a positive component on their common normal), so the
    sum stays within (−π, π) and one atan2 gives it."""
    d1, n1 = _triangle_tan(a[0], a[1], a[2], la, b[0], b[1], b[2], lb, c[0], c[1], c[2], lc)
    d2, n2 = _triangle_tan(a[0], a[1], a[2], la, c[0], c[1], c[2], lc, d[0], d[1], d[2], ld)
    return -2.0 * math.atan2(d1 * n2 + n1 * d2, d1 * d2 - n1 * n2)


@njit(cache=True)
def _gauss_sum(A, B, closed_a, closed_b, clear):
    """Σ Ω / 4π over the segment pairs of the polylines A (n, 3), B (m, 3), and the squared
    distance between them where it is below ``clear`` (else a value above ``clear``²).

    For each segment p1→p2 of A the vectors from p1 and from p2 to every vertex of B and their
    lengths are formed once (those from p2 serve the next segment's p1)."""
    n, m = A.shape[0], B.shape[0]
    na = n if closed_a else n - 1
    nb = m if closed_b else m - 1
    lb = np.empty(m)
    for j in range(m):
        q = B[(j + 1) % m] - B[j]
        lb[j] = math.sqrt(q[0] * q[0] + q[1] * q[1] + q[2] * q[2])
    r1, r2 = np.empty((m, 3)), np.empty((m, 3))
    l1, l2 = np.empty(m), np.empty(m)
    for j in range(m):
        for k in range(3):
            r2[j, k] = B[j, k] - A[0, k]
        l2[j] = math.sqrt(r2[j, 0] ** 2 + r2[j, 1] ** 2 + r2[j, 2] ** 2)
    total = 0.0
    d2 = np.inf
    for i in range(na):
        p1, p2 = A[i], A[(i + 1) % n]
        r1, r2 = r2, r1  # vectors from p1: last segment's from its end
        l1, l2 = l2, l1
        for j in range(m):
            for k in range(3):
                r2[j, k] = B[j, k] - p2[k]
            l2[j] = math.sqrt(r2[j, 0] ** 2 + r2[j, 1] ** 2 + r2[j, 2] ** 2)
        la = math.sqrt((p2[0] - p1[0]) ** 2 + (p2[1] - p1[1]) ** 2 + (p2[2] - p1[2]) ** 2)
        for j in range(nb):
            jn = (j + 1) % m
            # a = r13, b = r14, c = r24, d = r23
            total += _quad_omega(r1[j], l1[j], r1[jn], l1[jn], r2[jn], l2[jn], r2[j], l2[j])
            # the segments are at least |p1 p3| − |p1 p2| − |p3 p4| apart: the exact distance only
            # where that bound does not clear
            bound = l1[j] - la - lb[j]
            if bound > clear:
                d2 = min(d2, bound * bound)
            else:
                d2 = min(d2, _seg_dist2(p1, p2, B[j], B[jn]))
    return total / (4.0 * math.pi), d2


@njit(cache=True)
def _gauss_series(A, B, clear, lk, d2):
    """Per sample k, the Gauss sum of the closed polygons A[k] (T, n, 3), B[k] (T, m, 3) into
    ``lk`` and their squared distance (where below ``clear[k]``²) into ``d2``."""
    for k in range(A.shape[0]):
        lk[k], d2[k] = _gauss_sum(A[k], B[k], True, True, clear[k])


def linking_number(curve_a, curve_b, closed: bool = True) -> float:
    """Gauss linking number of the closed polygons ``curve_a (n, 3)`` and ``curve_b (m, 3)`` (each
    closed by its last-to-first segment), computed exactly: the sum over segment pairs of the
    signed solid angle Ω they subtend, divided by 4π (Klenin & Langowski, "Computation of writhe
    in modeling of supercoiled DNA", Biopolymers 54 (2000) 307-317, eqs. 13-16; Banchoff,
    "Self-linking numbers of space polygons", Indiana Univ. Math. J. 25 (1976) 1171-1188), each
    Ω the spherical quadrilateral of the four end-to-end directions, summed as two triangles by
    Van Oosterom & Strackee's formula (accurate where asin of a dot product is not). An integer
    up to rounding (~1e-12) for disjoint curves; undefined (the value jumps by 1) where they
    touch: NaN when they meet (closer than 1e-12 × their size). With ``closed=False`` the
    polylines are open and the value is the Gauss double integral of the open pair (not an
    integer)."""
    A = np.ascontiguousarray(curve_a, float).reshape(-1, 3)
    B = np.ascontiguousarray(curve_b, float).reshape(-1, 3)
    if len(A) < 2 or len(B) < 2:
        return 0.0
    tol = 1e-12 * max(np.ptp(A, axis=0).max(), np.ptp(B, axis=0).max())
    lk, d2 = _gauss_sum(A, B, closed, closed, tol)
    return float("nan") if not d2 > tol * tol else float(lk)


def _winding(P, e1, e2, clearance):
    """Winding numbers (...,) of the closed polygons P (..., n, 3) about the lines through the
    origin along e1 × e2 (e1, e2 (..., 3) orthonormal), and the polygons' distances (...,) to them."""
    x = np.einsum("...ni,...i->...n", P, e1)
    y = np.einsum("...ni,...i->...n", P, e2)
    xn, yn = np.roll(x, -1, axis=-1), np.roll(y, -1, axis=-1)
    turn = np.arctan2(x * yn - y * xn, x * xn + y * yn).sum(axis=-1) / (2.0 * np.pi)
    # distance from the origin to each projected segment
    dx, dy = xn - x, yn - y
    ll = dx * dx + dy * dy
    with np.errstate(invalid="ignore", divide="ignore"):
        u = np.clip(np.where(ll > 0, -(x * dx + y * dy) / ll, 0.0), 0.0, 1.0)
    dist = np.sqrt(((x + u * dx) ** 2 + (y + u * dy) ** 2).min(axis=-1))
    w = np.rint(turn)
    return np.where(dist > clearance, w, np.nan), dist


def winding_about_line(curve, point, direction, clearance: float = 0.0) -> float:
    """Winding number of the closed polygon ``curve (n, 3)`` about the infinite line through
    ``point`` along ``direction`` (positive counter-clockwise seen from the tip of ``direction``):
    its linking number with the line, the total angle its projection onto the plane normal to the
    line turns about the line, over 2π. Exact for polygons (each straight segment turns through
    the signed angle between its ends, each in (−π, π)). NaN where the curve comes within
    ``clearance`` of the line or meets it (there the integer is undefined)."""
    P = np.asarray(curve, float).reshape(-1, 3) - np.asarray(point, float)
    d = np.asarray(direction, float)
    d = d / np.linalg.norm(d)
    ref = np.array([1.0, 0.0, 0.0]) if abs(d[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
    e1 = np.cross(d, ref)
    e1 /= np.linalg.norm(e1)
    e2 = np.cross(d, e1)
    if len(P) < 2:
        return 0.0
    w, _ = _winding(P, e1, e2, clearance)
    return float(w)


# ----------------------------------------------------------------------------- the tether's loops

def _adjacency(n: int, edges: np.ndarray) -> list[list[tuple[int, int]]]:
    adj: list[list[tuple[int, int]]] = [[] for _ in range(n)]
    for e, (i, j) in enumerate(edges):
        adj[int(i)].append((int(j), e))
        adj[int(j)].append((int(i), e))
    return adj


def _bfs(adj, root):
    parent = {root: (-1, -1)}
    q = deque([root])
    while q:
        a = q.popleft()
        for b, e in adj[a]:
            if b not in parent:
                parent[b] = (a, e)
                q.append(b)
    return parent


def _path(parent, a):
    """Nodes and edges from ``a`` up to the root of a BFS tree."""
    nodes, edges = [a], []
    while parent[a][0] >= 0:
        a, e = parent[a]
        nodes.append(a)
        edges.append(e)
    return nodes, edges


def tether_loops(traj: Trajectory) -> list[dict]:
    """The closed tether curves of the measure (module docstring): each a dict with ``name``
    (``"r0-r2"``, ``"cycle3"``), ``nodes`` (the polygon's node indices, closed last to first),
    ``edges`` (the elements along it, the closing chord not among them), ``robots``."""
    N = traj.node_pos.shape[1]
    edges = np.asarray(traj.edges, np.int64).reshape(-1, 2)
    adj = _adjacency(N, edges)
    robots = [int(r) for r in np.asarray(traj.robot_nodes, np.int64)]
    loops = []
    for a, ra in enumerate(robots):
        parent = _bfs(adj, ra)
        for b in range(a + 1, len(robots)):
            rb = robots[b]
            if rb not in parent or rb == ra:
                continue
            nodes, path_edges = _path(parent, rb)  # robot b up to robot a
            loops.append({"name": f"r{a}-r{b}", "nodes": nodes[::-1], "edges": path_edges[::-1], "robots": (a, b)})
    # cycle basis: the fundamental cycles of a BFS spanning forest
    seen: dict[int, tuple[int, int]] = {}
    depth: dict[int, int] = {}
    tree_edges = set()
    for root in range(N):
        if root in seen:
            continue
        parent = _bfs(adj, root)
        for v, (p, e) in parent.items():
            seen[v] = (p, e)
            if e >= 0:
                tree_edges.add(e)
        for v in parent:
            depth[v] = len(_path(parent, v)[1])
    for e, (i, j) in enumerate(edges):
        i, j = int(i), int(j)
        if e in tree_edges or i == j:
            continue
        pi, ei = [i], []
        pj, ej = [j], []
        while pi[-1] != pj[-1]:  # climb to the common ancestor
            if depth[pi[-1]] >= depth[pj[-1]]:
                p, pe = seen[pi[-1]]
                pi.append(p)
                ei.append(pe)
            else:
                p, pe = seen[pj[-1]]
                pj.append(p)
                ej.append(pe)
        nodes = pi + pj[-2::-1]  # i … ancestor … j, closed by the element j-i
        loops.append({"name": f"cycle{e}", "nodes": nodes, "edges": ei + ej[::-1] + [e], "robots": ()})
    return loops


def _loop_positions(traj: Trajectory, loop: dict) -> np.ndarray:
    """(T, n, 3) positions of a loop's nodes, stowed elements collapsed onto their robot."""
    P = np.array(traj.node_pos[:, loop["nodes"]], float)
    if loop["robots"] and traj.rest_length.size and loop["edges"]:
        stowed = ~np.isfinite(np.asarray(traj.rest_length, float)[:, loop["edges"]])  # (T, n-1)
        if stowed.any():
            n = P.shape[1]
            run = np.cumprod(stowed, axis=1).astype(bool)  # stowed from robot a outwards
            for k in range(1, n):
                P[:, k] = np.where(run[:, k - 1, None], P[:, 0], P[:, k])
            run = np.cumprod(stowed[:, ::-1], axis=1).astype(bool)[:, ::-1]  # from robot b inwards
            for k in range(n - 2, -1, -1):
                P[:, k] = np.where(run[:, k, None], P[:, n - 1], P[:, k])
    return P


def _neighbour_pairs(traj: Trajectory, loops: list[dict]) -> list[tuple[int, int]]:
    """Index pairs of the loops measured for links: robot loops of neighbouring robots (consecutive
    by angle about the robots' centroid, in their best-fit plane at the first sample) with no
    robot in common, and pairs of cycle loops; pairs sharing an element are dropped."""
    R = len(traj.robot_nodes)
    neighbour = set()
    if R >= 4 and traj.node_pos.shape[0]:
        p = np.asarray(traj.node_pos[0, traj.robot_nodes], float)
        if np.isfinite(p).all():
            c = p - p.mean(axis=0)
            _, _, vt = np.linalg.svd(c)
            order = np.argsort(np.arctan2(c @ vt[1], c @ vt[0]))
            neighbour = {tuple(sorted((int(order[k]), int(order[(k + 1) % R])))) for k in range(R)}
    chosen = [k for k, lp in enumerate(loops) if (lp["robots"] in neighbour or not lp["robots"])]
    pairs = []
    for a_, a in enumerate(chosen):
        for b in chosen[a_ + 1:]:
            la, lb = loops[a], loops[b]
            if set(la["robots"]) & set(lb["robots"]) or set(la["edges"]) & set(lb["edges"]):
                continue
            pairs.append((a, b))
    return pairs


# ----------------------------------------------------------------------------- the series

def _wrap_clearance(traj: Trajectory) -> float:
    from .metrics import _inscribed_radius

    return WRAP_CLEARANCE * _inscribed_radius(traj)


def tangle_series(traj: Trajectory, detail: bool = False) -> dict:
    """Per sample (T,): ``wraps``, the largest |winding| of a tether loop about a body axis of the
    target that counts as a wrap, and ``links``, the largest |linking number| between measured
    pairs of tether loops (module docstring); 0 where nothing counts, NaN at a sample where a
    node of a loop is not finite or where no node is within reach of the target (not measured:
    the target's bounding radius plus the capture metric's ``TETHER_REACH`` arm lengths). With ``detail``: ``winding`` (T, L, 3) signed, NaN where it does
    not count; ``linking`` (T, P) signed, NaN where left out; ``loops`` (names) and ``pairs``."""
    T_all = traj.t.size
    loops = tether_loops(traj)
    P_all = [_loop_positions(traj, lp) for lp in loops]
    finite_all = np.ones(T_all, bool)
    for P in P_all:
        finite_all &= np.isfinite(P).all(axis=(1, 2))
    # measured only within reach of the target (the capture metric's reach): far from it there is
    # nothing to wrap, and a long flight's samples would cost seconds
    measured = _within_reach(traj)
    idx = np.flatnonzero(measured)
    T = idx.size
    P_loops = [P[idx] for P in P_all]
    finite = finite_all[idx]

    # wraps: winding about the body axes through the centre of mass
    R = quat_matrix(np.asarray(traj.target_quat, float).reshape(T_all, 4)[idx])  # body -> LVLH, columns: body axes
    V = np.asarray(traj.target_vertices, float).reshape(-1, 3)
    lo = V.min(axis=0) if len(V) else np.zeros(3)
    hi = V.max(axis=0) if len(V) else np.zeros(3)
    rho = _wrap_clearance(traj)
    winding = np.full((T, len(loops), 3), np.nan)
    c = np.asarray(traj.target_pos, float)[idx][:, None, :]
    for q, P in enumerate(P_loops):
        X = P - c
        for ax in range(3):
            u, e1, e2 = R[:, :, ax], R[:, :, (ax + 1) % 3], R[:, :, (ax + 2) % 3]
            with np.errstate(invalid="ignore"):
                w, _ = _winding(X, e1, e2, rho)
                s = np.einsum("tni,ti->tn", X, u)
                reach = (s.min(axis=1) <= hi[ax]) & (s.max(axis=1) >= lo[ax])
            winding[:, q, ax] = np.where(reach, w, np.nan)
    counted = np.abs(np.nan_to_num(winding, nan=0.0))
    wraps = counted.max(axis=(1, 2), initial=0.0)

    # links: Gauss linking numbers of the measured pairs
    pairs = _neighbour_pairs(traj, loops)
    linking = np.full((T, len(pairs)), np.nan)
    rest = np.asarray(traj.rest_length, float).reshape(T_all, -1)[idx]
    if rest.size and np.isfinite(rest).any(axis=1).all():
        scale = np.nanmedian(np.where(np.isfinite(rest), rest, np.nan), axis=1)
    else:
        scale = np.array([np.median(r[np.isfinite(r)]) if np.isfinite(r).any() else 0.0 for r in rest]) \
            if rest.size else np.zeros(T)
    clear = LINK_CLEARANCE * scale
    for p, (a, b) in enumerate(pairs):
        shared = set(loops[a]["nodes"]) & set(loops[b]["nodes"])
        ka = [k for k, n in enumerate(loops[a]["nodes"]) if n not in shared]
        kb = [k for k, n in enumerate(loops[b]["nodes"]) if n not in shared]
        if len(ka) < 3 or len(kb) < 3:
            continue
        A = np.ascontiguousarray(P_loops[a][:, ka])
        B = np.ascontiguousarray(P_loops[b][:, kb])
        lk, d2 = np.empty(T), np.empty(T)
        _gauss_series(A, B, clear, lk, d2)
        linking[:, p] = np.where(d2 > clear * clear, np.rint(lk), np.nan)
    links = np.abs(np.nan_to_num(linking, nan=0.0)).max(axis=1, initial=0.0)

    def spread(x):  # back onto every sample: NaN where not measured
        full = np.full((T_all,) + x.shape[1:], np.nan)
        full[idx] = x
        return full

    out = {"wraps": spread(np.where(finite, wraps, np.nan)), "links": spread(np.where(finite, links, np.nan))}
    if detail:
        out.update(winding=spread(winding), linking=spread(linking), loops=[lp["name"] for lp in loops],
                   pairs=[(loops[a]["name"], loops[b]["name"]) for a, b in pairs])
    return out


def _within_reach(traj: Trajectory) -> np.ndarray:
    """(T,) bool: some node within the capture metric's reach of the target's centre (its bounding
    radius plus ``TETHER_REACH`` arm lengths); every sample without a target."""
    from .metrics import TETHER_REACH, _arm_length, _target_radius

    radius = _target_radius(traj)
    pos = np.asarray(traj.node_pos, float)
    if radius <= 0.0 or pos.size == 0:
        return np.ones(traj.t.size, bool)
    reach = radius + TETHER_REACH * _arm_length(traj)
    d2 = ((pos - np.asarray(traj.target_pos, float)[:, None, :]) ** 2).sum(axis=2)
    with np.errstate(invalid="ignore"):
        return ~(np.nanmin(np.where(np.isfinite(d2), d2, np.inf), axis=1) > reach * reach)
