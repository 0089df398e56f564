"""Free flight: the tether far from the target, integrated at steps its axial stiffness does not bound.

While no node, robot or segment can reach the target within the next macro-step (the output or
control interval), :class:`FreeFlight` advances every node by TR-BDF2 (γ = 2 − √2: a trapezoid
over γh, then BDF2 over the rest) at steps of ``sim.free_flight_step_s``. It is L-stable (the
axial modes, periods of microseconds, are damped to the slow motion within a step instead of
resolved) and second order, with 34× less phase error and 1000× less damping than the L-stable
Rosenbrock ROS2 on the net's slow modes (docs/free_flight.md). Both stages solve y = b + c f(y)
with one c = γh/2; with x = b_x + c v each Newton iteration solves
S δv = M (b_v + c a(x, v) − v), S = M + c Lap(d êêᵀ) + c² Lap(k êêᵀ + (T/L)(I − êêᵀ)) over the
taut elements. The tether graph is a tree ('x', 'star', 'line'), so S is factored by block
elimination from the leaves (3 × 3 blocks, O(N)) and kept for both stages and many steps, refreshed
only when an iteration contracts slowly. The forces are the explicit step's own
(:func:`kernels.kelvin_voigt_tension`, :func:`kernels.drag_forces`, thrust, HCW), all in f; the
target (no load in free flight) follows HCW and Euler's equations by Heun's method.

Energy: the method loses the energy of the modes it damps. Per macro-step it books, with the
physical terms evaluated as the explicit step does (thrust and held drag: F·Δx; HCW: −ΔU of its
conservative part, the Coriolis terms do no work; tether damping: the trapezoid of its power over
the stages), the rest of the balance as ``dissipated_free_flight``, so that the audit closes
across the switches.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from . import kernels as K
from .trajectory import ENERGY_TERMS
from .model import P_N, P_RHO, P_T_DRAG, P_T_MASS, P_VAIR_X, P_VAIR_Y, P_VAIR_Z, P_T_RADIUS, P_TARGET_ON, P_RMAX, P_EDGE_R, P_REELS_ON

GAMMA = 2.0 - math.sqrt(2.0)  # TR-BDF2's split: both stages then share one coefficient c = γh/2
NEWTON_TOL = 1e-7  # m/s, a stage's Newton iterations stop when no velocity changes by more
NEWTON_MAX = 12
NEWTON_CONTRACTION = 0.1  # an iteration that shrinks the update less than this refreshes S
NEWTON_CYCLE = 3  # iterations in a row that flip an element and do not contract: no root (see _implicit_stage)
# the cost switch: the measured cost (ns; the ratios are what matter), per node, of a TR-BDF2 step
# (its explicit evaluation, the stages' set-up and the audit), a Newton iteration and a
# factorization of S (a regression of a tracked approach's macro-steps, 21 nodes, on their counts),
# and of a substep of the explicit step: fixed plus per node (the 21-node flight and the 121-node
# one of benchmarks/sim_step.py)
COST_STEP = 50.0
COST_NEWTON = 44.0
COST_FACTOR = 75.0
COST_EXPLICIT_SUBSTEP = 370.0
COST_EXPLICIT = 8.4
COST_EWMA = 0.25  # the weight of the newest macro-step in the running cost ratio
HOLD_S = 0.05  # the explicit step flies this long after the free flight stopped paying, doubled per
HOLD_DOUBLINGS = 6  # ... consecutive hold, at most this often (3.2 s)
TRIAL_MACRO_STEPS = 40  # macro-steps of free flight that pay, in a row, reset the doubling
DECLINES_IN_A_ROW = 2  # ... and this many declined macro-steps in a row hold at once
SPEED_MARGIN = 2.0  # the hand-over bound: gap > SPEED_MARGIN × (largest closing speed) × the macro-step
GAP_MARGIN_M = 0.05  # ... + this


@njit(cache=True, inline='always')
def _inv3_sym(a, out):
    """Inverse of the symmetric 3 × 3 block ``a`` into ``out``."""
    c00 = a[1, 1] * a[2, 2] - a[1, 2] * a[2, 1]
    c01 = a[1, 2] * a[2, 0] - a[1, 0] * a[2, 2]
    c02 = a[1, 0] * a[2, 1] - a[1, 1] * a[2, 0]
    det = a[0, 0] * c00 + a[0, 1] * c01 + a[0, 2] * c02
    inv = 1.0 / det
    out[0, 0] = c00 * inv
    out[0, 1] = (a[0, 2] * a[2, 1] - a[0, 1] * a[2, 2]) * inv
    out[0, 2] = (a[0, 1] * a[1, 2] - a[0, 2] * a[1, 1]) * inv
    out[1, 0] = c01 * inv
    out[1, 1] = (a[0, 0] * a[2, 2] - a[0, 2] * a[2, 0]) * inv
    out[1, 2] = (a[0, 2] * a[1, 0] - a[0, 0] * a[1, 2]) * inv
    out[2, 0] = c02 * inv
    out[2, 1] = (a[0, 1] * a[2, 0] - a[0, 0] * a[2, 1]) * inv
    out[2, 2] = (a[0, 0] * a[1, 1] - a[0, 1] * a[1, 0]) * inv


@njit(cache=True, fastmath=K.FASTMATH, error_model="numpy", _nrt=False)
def tether_forces(pos, vel, edges, stiff, damping, rest, inv_mass, thrust, robot_nodes, fdrag, n_mean, acc, blk,
                  want_jacobian, taut):
    """Accelerations (N, 3) into ``acc``: tether (eq. 1, the explicit step's law), thrust, the held
    drag and HCW. With ``want_jacobian`` the element blocks K_e (tangent stiffness, ``blk[e, 0]``)
    and d êêᵀ (``blk[e, 1]``), and ``taut[e]`` = 1 where element e pulls (0 slack). Returns (the
    tether's damping power, the largest tension, the elements whose taut state differs from
    ``taut``'s on entry)."""
    N = pos.shape[0]
    for i in range(N):
        acc[i, 0] = fdrag[i, 0]
        acc[i, 1] = fdrag[i, 1]
        acc[i, 2] = fdrag[i, 2]
    p_damp = 0.0
    t_max = 0.0
    flips = 0
    for e in range(edges.shape[0]):
        i, j = edges[e, 0], edges[e, 1]
        rx, ry, rz = pos[j, 0] - pos[i, 0], pos[j, 1] - pos[i, 1], pos[j, 2] - pos[i, 2]
        L = math.sqrt(rx * rx + ry * ry + rz * rz)
        T = 0.0
        l0 = rest[e]
        inv_l = 1.0 / L if L > 0.0 else 0.0
        ex, ey, ez = rx * inv_l, ry * inv_l, rz * inv_l
        rate = (vel[j, 0] - vel[i, 0]) * ex + (vel[j, 1] - vel[i, 1]) * ey + (vel[j, 2] - vel[i, 2]) * ez
        if L > l0:
            k = stiff[e]
            T = K.kelvin_voigt_tension(k, damping[e], L, l0, rate)
            p_damp += (T - k * (L - l0)) * rate
            acc[i, 0] += T * ex
            acc[i, 1] += T * ey
            acc[i, 2] += T * ez
            acc[j, 0] -= T * ex
            acc[j, 1] -= T * ey
            acc[j, 2] -= T * ez
            if T > t_max:
                t_max = T
        now = 1 if T > 0.0 else 0
        if now != taut[e]:
            flips += 1
            if want_jacobian:
                taut[e] = now
        if want_jacobian:
            kk, g, dd = 0.0, 0.0, 0.0  # the tangent at this iterate: a slack element has none
            if T > 0.0:
                kk, g, dd = stiff[e], T / L, damping[e]
            u = (ex, ey, ez)
            for a in range(3):
                for b in range(3):
                    uu = u[a] * u[b]
                    blk[e, 0, a, b] = kk * uu + g * ((1.0 if a == b else 0.0) - uu)
                    blk[e, 1, a, b] = dd * uu
    for r in range(robot_nodes.shape[0]):
        n = robot_nodes[r]
        acc[n, 0] += thrust[r, 0]
        acc[n, 1] += thrust[r, 1]
        acc[n, 2] += thrust[r, 2]
    nn = n_mean * n_mean
    for i in range(N):
        im = inv_mass[i]
        ax = acc[i, 0] * im + 3.0 * nn * pos[i, 0] + 2.0 * n_mean * vel[i, 1]
        ay = acc[i, 1] * im - 2.0 * n_mean * vel[i, 0]
        az = acc[i, 2] * im - nn * pos[i, 2]
        acc[i, 0], acc[i, 1], acc[i, 2] = ax, ay, az
    return p_damp, t_max, flips


@njit(cache=True, fastmath=K.FASTMATH, error_model="numpy", _nrt=False)
def _factor(c, node_mass, edges, blk, order, parent, pedge, diag, dinv, off, tmp):
    """S = M + c Lap(D_e) + c² Lap(K_e) by block elimination along ``order`` (every node after its
    children): ``dinv`` the inverted pivots, ``off[e]`` = dinv_i C_e (C_e the off-diagonal block of
    element e, i its child node: :func:`_solve` then takes three 3 × 3 products a node)."""
    c1, c2 = c, c * c
    N = node_mass.shape[0]
    for i in range(N):
        for a in range(3):
            for b in range(3):
                diag[i, a, b] = node_mass[i] if a == b else 0.0
    for e in range(edges.shape[0]):
        i, j = edges[e, 0], edges[e, 1]
        for a in range(3):
            for b in range(3):
                w = c1 * blk[e, 1, a, b] + c2 * blk[e, 0, a, b]
                diag[i, a, b] += w
                diag[j, a, b] += w
                off[e, a, b] = -w
    for q in range(N):
        i = order[q]
        _inv3_sym(diag[i], dinv[i])
        p = parent[i]
        if p < 0:
            continue
        e = pedge[i]
        # diag[p] -= C dinv[i] C (C = off[e], symmetric); off[e] then keeps W = dinv[i] C for the solve
        for a in range(3):
            for b in range(3):
                acc = 0.0
                for c in range(3):
                    acc += dinv[i, a, c] * off[e, c, b]
                tmp[a, b] = acc
        for a in range(3):
            for b in range(3):
                acc = 0.0
                for c in range(3):
                    acc += off[e, a, c] * tmp[c, b]
                diag[p, a, b] -= acc
        for a in range(3):
            for b in range(3):
                off[e, a, b] = tmp[a, b]


@njit(cache=True, fastmath=K.FASTMATH, error_model="numpy", _nrt=False)
def _solve(b, order, parent, pedge, dinv, off, x):
    """x = S⁻¹ b with the factors of :func:`_factor` (``b`` is overwritten; W_e = ``off[e]`` = dinv_i C_e)."""
    N = b.shape[0]
    for q in range(N):  # forward: b_p −= C dinv_i b_i = W_eᵀ b_i (C, dinv_i symmetric)
        i = order[q]
        p = parent[i]
        if p < 0:
            continue
        e = pedge[i]
        b0, b1, b2 = b[i, 0], b[i, 1], b[i, 2]
        for a in range(3):
            b[p, a] -= off[e, 0, a] * b0 + off[e, 1, a] * b1 + off[e, 2, a] * b2
    for q in range(N - 1, -1, -1):  # backward: x_i = dinv_i (b_i − C x_p) = dinv_i b_i − W_e x_p
        i = order[q]
        p = parent[i]
        b0, b1, b2 = b[i, 0], b[i, 1], b[i, 2]
        if p >= 0:
            e = pedge[i]
            x0, x1, x2 = x[p, 0], x[p, 1], x[p, 2]
            for a in range(3):
                x[i, a] = (dinv[i, a, 0] * b0 + dinv[i, a, 1] * b1 + dinv[i, a, 2] * b2
                           - (off[e, a, 0] * x0 + off[e, a, 1] * x1 + off[e, a, 2] * x2))
        else:
            for a in range(3):
                x[i, a] = dinv[i, a, 0] * b0 + dinv[i, a, 1] * b1 + dinv[i, a, 2] * b2


@njit(cache=True, _nrt=False)
def _target_rate(tpos, tvel, tquat, tomega, inertia, inv_inertia, n_mean, acc, R, out):
    """d/dt of the free target (13,): HCW translation plus the held acceleration ``acc`` (3,) (its
    drag), Euler's equations, q̇ = ½ q ⊗ (0, ω_rel)."""
    out[0], out[1], out[2] = tvel[0], tvel[1], tvel[2]
    out[3] = 3.0 * n_mean * n_mean * tpos[0] + 2.0 * n_mean * tvel[1] + acc[0]
    out[4] = -2.0 * n_mean * tvel[0] + acc[1]
    out[5] = -n_mean * n_mean * tpos[2] + acc[2]
    K.quat_to_matrix(tquat, R)
    L0 = inertia[0, 0] * tomega[0] + inertia[0, 1] * tomega[1] + inertia[0, 2] * tomega[2]
    L1 = inertia[1, 0] * tomega[0] + inertia[1, 1] * tomega[1] + inertia[1, 2] * tomega[2]
    L2 = inertia[2, 0] * tomega[0] + inertia[2, 1] * tomega[1] + inertia[2, 2] * tomega[2]
    g0 = -(tomega[1] * L2 - tomega[2] * L1)
    g1 = -(tomega[2] * L0 - tomega[0] * L2)
    g2 = -(tomega[0] * L1 - tomega[1] * L0)
    for a in range(3):
        out[6 + a] = inv_inertia[a, 0] * g0 + inv_inertia[a, 1] * g1 + inv_inertia[a, 2] * g2
    u0 = tomega[0] - n_mean * R[2, 0]
    u1 = tomega[1] - n_mean * R[2, 1]
    u2 = tomega[2] - n_mean * R[2, 2]
    qw, qx, qy, qz = tquat[0], tquat[1], tquat[2], tquat[3]
    out[9] = 0.5 * (-qx * u0 - qy * u1 - qz * u2)
    out[10] = 0.5 * (qw * u0 + qy * u2 - qz * u1)
    out[11] = 0.5 * (qw * u1 - qx * u2 + qz * u0)
    out[12] = 0.5 * (qw * u2 + qx * u1 - qy * u0)


@njit(cache=True, _nrt=False)
def _target_heun(h, tpos, tvel, tquat, tomega, inertia, inv_inertia, n_mean, R, tw):
    """One Heun step of the free target (``tw`` (5, 13) work rows; ``tw[4, :3]`` its drag
    acceleration, held over the step)."""
    y0, k1, k2, y1, acc = tw[0], tw[1], tw[2], tw[3], tw[4]
    for a in range(3):
        y0[a], y0[3 + a], y0[6 + a] = tpos[a], tvel[a], tomega[a]
    for a in range(4):
        y0[9 + a] = tquat[a]
    _target_rate(tpos, tvel, tquat, tomega, inertia, inv_inertia, n_mean, acc, R, k1)
    for a in range(13):
        y1[a] = y0[a] + h * k1[a]
    _target_rate(y1[0:3], y1[3:6], y1[9:13], y1[6:9], inertia, inv_inertia, n_mean, acc, R, k2)
    for a in range(3):
        tpos[a] = y0[a] + 0.5 * h * (k1[a] + k2[a])
        tvel[a] = y0[3 + a] + 0.5 * h * (k1[3 + a] + k2[3 + a])
        tomega[a] = y0[6 + a] + 0.5 * h * (k1[6 + a] + k2[6 + a])
    qn = 0.0
    for a in range(4):
        tquat[a] = y0[9 + a] + 0.5 * h * (k1[9 + a] + k2[9 + a])
        qn += tquat[a] * tquat[a]
    qn = math.sqrt(qn)
    for a in range(4):
        tquat[a] /= qn


@njit(cache=True, _nrt=False)
def _energy(pos, vel, node_mass, edges, EA, rest, n_mean, target_on, t_mass, tpos, tvel, tomega, inertia):
    """(mechanical energy as kernels.mechanical_energy counts it, contact-free: kinetic + elastic;
    the HCW potential U = −½ m n² (3x² − z²) of every body, the conservative part of the orbital
    terms, whose work is −ΔU: the Coriolis terms do none)."""
    e = 0.0
    u = 0.0
    nn = n_mean * n_mean
    for i in range(pos.shape[0]):
        e += 0.5 * node_mass[i] * (vel[i, 0] ** 2 + vel[i, 1] ** 2 + vel[i, 2] ** 2)
        u -= 0.5 * node_mass[i] * nn * (3.0 * pos[i, 0] ** 2 - pos[i, 2] ** 2)
    for k in range(edges.shape[0]):
        e += K._element_energy(EA[k], rest[k], pos, edges[k, 0], edges[k, 1])
    if target_on:
        e += 0.5 * t_mass * (tvel[0] ** 2 + tvel[1] ** 2 + tvel[2] ** 2)
        u -= 0.5 * t_mass * nn * (3.0 * tpos[0] ** 2 - tpos[2] ** 2)
        for a in range(3):
            for b in range(3):
                e += 0.5 * tomega[a] * inertia[a, b] * tomega[b]
    return e, u


@njit(cache=True, _nrt=False)
def clearance(pos, vel, tpos, tvel, edges, node_radius, prm):
    """(smallest gap of any node, robot or segment to the target's bounding sphere, largest closing
    speed): every point of a segment lies within half its length of an end node."""
    lmax = 0.0
    for e in range(edges.shape[0]):
        i, j = edges[e, 0], edges[e, 1]
        L = math.sqrt((pos[j, 0] - pos[i, 0]) ** 2 + (pos[j, 1] - pos[i, 1]) ** 2 + (pos[j, 2] - pos[i, 2]) ** 2)
        lmax = max(lmax, L)
    reach = prm[P_T_RADIUS] + prm[P_RMAX] + prm[P_EDGE_R] + 0.5 * lmax
    gap = np.inf
    vmax = 0.0
    for i in range(pos.shape[0]):
        d = math.sqrt((pos[i, 0] - tpos[0]) ** 2 + (pos[i, 1] - tpos[1]) ** 2 + (pos[i, 2] - tpos[2]) ** 2)
        gap = min(gap, d - reach)
        v = math.sqrt((vel[i, 0] - tvel[0]) ** 2 + (vel[i, 1] - tvel[1]) ** 2 + (vel[i, 2] - tvel[2]) ** 2)
        vmax = max(vmax, v)
    return gap, vmax


@njit(cache=True, fastmath=K.FASTMATH, error_model="numpy", _nrt=False)
def _implicit_stage(c, bx, bv, pos, vel, node_mass, inv_mass, edges, stiff, damping, rest, thrust, robot_nodes, fdrag,
                    n_mean, acc, blk, order, parent, pedge, diag, dinv, off, tmp, rhs, dv, factored, taut):
    """Solve y = b + c f(y) for y = (x, v): Newton on v with x = b_x + c v (``vel`` holds the first
    guess), the result in ``pos``, ``vel``. The residual is exact at every iterate; the matrix S is
    the last one factored (``factored[0]`` its c, ``taut`` its taut elements), refreshed at the
    current iterate when an element tightened or went slack since (the generalized Jacobian of the
    slack/taut switch: semi-smooth Newton) or when the iterations contract slowly: otherwise the
    factorization serves both stages and many steps. Converged when the update, or the error left
    estimated from the contraction θ (Hairer & Wanner IV.8: θ/(1 − θ) × the update; at the first
    iteration θ of the last solve, ``factored[2]``), is below the tolerance. An element that
    tightens while stretching takes the damping force d × rate at once (eq. 1 jumps at L = l₀), so
    the equations may have no root: iterates that keep flipping an element without contracting
    (``NEWTON_CYCLE`` in a row) stop the solve. Returns (the tether's damping power at the
    solution, its largest tension, the iterations; their negative when not converged)."""
    N = pos.shape[0]
    it = 0
    cycling = 0
    prev = np.inf
    refresh = factored[0] != c
    while True:
        for i in range(N):
            for a in range(3):
                pos[i, a] = bx[i, a] + c * vel[i, a]
        p, tm, flips = tether_forces(pos, vel, edges, stiff, damping, rest, inv_mass, thrust, robot_nodes, fdrag,
                                     n_mean, acc, blk, refresh, taut)
        if it == NEWTON_MAX or cycling == NEWTON_CYCLE:
            return p, tm, -max(it, 1)
        if flips > 0 and not refresh:
            refresh = True
            p, tm, flips = tether_forces(pos, vel, edges, stiff, damping, rest, inv_mass, thrust, robot_nodes, fdrag,
                                         n_mean, acc, blk, True, taut)
        for i in range(N):
            for a in range(3):
                rhs[i, a] = node_mass[i] * (bv[i, a] + c * acc[i, a] - vel[i, a])
        fresh = refresh
        if refresh:
            _factor(c, node_mass, edges, blk, order, parent, pedge, diag, dinv, off, tmp)
            factored[0] = c
            factored[1] += 1.0
            refresh = False
        _solve(rhs, order, parent, pedge, dinv, off, dv)
        big = 0.0
        for i in range(N):
            for a in range(3):
                vel[i, a] += dv[i, a]
                big = max(big, abs(dv[i, a]))
        it += 1
        if it > 1:
            theta = big / prev
            factored[2] = theta
        else:  # the last solve's contraction, if S is the same
            theta = 1.0 if fresh else factored[2]
        # the damping power and tension reported are those of the last evaluation
        if big < NEWTON_TOL or (theta < 0.5 and big * theta / (1.0 - theta) < NEWTON_TOL):
            for i in range(N):
                for a in range(3):
                    pos[i, a] = bx[i, a] + c * vel[i, a]
            return p, tm, it
        if it > 1 and big > NEWTON_CONTRACTION * prev:
            refresh = True
        cycling = cycling + 1 if flips > 0 and it > 1 and big > 0.5 * prev else 0
        prev = big


@njit(cache=True, fastmath=K.FASTMATH, error_model="numpy", _nrt=False)
def trbdf2_advance(n_sub, h, prm, pos, vel, node_mass, inv_mass, node_radius, drag_area, robot_nodes, thrust, edges,
                   EA, damping, rest, tension, tpos, tvel, tquat, tomega, inertia, inv_inertia, audit, ff_audit,
                   peaks, fdrag, order, parent, pedge, stiff, blk, diag, dinv, off, tmp, x0, v0, a1, xg, vg, bx, bv,
                   rhs, dv, R, tw, stats, backup, factored, taut):
    """``n_sub`` TR-BDF2 steps of ``h`` (module docstring), the audit booked over the call. Returns
    1; 0 when a stage's Newton iterations did not converge (the state is then restored from the
    call's start: the caller takes the explicit step); or −(node + 1) of the first node whose
    position became non-finite. ``stats`` [steps, Newton iterations (declined calls' too), declined
    calls] accumulate; ``factored[1]`` the factorizations."""
    n_mean = prm[P_N]
    target_on = prm[P_TARGET_ON] > 0.0
    t_mass = prm[P_T_MASS]
    N = pos.shape[0]
    g = GAMMA
    c = 0.5 * g * h  # = (1 − γ)/(2 − γ) h: both stages solve y = b + c f(y)
    w0 = 1.0 / (g * (2.0 - g))
    w1 = (1.0 - g) ** 2 / (g * (2.0 - g))
    for e in range(edges.shape[0]):
        stiff[e] = EA[e] / rest[e]
    e0, u0 = _energy(pos, vel, node_mass, edges, EA, rest, n_mean, target_on, t_mass, tpos, tvel, tomega, inertia)
    for i in range(N):
        for a in range(3):
            backup[i, a] = pos[i, a]
            backup[N + i, a] = vel[i, a]
            backup[2 * N + i, a] = fdrag[i, a]
    for a in range(3):
        backup[3 * N, a] = tpos[a]
        backup[3 * N + 1, a] = tvel[a]
        backup[3 * N + 2, a] = tomega[a]
    for a in range(3):
        backup[3 * N + 3, a] = tquat[a + 1]
    q0 = tquat[0]
    w_thrust = 0.0
    w_drag = 0.0
    d_tether = 0.0
    t_peak = 0.0
    for _ in range(n_sub):
        if prm[P_RHO] > 0.0:  # drag held over the step, as over the explicit step's drag windows
            K.drag_forces(prm, pos, vel, edges, robot_nodes, drag_area, fdrag)
        p0, tm, _ = tether_forces(pos, vel, edges, stiff, damping, rest, inv_mass, thrust, robot_nodes, fdrag,
                                  n_mean, a1, blk, False, taut)
        t_peak = max(t_peak, tm)
        for i in range(N):  # trapezoid over γh: y_g = y + c (f(y) + f(y_g))
            for a in range(3):
                x0[i, a] = pos[i, a]
                v0[i, a] = vel[i, a]
                bx[i, a] = pos[i, a] + c * vel[i, a]
                bv[i, a] = vel[i, a] + c * a1[i, a]
                vel[i, a] += g * h * a1[i, a]  # the first guess: explicit Euler over γh
        pg, tm, it1 = _implicit_stage(c, bx, bv, pos, vel, node_mass, inv_mass, edges, stiff, damping, rest, thrust,
                                      robot_nodes, fdrag, n_mean, a1, blk, order, parent, pedge, diag, dinv, off, tmp,
                                      rhs, dv, factored, taut)
        t_peak = max(t_peak, tm)
        it2 = 0
        p1 = 0.0
        if it1 > 0:
            for i in range(N):  # BDF2 over the rest: y₁ = w₀ y_g − w₁ y + c f(y₁)
                for a in range(3):
                    xg[i, a] = pos[i, a]
                    vg[i, a] = vel[i, a]
                    bx[i, a] = w0 * pos[i, a] - w1 * x0[i, a]
                    bv[i, a] = w0 * vel[i, a] - w1 * v0[i, a]
                    vel[i, a] = v0[i, a] + (vel[i, a] - v0[i, a]) / g  # the first guess: extrapolated to t + h
            p1, tm, it2 = _implicit_stage(c, bx, bv, pos, vel, node_mass, inv_mass, edges, stiff, damping, rest,
                                          thrust, robot_nodes, fdrag, n_mean, a1, blk, order, parent, pedge, diag,
                                          dinv, off, tmp, rhs, dv, factored, taut)
            t_peak = max(t_peak, tm)
        stats[1] += abs(it1) + abs(it2)
        if it1 < 0 or it2 < 0:  # not converged: decline the whole call
            for i in range(N):
                for a in range(3):
                    pos[i, a] = backup[i, a]
                    vel[i, a] = backup[N + i, a]
                    fdrag[i, a] = backup[2 * N + i, a]
            for a in range(3):
                tpos[a] = backup[3 * N, a]
                tvel[a] = backup[3 * N + 1, a]
                tomega[a] = backup[3 * N + 2, a]
                tquat[a + 1] = backup[3 * N + 3, a]
            tquat[0] = q0
            stats[2] += 1
            return 0.0
        stats[0] += 1
        for i in range(N):
            for a in range(3):
                w_drag += fdrag[i, a] * (pos[i, a] - x0[i, a])
        for r in range(robot_nodes.shape[0]):
            n = robot_nodes[r]
            for a in range(3):
                w_thrust += thrust[r, a] * (pos[n, a] - x0[n, a])
        d_tether += 0.5 * g * h * (p0 + pg) + 0.5 * (1.0 - g) * h * (pg + p1)
        if target_on:
            # the target's drag at its centre (kernels.body_drag), held over the step like the nodes'
            dfx = dfy = dfz = 0.0
            if prm[P_RHO] > 0.0 and prm[P_T_DRAG] > 0.0:
                dfx, dfy, dfz = K.body_drag(prm[P_RHO] * prm[P_T_DRAG], tvel[0] - prm[P_VAIR_X],
                                            tvel[1] - prm[P_VAIR_Y], tvel[2] - prm[P_VAIR_Z])
            tw[4, 0], tw[4, 1], tw[4, 2] = dfx / t_mass, dfy / t_mass, dfz / t_mass
            tp0, tp1, tp2 = tpos[0], tpos[1], tpos[2]
            _target_heun(h, tpos, tvel, tquat, tomega, inertia, inv_inertia, n_mean, R, tw)
            w_drag += dfx * (tpos[0] - tp0) + dfy * (tpos[1] - tp1) + dfz * (tpos[2] - tp2)
    e1, u1 = _energy(pos, vel, node_mass, edges, EA, rest, n_mean, target_on, t_mass, tpos, tvel, tomega, inertia)
    audit[K.A_WORK_THRUST] += w_thrust
    audit[K.A_WORK_DRAG] += w_drag
    audit[K.A_WORK_ORBIT] -= u1 - u0
    audit[K.A_DISS_TETHER] += d_tether
    # what the balance of the call leaves: the method's own dissipation (and its quadrature error)
    ff_audit[0] += (w_thrust + w_drag - (u1 - u0) - d_tether) - (e1 - e0)
    if t_peak > peaks[K.K_TENSION]:
        peaks[K.K_TENSION] = t_peak
    for i in range(N):
        if not (math.isfinite(pos[i, 0]) and math.isfinite(pos[i, 1]) and math.isfinite(pos[i, 2])):
            return -(i + 1.0)
    return 1.0


@njit(cache=True, fastmath=K.FASTMATH, error_model="numpy", _nrt=False)
def _record(k, t, prm, pos, vel, node_mass, node_inv_inertia, node_omega, robot_nodes, edges, EA, damping, rest,
            tension, tpos, tvel, tquat, tomega, inertia, peaks, audit, base_audit, ff_audit, base_ff, term_audit, R,
            out_t, out_pos, out_vel, out_tension, out_tpos, out_tvel, out_tquat, out_tomega, out_peaks, out_energy,
            out_work):
    """Output sample ``k`` of a free-flight state, as ``Simulator``'s recorder takes it: the tensions
    (refreshed in ``tension`` by the explicit step's law), the energy terms as
    :func:`kernels.mechanical_energy` counts them (no contact or grip in free flight) and the audit
    since the run's start (``term_audit``: the audit entry of each energy term; −1 a term of the
    state, −2 the free-flight term); the running peaks are reset."""
    out_t[k] = t
    tau = prm[K.P_KV_TAU]
    t_max = 0.0
    elastic = 0.0
    for e in range(edges.shape[0]):
        i, j = edges[e, 0], edges[e, 1]
        rx, ry, rz = pos[j, 0] - pos[i, 0], pos[j, 1] - pos[i, 1], pos[j, 2] - pos[i, 2]
        L = math.sqrt(rx * rx + ry * ry + rz * rz)
        T = 0.0
        l0 = rest[e]
        if L > l0:
            kk = EA[e] / l0
            rate = ((vel[j, 0] - vel[i, 0]) * rx + (vel[j, 1] - vel[i, 1]) * ry + (vel[j, 2] - vel[i, 2]) * rz) / L
            T = K.kelvin_voigt_tension(kk, K.element_damping(damping[e], tau, kk), L, l0, rate)
            elastic += 0.5 * kk * (L - l0) ** 2
        tension[e] = T
        out_tension[k, e] = T
        t_max = max(t_max, T)
    for i in range(pos.shape[0]):
        for a in range(3):
            out_pos[k, i, a] = pos[i, a]
            out_vel[k, i, a] = vel[i, a]
    ke, ke_t = K.kinetic_energy(prm, vel, node_mass, robot_nodes, node_inv_inertia, node_omega, tvel, tomega, inertia)
    K.quat_to_matrix(tquat, R)
    for a in range(3):
        out_tpos[k, a] = tpos[a]
        out_tvel[k, a] = tvel[a]
        out_tomega[k, a] = tomega[a] - prm[P_N] * R[2, a]
    for a in range(4):
        out_tquat[k, a] = tquat[a]
    out_peaks[k, 0] = max(peaks[K.K_TENSION], t_max)
    out_peaks[k, 1] = peaks[K.K_PENETRATION]
    out_peaks[k, 2] = peaks[K.K_CONTACT_FORCE]
    out_peaks[k, 3] = peaks[K.K_CONTACTS]
    out_peaks[k, 4] = peaks[K.K_ROBOT_CONTACT_FORCE]
    out_peaks[k, 5] = peaks[K.K_TETHER_CONTACT_FORCE]
    for q in range(peaks.shape[0]):
        peaks[q] = 0.0
    for q in range(term_audit.shape[0]):
        a = term_audit[q]
        out_energy[k, q] = audit[a] - base_audit[a] if a >= 0 else ff_audit[0] - base_ff if a == -2 else 0.0
    out_energy[k, 0], out_energy[k, 1], out_energy[k, 2] = ke, ke_t, elastic
    out_work[k] = (audit[K.A_WORK_THRUST] - base_audit[K.A_WORK_THRUST] + audit[K.A_WORK_DRAG]
                   - base_audit[K.A_WORK_DRAG] + audit[K.A_WORK_ORBIT] - base_audit[K.A_WORK_ORBIT]
                   + max(audit[K.A_WORK_REEL] - base_audit[K.A_WORK_REEL], 0.0))


@njit(cache=True, fastmath=K.FASTMATH, error_model="numpy", _nrt=False)
def trbdf2_samples(n_samples, steps, n_sub, t, k0, prm, pos, vel, node_mass, inv_mass, node_radius, drag_area,
                   robot_nodes, thrust, edges, EA, damping, rest, tension, tpos, tvel, tquat, tomega, inertia,
                   inv_inertia, audit, ff_audit, peaks, fdrag, order, parent, pedge, stiff, blk, diag, dinv, off, tmp,
                   x0, v0, a1, xg, vg, bx, bv, rhs, dv, R, tw, stats, backup, factored, taut, seg_clear, tload,
                   node_inv_inertia, node_omega, base_audit, base_ff, term_audit, cost, out_t, out_pos, out_vel,
                   out_tension, out_tpos, out_tvel, out_tquat, out_tomega, out_peaks, out_energy, out_work, e_ref,
                   growth_limit):
    """Up to ``n_samples`` macro-steps of ``steps`` substeps (``n_sub`` TR-BDF2 steps each), each
    ended by output sample ``k0 + j`` (:func:`_record`), while the hand-over bound holds
    (:meth:`FreeFlight.free`'s clearance test) and the stages converge. ``cost[j]`` the counted cost
    of macro-step j (``COST_*``). Returns (macro-steps flown, 1; 0 when the next was
    declined or not free; 2 when the last sample's energy (its first five terms, the state's) exceeds
    ``growth_limit`` × (``e_ref`` + the work in): the simulator's runaway test; −(node + 1) of a
    non-finite node)."""
    dt = prm[K.P_DT]
    H = steps * dt
    h = H / n_sub
    for j in range(n_samples):
        if prm[P_TARGET_ON] > 0.0:
            gap, vmax = clearance(pos, vel, tpos, tvel, edges, node_radius, prm)
            if not gap > SPEED_MARGIN * vmax * H + GAP_MARGIN_M:
                return j, 0.0
        s0, n0, f0 = stats[0], stats[1], factored[1]
        r = trbdf2_advance(n_sub, h, prm, pos, vel, node_mass, inv_mass, node_radius, drag_area, robot_nodes, thrust,
                           edges, EA, damping, rest, tension, tpos, tvel, tquat, tomega, inertia, inv_inertia, audit,
                           ff_audit, peaks, fdrag, order, parent, pedge, stiff, blk, diag, dinv, off, tmp, x0, v0,
                           a1, xg, vg, bx, bv, rhs, dv, R, tw, stats, backup, factored, taut)
        cost[j] = pos.shape[0] * (COST_STEP * (stats[0] - s0) + COST_NEWTON * (stats[1] - n0)
                                  + COST_FACTOR * (factored[1] - f0))
        if r < 0.0:
            return j, r
        if r == 0.0:
            return j, 0.0
        for e in range(seg_clear.shape[0]):  # the explicit step's segment clearances are stale after the jump
            seg_clear[e] = 0.0
        for q in range(tload.shape[0]):
            tload[q] = 0.0
        t = t + H
        _record(k0 + j, t, prm, pos, vel, node_mass, node_inv_inertia, node_omega, robot_nodes, edges, EA, damping,
                rest, tension, tpos, tvel, tquat, tomega, inertia, peaks, audit, base_audit, ff_audit, base_ff,
                term_audit, R, out_t, out_pos, out_vel, out_tension, out_tpos, out_tvel, out_tquat, out_tomega,
                out_peaks, out_energy, out_work)
        k = k0 + j
        if (out_energy[k, 0] + out_energy[k, 1] + out_energy[k, 2] + out_energy[k, 3] + out_energy[k, 4]
                > growth_limit * (e_ref + abs(out_work[k]))):
            return j + 1, 2.0
    return n_samples, 1.0


def counted_cost(nodes: int, steps, newton, factorizations) -> float:
    """The cost switch's count of TR-BDF2 work (ns on the machine of the ``COST_*`` constants)."""
    return nodes * (COST_STEP * steps + COST_NEWTON * newton + COST_FACTOR * factorizations)


def explicit_cost(nodes: int, substeps) -> float:
    """The cost switch's count of ``substeps`` of the explicit step."""
    return (COST_EXPLICIT_SUBSTEP + COST_EXPLICIT * nodes) * substeps


# the audit entry of each energy term of the trajectory (-1: a term of the state, -2: the free-flight term)
TERM_AUDIT = np.array([-1, -1, -1, -1, -1, K.A_DISS_TETHER, K.A_DISS_CONTACT, K.A_DISS_FRICTION, K.A_DISS_GRIP,
                       K.A_WORK_THRUST, K.A_WORK_DRAG, K.A_WORK_ORBIT, K.A_WORK_SWITCH, K.A_WORK_REEL,
                       K.A_DISS_CLUTCH, K.A_DISS_REEL, K.A_DISS_BREAK, K.A_WORK_ROLL, K.A_DISS_SELF, -2], np.int64)
assert len(TERM_AUDIT) == len(ENERGY_TERMS) and ENERGY_TERMS[-1] == "dissipated_free_flight"


def _tree(node_count: int, edges: np.ndarray):
    """(order, parent, parent element) of the tether graph, every node after its children; None
    when the graph has a cycle (the block elimination needs a forest)."""
    adj: list[list[tuple[int, int]]] = [[] for _ in range(node_count)]
    for e, (i, j) in enumerate(np.asarray(edges, np.int64)):
        adj[int(i)].append((int(j), e))
        adj[int(j)].append((int(i), e))
    parent = np.full(node_count, -1, np.int64)
    pedge = np.full(node_count, -1, np.int64)
    seen = np.zeros(node_count, bool)
    bfs: list[int] = []
    for root in range(node_count):
        if seen[root]:
            continue
        seen[root] = True
        queue = [root]
        while queue:
            i = queue.pop()
            bfs.append(i)
            for j, e in adj[i]:
                if e == pedge[i]:
                    continue
                if seen[j]:
                    return None
                seen[j] = True
                parent[j], pedge[j] = i, e
                queue.append(j)
    return np.array(bfs[::-1], np.int64), parent, pedge


class FreeFlight:
    """The free-flight integrator of one :class:`~tetheropt.sim.Simulator` (module docstring).

    :meth:`advance` integrates a macro-step by TR-BDF2 when the flight is free (no contact, grip or
    reel in play, and no body able to reach the target's bounding sphere within the step, with
    margin) and pays, and returns None otherwise: the caller then takes the explicit step.

    The cost switch: each macro-step's cost, counted from its steps, Newton iterations and
    factorizations (:func:`counted_cost`) plus, when it is declined, the explicit step's for the same
    interval, is divided by the explicit step's; when the running mean of that ratio
    (``cost_ratio``, weight ``COST_EWMA``) exceeds 1, or ``DECLINES_IN_A_ROW`` macro-steps in a row
    were declined, the explicit step flies for ``HOLD_S``, doubled
    for each hold that follows the last without ``TRIAL_MACRO_STEPS`` paying macro-steps between
    them. Counted, not timed: a run is reproducible."""

    def __init__(self, model, state):
        self.model, self.state = model, state
        self.step_s = float(model.problem.sim.free_flight_step_s)  # the largest step, s
        N, E = model.node_count, model.edge_count
        tree = _tree(N, model.edges)
        self.available = tree is not None and model.prm[P_REELS_ON] == 0.0
        self.order, self.parent, self.pedge = tree if tree is not None else (None, None, None)
        z = np.zeros
        self.work = dict(blk=z((E, 2, 3, 3)), diag=z((N, 3, 3)), dinv=z((N, 3, 3)), off=z((E, 3, 3)), tmp=z((3, 3)),
                         x0=z((N, 3)), v0=z((N, 3)), a1=z((N, 3)), xg=z((N, 3)), vg=z((N, 3)), bx=z((N, 3)),
                         bv=z((N, 3)), rhs=z((N, 3)), dv=z((N, 3)), R=z((3, 3)), tw=z((5, 13)),
                         backup=z((3 * N + 4, 3)), factored=z(3),  # [c of the factored S, factorizations, last contraction]
                         taut=np.zeros(E, np.int64),  # the taut elements of the factored S
                         cost=z(8))  # the counted cost of each macro-step of a trbdf2_samples call
        self.stats = np.zeros(3, np.int64)  # TR-BDF2 steps, Newton iterations, declined macro-steps
        self.macro_steps = 0  # macro-steps taken in free flight (and explicit substeps, by the caller)
        self.switches: list[float] = []  # times of the hand-overs between the two integrators
        self.cost_ratio = None  # running cost of the free flight over the explicit step's (None: a trial starts)
        self.holds: list[float] = []  # times the cost switch handed over to the explicit step
        self.hold_until = -math.inf  # s, the explicit step flies until then
        self._doublings = 0
        self._paying = 0  # paying macro-steps in a row
        self._declined = 0  # declined macro-steps in a row
        self._declined_next = False  # advance_samples declined the next macro-step
        self.runaway = False  # advance_samples' last sample failed the simulator's runaway-energy test
        self._last = None

    def free(self, steps: int, bound: bool = True) -> bool:
        """Whether the next ``steps`` substeps of ``sim.dt_s`` are a free flight (without
        ``bound``: all but the hand-over bound, which :func:`trbdf2_samples` tests itself)."""
        m, s = self.model, self.state
        if not self.available or s.scratch["contact_flag"][0] != 0 or s.grip_on.any():
            return False
        if m.prm[P_TARGET_ON] == 0.0 or not bound:
            return True
        gap, vmax = clearance(s.pos, s.vel, s.target_pos, s.target_vel, m.edges, m.node_radius, m.prm)
        return gap > SPEED_MARGIN * vmax * steps * m.prm[K.P_DT] + GAP_MARGIN_M

    def advance(self, steps: int) -> float | None:
        """Advance ``steps`` substeps' time by TR-BDF2 if the flight is free: the new time (or a
        negative node code as :meth:`Simulator.advance`), or None (nothing done)."""
        if self._declined_next or self.state.t < self.hold_until or not self.free(steps):
            self._declined_next = False
            self._switch(False)
            return None
        self._switch(True)
        m, s, w = self.model, self.state, self.work
        dt = m.prm[K.P_DT]
        H = steps * dt
        n_sub = max(1, math.ceil(H / self.step_s - 1e-9))
        done, newton, factored = self.stats[0], self.stats[1], w["factored"][1]
        r = trbdf2_advance(n_sub, H / n_sub, m.prm, s.pos, s.vel, s.body_mass, s.inv_mass, m.node_radius, m.drag_area,
                         m.robot_nodes, s.thrust, m.edges, m.EA, m.damping, s.rest, s.tension, s.target_pos,
                         s.target_vel, s.target_quat, s.target_omega, m.inertia, m.inv_inertia, s.audit, s.audit_ff,
                         s.peaks, s.scratch["fdrag"], self.order, self.parent, self.pedge, s.scratch["stiff"],
                         w["blk"], w["diag"], w["dinv"], w["off"], w["tmp"], w["x0"], w["v0"], w["a1"], w["xg"],
                         w["vg"], w["bx"], w["bv"], w["rhs"], w["dv"], w["R"], w["tw"], self.stats, w["backup"], w["factored"],
                         w["taut"])
        if r < 0:
            return r
        cost = counted_cost(m.node_count, self.stats[0] - done, self.stats[1] - newton, w["factored"][1] - factored)
        explicit = explicit_cost(m.node_count, steps)
        self._book((cost + (explicit if r == 0 else 0.0)) / explicit, r == 0)
        if r == 0:  # the implicit stages did not converge (a violent tether): the explicit step
            self._switch(False)
            return None
        self.macro_steps += 1
        s.seg_clear[:] = 0.0  # the explicit step's segment clearances are stale after the jump
        s.scratch["tload"][:] = 0.0
        s.t = s.t + steps * dt
        return s.t

    def advance_samples(self, n: int, steps: int, rec, k0: int, base_audit: np.ndarray, e_ref: float,
                        growth_limit: float) -> int:
        """Fly up to ``n`` macro-steps of ``steps`` substeps by TR-BDF2, each ended by an output
        sample recorded into ``rec`` (the simulator's recorder, samples ``k0``…), while the flight is
        free and pays: the macro-steps flown (the next then falls to :meth:`advance`), or a negative
        node code as :meth:`Simulator.advance`. Only the state's series are written; what holds over
        the macro-steps (thrust, rest lengths, grips, reels) is the caller's to fill. ``runaway`` is
        set when the last sample's energy exceeds ``growth_limit`` × (``e_ref`` + the work in) (the
        simulator's runaway test, :func:`trbdf2_samples`); the flight then stops there."""
        m, s, w = self.model, self.state, self.work
        if self._declined_next or s.t < self.hold_until or not self.free(steps, bound=False):
            return 0
        dt = m.prm[K.P_DT]
        n_sub = max(1, math.ceil(steps * dt / self.step_s - 1e-9))
        declined = self.stats[2]
        S, cost = rec.series, self.work["cost"]
        if cost.size < n:
            cost = self.work["cost"] = np.zeros(n)
        j, r = trbdf2_samples(
            n, steps, n_sub, s.t, k0, m.prm, s.pos, s.vel, s.body_mass, s.inv_mass, m.node_radius, m.drag_area,
            m.robot_nodes, s.thrust, m.edges, m.EA, m.damping, s.rest, s.tension, s.target_pos, s.target_vel,
            s.target_quat, s.target_omega, m.inertia, m.inv_inertia, s.audit, s.audit_ff, s.peaks, s.scratch["fdrag"],
            self.order, self.parent, self.pedge, s.scratch["stiff"], w["blk"], w["diag"], w["dinv"], w["off"],
            w["tmp"], w["x0"], w["v0"], w["a1"], w["xg"], w["vg"], w["bx"], w["bv"], w["rhs"], w["dv"], w["R"],
            w["tw"], self.stats, w["backup"], w["factored"], w["taut"], s.seg_clear, s.scratch["tload"],
            m.node_inv_inertia, s.node_omega, base_audit, rec.base_ff, TERM_AUDIT, cost, S["t"], S["node_pos"],
            S["node_vel"], S["tension"], S["target_pos"], S["target_vel"], S["target_quat"], S["target_omega"],
            rec.peaks, rec.energy_rows, S["energy_work"], e_ref, growth_limit)
        if r < 0:
            return int(r)
        self.runaway = r == 2.0
        explicit = explicit_cost(m.node_count, steps)
        for q in range(j):
            self._book(cost[q] / explicit, False)
        if j:
            self._switch(True)
            self.macro_steps += j
            s.t = float(S["t"][k0 + j - 1])
        if self.stats[2] > declined:  # the next macro-step is the explicit step's
            self._book((cost[j] + explicit) / explicit, True)
            self._declined_next = True
        return j

    def _book(self, ratio: float, declined: bool) -> None:
        """The cost switch (class docstring): one macro-step's cost ratio."""
        self.cost_ratio = ratio if self.cost_ratio is None else self.cost_ratio + COST_EWMA * (ratio - self.cost_ratio)
        self._declined = self._declined + 1 if declined else 0
        if self.cost_ratio <= 1.0 and self._declined < DECLINES_IN_A_ROW:
            self._paying += 1
            if self._paying >= TRIAL_MACRO_STEPS:
                self._doublings = 0
            return
        t = float(self.state.t)
        self.holds.append(t)
        self.hold_until = t + HOLD_S * 2.0 ** self._doublings
        self._doublings = min(self._doublings + 1, HOLD_DOUBLINGS)
        self._paying = 0
        self._declined = 0
        self.cost_ratio = None

    def _switch(self, free: bool) -> None:
        if self._last is not None and self._last != free:
            self.switches.append(float(self.state.t))
        self._last = free

