"""Tether self-contact: non-adjacent tether elements (capsules of the tether's radius) cannot pass
through each other (``contact.self_contact``).

Velocity-level and inelastic, as in cloth simulation (Bridson, Fedkiw & Anderson 2002): at the
step's positions x each candidate pair of elements (a = x_i x_j, b = x_k x_l) has its closest
points a(s), b(u), unit normal n from b to a and gap g = |a − b| − 2r. The step is symplectic
Euler, x⁺ = x + h v⁺, so the gap after the step is g + h n·(v⁺_a − v⁺_b) to first order. With
v* the velocities the other forces of the step give, a pair whose gap would close (or which
already overlaps) receives equal and opposite normal impulses λn at its closest points, spread to
its four nodes by the barycentric weights (1 − s, s, 1 − u, u), so that

    n·(v⁺_a − v⁺_b) ≥ −g/h          (g ≥ 0: the gap just closes)
    n·(v⁺_a − v⁺_b) ≥ −β g/h        (g < 0: the overlap is removed at the rate β/h)

with λ ≥ 0 (a contact only pushes). The impulse of one pair is (bias − v_n)/w with the effective
inverse mass w = (1 − s)²/m_i + s²/m_j + (1 − u)²/m_k + u²/m_l; a few projected Gauss-Seidel
sweeps over the pairs resolve contacts that share nodes. The impulses enter the step as forces
λn/h (weighted) on the nodes: linear momentum is conserved exactly, and so is angular momentum
(the two impulses act along the line through the closest points). Their work with the step-
averaged velocity, Σ f·(v + v⁺)/2 h (their exact share of the kinetic energy change in symplectic
Euler), is booked as dissipated (``audit[A_DISS_SELF]``): an inelastic catch dissipates, the
removal of an overlap may give energy back. There is no friction between tether elements. Robots
are not part of it: a contact point inside a robot's sphere (within its radius of the robot's
node) is inside the robot's shell and ignored, and robot spheres touch neither elements nor each
other.

Broad phase: a Verlet list of element pairs whose bounding boxes, inflated by r + margin/2, overlap
(sort and sweep along the axis of largest spread, the element order kept between builds so that
the insertion sort is near linear). Pair distances do not change under a common translation, so
the list is rebuilt only when a node has moved more than ``REBUILD_FRACTION`` × margin relative to
a reference node since the last build, or a reel has stowed or let out a node. Pairs off the list
are then at least 2r + margin − 2 × REBUILD_FRACTION × margin apart, which leaves half a margin
for the motion within one step. The list's capacity is every pair for up to 128 elements and 64
pairs per element beyond; a build that would exceed it is counted (``SC_OVERFLOW``) and the
simulator raises after the call: no contact is dropped silently.

All arrays are preallocated (:func:`scratch_arrays`); nothing allocates in the step. Numba
compiles :func:`self_contact_step` into ``kernels.advance``, whose on-disk cache is keyed on the
text of kernels.py only: after editing this module, delete ``tetheropt/sim/__pycache__/kernels.*``.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from .model import P_DT, P_N, P_REELS_ON, P_SELF_MARGIN, P_TETHER_R

FASTMATH = {"contract", "arcp", "nsz"}  # as kernels.FASTMATH (IEEE inf/NaN kept)

# sc_info: state of the broad phase and counters (float64 entries)
(SC_BUILT, SC_REF, SC_STOWED, SC_PAIRS, SC_REBUILDS, SC_OVERFLOW, SC_MAX_OVERLAP, SC_IMPULSES, SC_ROWS,
 SC_STAMP, SC_SWEEPS, SC_SIZE) = range(12)
# sc_rows: one row per pair that may be in contact in this step
(R_I, R_J, R_K, R_L, R_S, R_U, R_NX, R_NY, R_NZ, R_W, R_BIAS, R_LAM, R_SIZE) = range(13)

REBUILD_FRACTION = 0.25  # rebuild once a node moved this fraction of the margin (relative to the reference node)
OVERLAP_RATE = 0.2  # β: fraction of an overlap removed per step
SWEEPS = 8  # projected Gauss-Seidel sweeps at most
SWEEP_TOL = 1e-3  # ... they stop once no row's closing speed changes by more than this × r/h (a gap error of 1e-3 r)


def capacity(edge_count: int) -> int:
    """Number of element pairs the candidate list holds."""
    E = int(edge_count)
    full = E * (E - 1) // 2
    return max(1, full if E <= 128 else min(full, 64 * E))


def scratch_arrays(node_count: int, edge_count: int) -> dict:
    """The preallocated work arrays of :func:`self_contact_step` (entries of ``SimState.scratch``)."""
    cap = capacity(edge_count)
    return {"sc_pairs": np.zeros((cap, 2), np.int64), "sc_rows": np.zeros((cap, R_SIZE)),
            "sc_node": np.zeros((node_count, 7)), "sc_elem": np.zeros((max(edge_count, 1), 6)),
            "sc_order": np.arange(max(edge_count, 1), dtype=np.int64), "sc_info": np.zeros(SC_SIZE)}


@njit(cache=True, inline='always')
def segment_closest(ax, ay, az, bx, by, bz, cx, cy, cz, dx, dy, dz):
    """Closest points a(s) = a + s (b − a), c(u) = c + u (d − c) of two segments, s, u ∈ [0, 1]
    (Ericson, Real-Time Collision Detection, §5.1.9). Returns (s, u, a(s) − c(u))."""
    d1x, d1y, d1z = bx - ax, by - ay, bz - az
    d2x, d2y, d2z = dx - cx, dy - cy, dz - cz
    rx, ry, rz = ax - cx, ay - cy, az - cz
    A = d1x * d1x + d1y * d1y + d1z * d1z
    Ee = d2x * d2x + d2y * d2y + d2z * d2z
    F = d2x * rx + d2y * ry + d2z * rz
    eps = 1e-30
    if A <= eps and Ee <= eps:
        s = 0.0
        u = 0.0
    elif A <= eps:
        s = 0.0
        u = min(max(F / Ee, 0.0), 1.0)
    else:
        C = d1x * rx + d1y * ry + d1z * rz
        if Ee <= eps:
            u = 0.0
            s = min(max(-C / A, 0.0), 1.0)
        else:
            B = d1x * d2x + d1y * d2y + d1z * d2z
            den = A * Ee - B * B
            s = min(max((B * F - C * Ee) / den, 0.0), 1.0) if den > 1e-12 * A * Ee else 0.0
            u = (B * s + F) / Ee
            if u < 0.0:
                u = 0.0
                s = min(max(-C / A, 0.0), 1.0)
            elif u > 1.0:
                u = 1.0
                s = min(max((B - C) / A, 0.0), 1.0)
    gx = ax + s * d1x - (cx + u * d2x)
    gy = ay + s * d1y - (cy + u * d2y)
    gz = az + s * d1z - (cz + u * d2z)
    return s, u, gx, gy, gz


@njit(cache=True, _nrt=False)
def build_pairs(pos, edges, rest, bar, node_host, inflate, sc_pairs, sc_node, sc_elem, sc_order, sc_info):
    """The Verlet list: element pairs sharing no node whose boxes, each inflated by ``inflate``,
    overlap (sort and sweep). Remembers the positions, the reference node and the stowed count."""
    N = pos.shape[0]
    E = edges.shape[0]
    # the sweep axis: the largest spread of the free nodes
    lo0 = lo1 = lo2 = np.inf
    hi0 = hi1 = hi2 = -np.inf
    stowed = 0
    for i in range(N):
        for a in range(3):
            sc_node[i, a] = pos[i, a]
        if node_host[i] >= 0:
            stowed += 1
            continue
        lo0, hi0 = min(lo0, pos[i, 0]), max(hi0, pos[i, 0])
        lo1, hi1 = min(lo1, pos[i, 1]), max(hi1, pos[i, 1])
        lo2, hi2 = min(lo2, pos[i, 2]), max(hi2, pos[i, 2])
    ax = 0
    if hi1 - lo1 > hi0 - lo0:
        ax = 1
    if hi2 - lo2 > max(hi0 - lo0, hi1 - lo1):
        ax = 2
    # the reference node: the free node nearest the middle of the box
    mx, my, mz = 0.5 * (lo0 + hi0), 0.5 * (lo1 + hi1), 0.5 * (lo2 + hi2)
    ref = 0
    best = np.inf
    for i in range(N):
        if node_host[i] < 0:
            d2 = (pos[i, 0] - mx) ** 2 + (pos[i, 1] - my) ** 2 + (pos[i, 2] - mz) ** 2
            if d2 < best:
                best = d2
                ref = i
    # element boxes; a stowed element (inf rest length, or an end on a reel) or a payload bar sorts last
    for e in range(E):
        i, j = edges[e, 0], edges[e, 1]
        if not math.isfinite(rest[e]) or bar[e] != 0 or node_host[i] >= 0 or node_host[j] >= 0:
            for a in range(3):
                sc_elem[e, a] = np.inf
                sc_elem[e, 3 + a] = np.inf
            continue
        for a in range(3):
            sc_elem[e, a] = min(pos[i, a], pos[j, a]) - inflate
            sc_elem[e, 3 + a] = max(pos[i, a], pos[j, a]) + inflate
    for q in range(1, E):  # insertion sort by the box's low end on the axis (nearly sorted from the last build)
        e = sc_order[q]
        key = sc_elem[e, ax]
        p = q - 1
        while p >= 0 and sc_elem[sc_order[p], ax] > key:
            sc_order[p + 1] = sc_order[p]
            p -= 1
        sc_order[p + 1] = e
    cap = sc_pairs.shape[0]
    n = 0
    over = False
    for q in range(E):
        ea = sc_order[q]
        if not math.isfinite(sc_elem[ea, ax]):
            break
        top = sc_elem[ea, 3 + ax]
        ia, ja = edges[ea, 0], edges[ea, 1]
        for q2 in range(q + 1, E):
            eb = sc_order[q2]
            if sc_elem[eb, ax] > top:  # sorted: no later box reaches back
                break
            if (sc_elem[eb, 0] > sc_elem[ea, 3] or sc_elem[ea, 0] > sc_elem[eb, 3] or sc_elem[eb, 1] > sc_elem[ea, 4]
                    or sc_elem[ea, 1] > sc_elem[eb, 4] or sc_elem[eb, 2] > sc_elem[ea, 5]
                    or sc_elem[ea, 2] > sc_elem[eb, 5]):
                continue
            ib, jb = edges[eb, 0], edges[eb, 1]
            if ia == ib or ia == jb or ja == ib or ja == jb:  # adjacent elements never collide
                continue
            if n >= cap:
                over = True
                break
            sc_pairs[n, 0] = ea
            sc_pairs[n, 1] = eb
            n += 1
        if over:
            break
    sc_info[SC_BUILT] = 1.0
    sc_info[SC_REF] = ref
    sc_info[SC_STOWED] = stowed
    sc_info[SC_PAIRS] = n
    sc_info[SC_REBUILDS] += 1.0
    return over


@njit(cache=True, inline='always')
def _predict(i, h, nn, n_mean, pos, vel, frc, inv_mass, sc_node, stamp):
    """v* of node i into sc_node[i, 3:6], once a step (sc_node[i, 6] = the step's stamp): the
    step's velocity update by every other force and the HCW terms."""
    if sc_node[i, 6] == stamp:
        return
    sc_node[i, 6] = stamp
    im = inv_mass[i]
    sc_node[i, 3] = vel[i, 0] + h * (frc[i, 0] * im + 3.0 * nn * pos[i, 0] + 2.0 * n_mean * vel[i, 1])
    sc_node[i, 4] = vel[i, 1] + h * (frc[i, 1] * im - 2.0 * n_mean * vel[i, 0])
    sc_node[i, 5] = vel[i, 2] + h * (frc[i, 2] * im - nn * pos[i, 2])


@njit(cache=True, inline='always')
def _moved(pos, sc_node, i, cx, cy, cz, lim2):
    """Has node i moved more than √lim2 since the list was built, relative to the reference node's
    displacement (cx, cy, cz)?"""
    dx = pos[i, 0] - sc_node[i, 0] - cx
    dy = pos[i, 1] - sc_node[i, 1] - cy
    dz = pos[i, 2] - sc_node[i, 2] - cz
    return dx * dx + dy * dy + dz * dz > lim2


@njit(cache=True, inline='always')
def _normal_speed(sc_rows, c, sc_node):
    """n·(v_a(s) − v_b(u)) of row c at the current trial velocities."""
    i, j, k, l = int(sc_rows[c, R_I]), int(sc_rows[c, R_J]), int(sc_rows[c, R_K]), int(sc_rows[c, R_L])
    s, u = sc_rows[c, R_S], sc_rows[c, R_U]
    vn = 0.0
    for a in range(3):
        va = (1.0 - s) * sc_node[i, 3 + a] + s * sc_node[j, 3 + a]
        vb = (1.0 - u) * sc_node[k, 3 + a] + u * sc_node[l, 3 + a]
        vn += sc_rows[c, R_NX + a] * (va - vb)
    return vn


@njit(cache=True, fastmath=FASTMATH, error_model="numpy", _nrt=False)
def self_contact_step(prm, pos, vel, frc, inv_mass, node_radius, node_host, edges, rest, bar, sc_pairs, sc_rows, sc_node,
                      sc_elem, sc_order, sc_info):
    """One step's self-contact impulses, added to ``frc`` as forces; returns the energy they
    dissipate (J, their work with the step-averaged velocity, negated). Call it once every other
    force of the step is in ``frc``."""
    h = prm[P_DT]
    n_mean = prm[P_N]
    nn = n_mean * n_mean
    r = prm[P_TETHER_R]
    margin = prm[P_SELF_MARGIN]
    N = pos.shape[0]
    # --- broad phase: is the Verlet list still valid? -------------------------------------------
    rebuild = sc_info[SC_BUILT] == 0.0
    if not rebuild:
        ref = int(sc_info[SC_REF])
        cx, cy, cz = pos[ref, 0] - sc_node[ref, 0], pos[ref, 1] - sc_node[ref, 1], pos[ref, 2] - sc_node[ref, 2]
        # counts without a loop-carried maximum (the check runs every step): a stowed node rides at
        # its robot, whose own displacement is counted, and is skipped; a reel's change of the
        # stowed set is the count's. Without reels (no node stowed) branch-free over every node
        lim2 = (REBUILD_FRACTION * margin) ** 2
        moved = 0
        stowed = 0
        if prm[P_REELS_ON] > 0.0:
            for i in range(N):
                if node_host[i] >= 0:
                    stowed += 1
                    continue
                moved += _moved(pos, sc_node, i, cx, cy, cz, lim2)
            stowed -= int(sc_info[SC_STOWED])
        else:
            for i in range(N):
                moved += _moved(pos, sc_node, i, cx, cy, cz, lim2)
        rebuild = moved > 0 or stowed != 0
    if rebuild:
        if build_pairs(pos, edges, rest, bar, node_host, r + 0.5 * margin, sc_pairs, sc_node, sc_elem, sc_order, sc_info):
            sc_info[SC_OVERFLOW] += 1.0
    # --- narrow phase: closest points and the rows that may touch in this step -------------------
    n_pairs = int(sc_info[SC_PAIRS])
    near = 0.5 * margin  # a pair this close gets its nodes' velocities predicted
    stamp = sc_info[SC_STAMP] + 1.0
    sc_info[SC_STAMP] = stamp
    nr = 0
    inv_h = 1.0 / h
    reach = 2.0 * r + near
    for p in range(n_pairs):
        ea, eb = sc_pairs[p, 0], sc_pairs[p, 1]
        if not (rest[ea] < math.inf and rest[eb] < math.inf):  # broken (or stowed) since the list was built
            continue
        i, j = edges[ea, 0], edges[ea, 1]
        k, l = edges[eb, 0], edges[eb, 1]
        # separating axes x, y, z of the two segments' boxes first (cheaper than the closest points)
        far = False
        for a in range(3):
            if (min(pos[i, a], pos[j, a]) - max(pos[k, a], pos[l, a]) > reach
                    or min(pos[k, a], pos[l, a]) - max(pos[i, a], pos[j, a]) > reach):
                far = True
                break
        if far:
            continue
        s, u, gx, gy, gz = segment_closest(pos[i, 0], pos[i, 1], pos[i, 2], pos[j, 0], pos[j, 1], pos[j, 2],
                                           pos[k, 0], pos[k, 1], pos[k, 2], pos[l, 0], pos[l, 1], pos[l, 2])
        d2 = gx * gx + gy * gy + gz * gz
        if d2 > reach * reach:
            continue
        # a point inside a robot's sphere is inside its shell: the tether's capsule ends there
        if node_radius[i] > r or node_radius[j] > r or node_radius[k] > r or node_radius[l] > r:
            la = math.sqrt((pos[j, 0] - pos[i, 0]) ** 2 + (pos[j, 1] - pos[i, 1]) ** 2 + (pos[j, 2] - pos[i, 2]) ** 2)
            lb = math.sqrt((pos[l, 0] - pos[k, 0]) ** 2 + (pos[l, 1] - pos[k, 1]) ** 2 + (pos[l, 2] - pos[k, 2]) ** 2)
            if (s * la < node_radius[i] - r or (1.0 - s) * la < node_radius[j] - r or u * lb < node_radius[k] - r
                    or (1.0 - u) * lb < node_radius[l] - r):
                continue
        _predict(i, h, nn, n_mean, pos, vel, frc, inv_mass, sc_node, stamp)
        _predict(j, h, nn, n_mean, pos, vel, frc, inv_mass, sc_node, stamp)
        _predict(k, h, nn, n_mean, pos, vel, frc, inv_mass, sc_node, stamp)
        _predict(l, h, nn, n_mean, pos, vel, frc, inv_mass, sc_node, stamp)
        d = math.sqrt(d2)
        if d > 1e-12:
            nx, ny, nz = gx / d, gy / d, gz / d
        else:  # the axes meet: the normal of both directions, against the approach
            e1x, e1y, e1z = pos[j, 0] - pos[i, 0], pos[j, 1] - pos[i, 1], pos[j, 2] - pos[i, 2]
            e2x, e2y, e2z = pos[l, 0] - pos[k, 0], pos[l, 1] - pos[k, 1], pos[l, 2] - pos[k, 2]
            nx, ny, nz = e1y * e2z - e1z * e2y, e1z * e2x - e1x * e2z, e1x * e2y - e1y * e2x
            m = math.sqrt(nx * nx + ny * ny + nz * nz)
            if m <= 0.0:
                continue
            vrx = (1.0 - s) * sc_node[i, 3] + s * sc_node[j, 3] - (1.0 - u) * sc_node[k, 3] - u * sc_node[l, 3]
            vry = (1.0 - s) * sc_node[i, 4] + s * sc_node[j, 4] - (1.0 - u) * sc_node[k, 4] - u * sc_node[l, 4]
            vrz = (1.0 - s) * sc_node[i, 5] + s * sc_node[j, 5] - (1.0 - u) * sc_node[k, 5] - u * sc_node[l, 5]
            sg = -1.0 if nx * vrx + ny * vry + nz * vrz > 0.0 else 1.0
            nx, ny, nz = sg * nx / m, sg * ny / m, sg * nz / m
        g = d - 2.0 * r
        if g < 0.0 and -g > sc_info[SC_MAX_OVERLAP]:
            sc_info[SC_MAX_OVERLAP] = -g
        w = ((1.0 - s) ** 2 * inv_mass[i] + s * s * inv_mass[j] + (1.0 - u) ** 2 * inv_mass[k]
             + u * u * inv_mass[l])
        if w <= 0.0:
            continue
        c = nr
        sc_rows[c, R_I], sc_rows[c, R_J], sc_rows[c, R_K], sc_rows[c, R_L] = i, j, k, l
        sc_rows[c, R_S], sc_rows[c, R_U] = s, u
        sc_rows[c, R_NX], sc_rows[c, R_NY], sc_rows[c, R_NZ] = nx, ny, nz
        sc_rows[c, R_W] = 1.0 / w
        sc_rows[c, R_BIAS] = -g * inv_h if g >= 0.0 else -OVERLAP_RATE * g * inv_h
        sc_rows[c, R_LAM] = 0.0
        # a row whose gap stays open by more than the tether's radius after the step is left out
        if _normal_speed(sc_rows, c, sc_node) * h + g > r:
            continue
        nr += 1
    if nr == 0:
        return 0.0
    sc_info[SC_ROWS] += nr
    # --- projected Gauss-Seidel on n·(v_a − v_b) ≥ bias, λ ≥ 0 ------------------------------------
    tol = SWEEP_TOL * r * inv_h
    for sweep in range(SWEEPS):
        sc_info[SC_SWEEPS] += 1.0
        change = 0.0
        for c in range(nr):
            vn = _normal_speed(sc_rows, c, sc_node)
            lam = sc_rows[c, R_LAM]
            new = max(lam + (sc_rows[c, R_BIAS] - vn) * sc_rows[c, R_W], 0.0)
            dl = new - lam
            if dl == 0.0:
                continue
            sc_rows[c, R_LAM] = new
            change = max(change, abs(dl) / sc_rows[c, R_W])  # the row's change of closing speed
            i, j, k, l = int(sc_rows[c, R_I]), int(sc_rows[c, R_J]), int(sc_rows[c, R_K]), int(sc_rows[c, R_L])
            s, u = sc_rows[c, R_S], sc_rows[c, R_U]
            for a in range(3):
                jn = dl * sc_rows[c, R_NX + a]
                sc_node[i, 3 + a] += (1.0 - s) * inv_mass[i] * jn
                sc_node[j, 3 + a] += s * inv_mass[j] * jn
                sc_node[k, 3 + a] -= (1.0 - u) * inv_mass[k] * jn
                sc_node[l, 3 + a] -= u * inv_mass[l] * jn
        if change <= tol:
            break
    # --- the impulses as forces of the step, and their work with v̄ = (v + v⁺)/2 ------------------
    diss = 0.0
    for c in range(nr):
        lam = sc_rows[c, R_LAM]
        if lam <= 0.0:
            continue
        sc_info[SC_IMPULSES] += 1.0
        s, u = sc_rows[c, R_S], sc_rows[c, R_U]
        for q in range(4):
            node = int(sc_rows[c, R_I + q])
            wq = (1.0 - s) if q == 0 else (s if q == 1 else (-(1.0 - u) if q == 2 else -u))
            for a in range(3):
                jq = wq * lam * sc_rows[c, R_NX + a]
                frc[node, a] += jq * inv_h
                diss -= 0.5 * jq * (vel[node, a] + sc_node[node, 3 + a])
    return diss
