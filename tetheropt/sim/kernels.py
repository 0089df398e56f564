"""Numba kernels of the high-fidelity simulator: forces of paper §3 and the symplectic step.

Pure functions of arrays (SI, LVLH; target geometry in its body frame). ``advance`` runs many
substeps in one call with no Python, allocation or logging inside the loop. Every force pair is
equal and opposite; the energy audit ``audit[A_*]`` accumulates the work of every non-conservative
term with the step-averaged velocity so that the balance closes to the integrator's error.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from .gjk import point_query, segment_query
from .model import (P_CD, P_CHI, P_DIAM, P_DT, P_EXP, P_GRIP_C, P_GRIP_K, P_GRIP_ON, P_GRIP_RETRY,
                    P_GRIP_STRENGTH, P_GRIP_VMAX, P_KT, P_MU_D, P_MU_S, P_N, P_PEXP, P_RHO,
                    P_DRAG_EVERY, P_EDGE_R, P_RMAX, P_SEGMENTS, P_T_MASS, P_T_RADIUS, P_TARGET_ON, P_TETHER_R, P_VAIR_X, P_VAIR_Y,
                    P_VAIR_Z, P_VMIN, P_VS)

# energy audit accumulators (J)
(A_DISS_TETHER, A_DISS_CONTACT, A_DISS_FRICTION, A_DISS_GRIP, A_WORK_THRUST, A_WORK_DRAG,
 A_WORK_ORBIT, A_WORK_SWITCH, A_SIZE) = range(9)
# A_WORK_SWITCH: energy that contact switching adds (+) or removes (−) where the penalty model is
# not continuous: a contact episode that starts already penetrating (a released gripper, a
# segment taking over from its end node), one that ends penetrating (a gripper latching, a
# segment handing over to its end node). Booked so that the audit stays a closed balance and the
# size of these model discontinuities is visible.
# running maxima since the last output
(K_TENSION, K_PENETRATION, K_CONTACT_FORCE, K_CONTACTS, K_SIZE) = range(5)
# event kinds
EV_GRIP, EV_RELEASE = 1.0, 2.0
MAX_EVENTS = 256


@njit(cache=True)
def quat_to_matrix(q, R):
    """Rotation matrix (body -> LVLH) of the scalar-first unit quaternion q, written into R."""
    w, x, y, z = q[0], q[1], q[2], q[3]
    R[0, 0] = 1 - 2 * (y * y + z * z)
    R[0, 1] = 2 * (x * y - w * z)
    R[0, 2] = 2 * (x * z + w * y)
    R[1, 0] = 2 * (x * y + w * z)
    R[1, 1] = 1 - 2 * (x * x + z * z)
    R[1, 2] = 2 * (y * z - w * x)
    R[2, 0] = 2 * (x * z - w * y)
    R[2, 1] = 2 * (y * z + w * x)
    R[2, 2] = 1 - 2 * (x * x + y * y)


@njit(cache=True, inline='always')
def _power(x, p):
    """x**p with the common exponents (1.5 of Hertz, 2 of Stribeck) without a pow call."""
    if p == 1.5:
        return x * math.sqrt(x)
    if p == 2.0:
        return x * x
    if p == 1.0:
        return x
    return x**p


@njit(cache=True, inline='always')
def kelvin_voigt_tension(k, d, length, rest, stretch_rate):
    """Tension magnitude of eq. 1 (Kelvin-Voigt, slack in compression; a rope cannot push)."""
    t = k * (length - rest) + d * stretch_rate
    return t if (length > rest) & (t > 0.0) else 0.0


@njit(cache=True, inline='always')
def _hertz(K, exponent, chi_per_impact, delta, delta_rate, h_inv_m):
    """(f_N, K δ^n) of eqs. 4, 7, 8: f_N = K δ^n + c δ̇ with c = χ K δ^n / δ̇⁻, never pulling
    (``chi_per_impact`` = χ / δ̇⁻, kept per contact episode so that no step divides by δ̇⁻).

    With ``h_inv_m = h / m_eff > 0`` the damping part of the (clamped) law is applied in its
    implicit-Euler form d / (1 + h c_eff / m_eff), c_eff = d / δ̇, stable for the stiff c of light
    tether nodes (equal to the explicit law when h c / m_eff is small). Clamping before the
    implicit step keeps a separating contact pushing with most of its elastic force; clamping
    after it would switch the force off abruptly, which doubled the physical variant's audit
    error (7 % -> 16 % at dt = 1e-6 s)."""
    elastic = K * _power(delta, exponent)
    c = chi_per_impact * elastic  # eq. 8: c = χ K δ^n / δ̇⁻ (≥ 0)
    if elastic + c * delta_rate >= 0.0:  # the usual case: implicit damping c δ̇ / (1 + h c / m)
        f = elastic + c * delta_rate / (1.0 + h_inv_m * c)
    else:  # the explicit law would pull: clamped to 0, i.e. damping −Kδ^n with c_eff = Kδ^n / (−δ̇)
        f = elastic - elastic / (1.0 + h_inv_m * elastic / -delta_rate)
    return f, elastic


@njit(cache=True, inline='always')
def hertz_potential(K, exponent, delta):
    """Elastic energy K δ^(n+1)/(n+1) stored in a contact of eq. 4 at depth δ (J)."""
    return K * _power(delta, exponent) * delta / (exponent + 1.0)


@njit(cache=True)
def hertz_normal_force(K, exponent, chi, delta, delta_rate, impact_speed, h_inv_m=0.0):
    """Normal force of eqs. 4, 7, 8 (see :func:`_hertz`)."""
    return _hertz(K, exponent, chi / impact_speed, delta, delta_rate, h_inv_m)[0]


@njit(cache=True, inline='always')
def anderson_friction(fn, slip, mu_s, mu_d, v_s, p, k_t):
    """Friction magnitude of eq. 9 (Stribeck/Anderson): f_N (μd + (μs−μd) e^{−(v/vs)^p}) tanh(k_t v)."""
    return _anderson(fn, slip, mu_s, mu_d, 1.0 / v_s, p, k_t)


@njit(cache=True, inline='always')
def _anderson(fn, slip, mu_s, mu_d, inv_vs, p, k_t):
    """:func:`anderson_friction` with 1/v_s given (no division in the step)."""
    x = _power(slip * inv_vs, p)
    stribeck = math.exp(-x) if x < 745.0 else 0.0  # exp(-745) underflows to 0 in float64
    ks = k_t * slip
    slope = math.tanh(ks) if ks < 19.0 else 1.0  # tanh(19) = 1 to double precision
    return fn * (mu_d + (mu_s - mu_d) * stribeck) * slope


@njit(cache=True)
def cross_flow_drag(coef, vx, vy, vz, ex, ey, ez):
    """Cross-flow drag of eq. 10 (Aslanov & Ledkov) on half an element: −coef |v⊥| v⊥.

    ``coef`` = ρ c_d d L / 4 (half the element's ½ρ c_d d L), v the node velocity relative to
    the air, ê the element's unit vector; only the component normal to the element drags."""
    vp = vx * ex + vy * ey + vz * ez
    px, py, pz = vx - vp * ex, vy - vp * ey, vz - vp * ez
    s = math.sqrt(px * px + py * py + pz * pz)
    return -coef * s * px, -coef * s * py, -coef * s * pz


@njit(cache=True, inline='always')
def contact_law(prm):
    """The contact law's constants (n, χ, v_min, μs, μd, 1/v_s, p, k_t) as a tuple, for :func:`_contact`."""
    return (prm[P_EXP], prm[P_CHI], prm[P_VMIN], prm[P_MU_S], prm[P_MU_D], 1.0 / prm[P_VS], prm[P_PEXP], prm[P_KT])


@njit(cache=True, inline='always')
def _contact(law, K, delta, nx, ny, nz, rvx, rvy, rvz, inv_impact, inv_m_eff, h):
    """Normal (eqs. 4-8) + friction (eq. 9) force on the body touching the target.

    (n) points from the target to the body, rv is the body's velocity relative to the target's
    material point there. ``inv_impact`` is the episode's 1/δ̇⁻ (0: a new episode, which starts
    now; the value to keep is returned last). ``law`` = (n, χ, v_min, μs, μd, 1/v_s, p, k_t), see
    :func:`contact_law`: scalars and a tuple only, so the inlined law costs no reference counting.
    The velocity-proportional parts (hysteresis damping, and friction in its steep tanh
    region, slope μ f_N k_t) are stiff for light tether nodes: each is applied in its implicit-Euler
    form c v / (1 + h c / m_eff), exact for the linear law and stable for any step; far from zero
    speed it equals the explicit law. Returns the force, its normal magnitude and the damping
    and friction powers."""
    vn = rvx * nx + rvy * ny + rvz * nz
    delta_rate = -vn
    exponent, chi, v_min, mu_s, mu_d, inv_vs, p, k_t = law
    if inv_impact == 0.0:
        inv_impact = 1.0 / max(delta_rate, v_min)
    h_inv_m = h * inv_m_eff
    fn, elastic = _hertz(K, exponent, chi * inv_impact, delta, delta_rate, h_inv_m)
    tx, ty, tz = rvx - vn * nx, rvy - vn * ny, rvz - vn * nz
    slip = math.sqrt(tx * tx + ty * ty + tz * tz)
    ft = 0.0  # friction force per unit slip velocity (implicit in its linear region)
    if slip > 0.0 and mu_s > 0.0:
        f = _anderson(fn, slip, mu_s, mu_d, inv_vs, p, k_t)
        ft = f / (slip + h_inv_m * f)
    fx = fn * nx - ft * tx
    fy = fn * ny - ft * ty
    fz = fn * nz - ft * tz
    # dissipated powers: damping (f_N − Kδ^n) δ̇ and friction f_t |v_t|
    return fx, fy, fz, fn, (fn - elastic) * delta_rate, ft * slip * slip, inv_impact


@njit(cache=True)
def _segment_depth_gradient(a0, a1, a2, b0, b1, b2, s, face_n, face_h, nbx, nby, nbz):
    """Outward gradient direction of a penetrating segment's depth δ = max_s min_f (h_f − n_f·p(s)).

    Where two faces tie at the deepest point (an edge of the target), the LP dual weights them:
    ∇δ ∝ λ n_A + (1 − λ) n_B with λ β_A + (1 − λ) β_B = 0, β_f = n_f·(b − a); its length is < 1.
    Returns the unit direction and the length |∇δ|/(weight) (1 on a single face)."""
    px, py, pz = a0 + s * (b0 - a0), a1 + s * (b1 - a1), a2 + s * (b2 - a2)
    dx, dy, dz = b0 - a0, b1 - a1, b2 - a2
    gmin = np.inf
    for f in range(face_h.shape[0]):
        g = face_h[f] - (face_n[f, 0] * px + face_n[f, 1] * py + face_n[f, 2] * pz)
        if g < gmin:
            gmin = g
    tol = 1e-10 * (1.0 + abs(gmin))
    fa, fb = -1, -1
    ba, bb = 0.0, 0.0
    for f in range(face_h.shape[0]):
        g = face_h[f] - (face_n[f, 0] * px + face_n[f, 1] * py + face_n[f, 2] * pz)
        if g - gmin > tol:
            continue
        beta = face_n[f, 0] * dx + face_n[f, 1] * dy + face_n[f, 2] * dz
        if beta <= 0.0 and (fa < 0 or beta < ba):
            fa, ba = f, beta
        if beta >= 0.0 and (fb < 0 or beta > bb):
            fb, bb = f, beta
    if fa < 0 or fb < 0 or fa == fb or bb - ba <= 0.0:
        return nbx, nby, nbz, 1.0
    lam = bb / (bb - ba)
    gx = lam * face_n[fa, 0] + (1.0 - lam) * face_n[fb, 0]
    gy = lam * face_n[fa, 1] + (1.0 - lam) * face_n[fb, 1]
    gz = lam * face_n[fa, 2] + (1.0 - lam) * face_n[fb, 2]
    g = math.sqrt(gx * gx + gy * gy + gz * gz)
    if g <= 1e-12:
        return nbx, nby, nbz, 1.0
    return gx / g, gy / g, gz / g, g


@njit(cache=True, inline='always')
def _nearest_face(px, py, pz, face_n, face_h):
    """max_f (n_f·p − h_f), its face, and whether another face ties within 1e-12 m (a ridge).

    Written with max/min and a select (measured: the same speed as the branching form)."""
    best = -np.inf
    second = -np.inf
    fb = 0
    for f in range(face_h.shape[0]):
        g = face_n[f, 0] * px + face_n[f, 1] * py + face_n[f, 2] * pz - face_h[f]
        second = max(second, min(g, best))  # the runner-up after g is seen
        fb = f if g > best else fb
        best = max(best, g)
    return best, fb, best - second < 1e-12


@njit(cache=True, inline='always')
def _leaves_face(face_nw, f, pos, i, j):
    """Does the direction node i -> node j leave node i's nearest face f (n_f · (x_j − x_i) ≥ 0)?
    ``face_nw``: face normals in LVLH. ``f < 0`` (a tie: node i on a ridge) answers no, so the
    segment is queried in full."""
    if f < 0:
        return False
    return (face_nw[f, 0] * (pos[j, 0] - pos[i, 0]) + face_nw[f, 1] * (pos[j, 1] - pos[i, 1])
            + face_nw[f, 2] * (pos[j, 2] - pos[i, 2])) >= 0.0


@njit(cache=True)
def _record_event(events, ecount, t, kind, robot, value):
    """Append [t, kind, robot, value] to the event buffer (drained by the simulator each call)."""
    if ecount[0] < MAX_EVENTS:
        k = ecount[0]
        events[k, 0] = t
        events[k, 1] = kind
        events[k, 2] = robot
        events[k, 3] = value
        ecount[0] += 1


@njit(cache=True, inline='always')
def _target_point_velocity(tpos, tvel, wrel, px, py, pz):
    """LVLH velocity of the target's material point at p: v + ω_rel × (p − x)."""
    rx, ry, rz = px - tpos[0], py - tpos[1], pz - tpos[2]
    return (tvel[0] + wrel[1] * rz - wrel[2] * ry,
            tvel[1] + wrel[2] * rx - wrel[0] * rz,
            tvel[2] + wrel[0] * ry - wrel[1] * rx)


@njit(cache=True, inline='always')
def _apply_to_target(tload, tpos, px, py, pz, fx, fy, fz):
    """Add force f at point p (LVLH) to the target's force (0:3) and torque about its CoM (3:6)."""
    rx, ry, rz = px - tpos[0], py - tpos[1], pz - tpos[2]
    tload[0] += fx
    tload[1] += fy
    tload[2] += fz
    tload[3] += ry * fz - rz * fy
    tload[4] += rz * fx - rx * fz
    tload[5] += rx * fy - ry * fx


@njit(cache=True)
def drag_forces(prm, pos, vel, edges, robot_nodes, drag_area, fdrag):
    """Aerodynamic forces (N, 3) into ``fdrag``: eq. 10 on every tether element, half to each end
    node, and sphere drag ½ρ c_d A |v| v on the robots; velocities relative to the air."""
    rho = prm[P_RHO]
    vax, vay, vaz = prm[P_VAIR_X], prm[P_VAIR_Y], prm[P_VAIR_Z]
    drag_k = 0.25 * rho * prm[P_CD] * prm[P_DIAM]
    for i in range(pos.shape[0]):
        fdrag[i, 0] = 0.0
        fdrag[i, 1] = 0.0
        fdrag[i, 2] = 0.0
    for e in range(edges.shape[0]):
        i, j = edges[e, 0], edges[e, 1]
        rx, ry, rz = pos[j, 0] - pos[i, 0], pos[j, 1] - pos[i, 1], pos[j, 2] - pos[i, 2]
        L = math.sqrt(rx * rx + ry * ry + rz * rz)
        if L <= 0.0:
            continue
        ex, ey, ez = rx / L, ry / L, rz / L
        coef = drag_k * L
        fx, fy, fz = cross_flow_drag(coef, vel[i, 0] - vax, vel[i, 1] - vay, vel[i, 2] - vaz, ex, ey, ez)
        fdrag[i, 0] += fx
        fdrag[i, 1] += fy
        fdrag[i, 2] += fz
        fx, fy, fz = cross_flow_drag(coef, vel[j, 0] - vax, vel[j, 1] - vay, vel[j, 2] - vaz, ex, ey, ez)
        fdrag[j, 0] += fx
        fdrag[j, 1] += fy
        fdrag[j, 2] += fz
    for r in range(robot_nodes.shape[0]):
        n = robot_nodes[r]
        vx, vy, vz = vel[n, 0] - vax, vel[n, 1] - vay, vel[n, 2] - vaz
        c = rho * drag_area[n] * math.sqrt(vx * vx + vy * vy + vz * vz)
        fdrag[n, 0] -= c * vx
        fdrag[n, 1] -= c * vy
        fdrag[n, 2] -= c * vz


@njit(cache=True)
def held_force_work(pos, vel, x_win, v_win, fdrag, thrust, robot_nodes, h):
    """Work (J) of the forces held constant since the snapshot (x_win, v_win): drag and thrust.

    With x_{k+1} = x_k + h v_{k+1}, the audit's Σ_k F·(v_k + v_{k+1}) h/2 of a constant F equals
    F·(Δx − (h/2)Δv) exactly, so the window is booked at its end instead of on every node every
    step. Returns (drag work, thrust work) and takes a new snapshot."""
    w_drag = 0.0
    for i in range(pos.shape[0]):
        for a in range(3):
            w_drag += fdrag[i, a] * (pos[i, a] - x_win[i, a] - 0.5 * h * (vel[i, a] - v_win[i, a]))
    w_thrust = 0.0
    for r in range(robot_nodes.shape[0]):
        n = robot_nodes[r]
        for a in range(3):
            w_thrust += thrust[r, a] * (pos[n, a] - x_win[n, a] - 0.5 * h * (vel[n, a] - v_win[n, a]))
    for i in range(pos.shape[0]):
        for a in range(3):
            x_win[i, a] = pos[i, a]
            v_win[i, a] = vel[i, a]
    return w_drag, w_thrust


# fast-math flags that keep IEEE inf/NaN semantics (the inf sentinels and the isfinite check of a
# diverging run stay exact): fused multiply-adds, reciprocal multiplication, no signed zeros. With
# error_model="numpy" a division by zero gives inf/NaN (no Python check per division): a run that
# produced one ends as SimulationDiverged at the finite check, as any other blow-up
FASTMATH = {"contract", "arcp", "nsz"}


@njit(cache=True, fastmath=FASTMATH, error_model="numpy")
def advance(n_steps, t0, prm, pos, vel, inv_mass, node_mass, node_K, node_radius, drag_area, robot_nodes, node_robot,
            thrust, edges, EA, damping, rest, tension, seg_K,
            tpos, tvel, tquat, tomega, inertia, inv_inertia, verts, face_n, face_h,
            node_mem, node_depth, node_warm, seg_mem, seg_depth, seg_warm, seg_clear,
            grip_on, grip_anchor, grip_free_at, audit, peaks, events, ecount,
            frc, tload, R, node_dist, fdrag, node_sep, node_face, contact_flag, stiff, face_nw, face_hw,
            x_win, v_win):
    """Run ``n_steps`` symplectic-Euler substeps from time ``t0``; returns the new time.

    Per step: forces at (x, v); v ← v + h a; x ← x + h v (nodes and the target's CoM, HCW terms
    added to every body); Euler's equations and quaternion kinematics for the target. Returns a
    negative node index − 1 if a position became non-finite (the caller raises).

    ``n_steps = 0`` only evaluates the forces at the current state with nothing remembered (contact
    memory, grips, events, audit, drag) and the contact depths written: the energy audit's
    evaluation at output instants. The forces are written inline in the substep loop, not called:
    a call with this many arrays costs ~180 reference-count operations per step (about 1 µs, as
    much as the whole tether), which a single function never pays."""
    apply = n_steps > 0
    h = prm[P_DT] if apply else 0.0  # evaluation mode books nothing (audit increments are h × power)
    n_mean = prm[P_N]
    N = pos.shape[0]
    E = edges.shape[0]
    t_mass = prm[P_T_MASS]
    target_on = prm[P_TARGET_ON] > 0.0
    wrel = np.empty(3)  # allocated once per call, outside the substep loop
    wb = np.empty(3)
    t = t0
    drag_on = prm[P_RHO] > 0.0
    drag_every = max(1, int(prm[P_DRAG_EVERY]))
    if not drag_on:
        for i in range(N):
            fdrag[i, 0] = 0.0
            fdrag[i, 1] = 0.0
            fdrag[i, 2] = 0.0
    for e in range(edges.shape[0]):  # k = EA / l0 (eq. 2); rest lengths are fixed within a call
        stiff[e] = EA[e] / rest[e]
    # squared distance of the nearest node to the target's centre: far away, contact is skipped
    min_d2 = np.inf
    for i in range(N):
        d2 = (pos[i, 0] - tpos[0]) ** 2 + (pos[i, 1] - tpos[1]) ** 2 + (pos[i, 2] - tpos[2]) ** 2
        if d2 < min_d2:
            min_d2 = d2
    if apply:  # drag and thrust are held over windows of drag_every steps; their work is booked per window
        held_force_work(pos, vel, x_win, v_win, fdrag, thrust, robot_nodes, h)
    for step in range(max(n_steps, 1)):
        if apply and step % drag_every == 0:
            if step > 0:
                w_d, w_t = held_force_work(pos, vel, x_win, v_win, fdrag, thrust, robot_nodes, h)
                audit[A_WORK_DRAG] += w_d
                audit[A_WORK_THRUST] += w_t
            if drag_on:  # multi-rate: drag is smooth and tiny, held between updates
                drag_forces(prm, pos, vel, edges, robot_nodes, drag_area, fdrag)
        quat_to_matrix(tquat, R)
        # angular velocity relative to LVLH, body and LVLH axes: ω_rel = ω − Rᵀ n ẑ
        wb[0] = tomega[0] - n_mean * R[2, 0]
        wb[1] = tomega[1] - n_mean * R[2, 1]
        wb[2] = tomega[2] - n_mean * R[2, 2]
        for a in range(3):
            wrel[a] = R[a, 0] * wb[0] + R[a, 1] * wb[1] + R[a, 2] * wb[2]
        # === forces on every node (frc) and on the target (tload) at (x, v); the held drag first ===
        for i in range(N):
            frc[i, 0] = fdrag[i, 0]
            frc[i, 1] = fdrag[i, 1]
            frc[i, 2] = fdrag[i, 2]
        for k in range(6):
            tload[k] = 0.0
        # --- tether, eqs. 1-3 (audit and peak sums in locals: += on array elements serialises loops;
        # slack elements are skipped by a branch: a branch-free loop measured 2x slower in flight)
        d_tether = 0.0
        peak_t = 0.0
        lmax = 0.0
        for e in range(E):
            i, j = edges[e, 0], edges[e, 1]
            rx, ry, rz = pos[j, 0] - pos[i, 0], pos[j, 1] - pos[i, 1], pos[j, 2] - pos[i, 2]
            L = math.sqrt(rx * rx + ry * ry + rz * rz)
            if L > lmax:
                lmax = L
            T = 0.0
            l0 = rest[e]
            if L > l0:
                inv_l = 1.0 / L
                ex, ey, ez = rx * inv_l, ry * inv_l, rz * inv_l
                rate = (vel[j, 0] - vel[i, 0]) * ex + (vel[j, 1] - vel[i, 1]) * ey + (vel[j, 2] - vel[i, 2]) * ez
                k = stiff[e]
                T = kelvin_voigt_tension(k, damping[e], L, l0, rate)
                d_tether += (T - k * (L - l0)) * rate
                frc[i, 0] += T * ex
                frc[i, 1] += T * ey
                frc[i, 2] += T * ez
                frc[j, 0] -= T * ex
                frc[j, 1] -= T * ey
                frc[j, 2] -= T * ez
                if T > peak_t:
                    peak_t = T
            if not apply:  # tensions are output, refreshed by the evaluation at each sample
                tension[e] = T
        audit[A_DISS_TETHER] += h * d_tether
        if apply and peak_t > peaks[K_TENSION]:
            peaks[K_TENSION] = peak_t
        # --- contact with the target, eqs. 4-9 ----------------------------------------------------
        # skipped while every node is farther than the target's bounding sphere + the largest node
        # radius + half the longest element (then no node, robot or segment can touch); the pass after
        # contact ends still runs once, to clear the contact memories
        reach = prm[P_T_RADIUS] + prm[P_RMAX] + 0.5 * lmax
        near = min_d2 <= reach * reach
        if prm[P_TARGET_ON] > 0.0 and (near or not apply or contact_flag[0] != 0):
            if apply:
                contact_flag[0] = 1 if near else 0
            ncontact = 0
            d_contact = 0.0
            d_fric = 0.0
            w_switch = 0.0
            peak_pen = 0.0
            peak_fc = 0.0
            bound = prm[P_T_RADIUS]
            inv_mt = 1.0 / prm[P_T_MASS]
            law = contact_law(prm)
            # face planes in LVLH (n_w = R n_b, h_w = h + n_w · x_t): node tests need no rotation
            for f in range(face_h.shape[0]):
                for a in range(3):
                    face_nw[f, a] = R[a, 0] * face_n[f, 0] + R[a, 1] * face_n[f, 1] + R[a, 2] * face_n[f, 2]
                face_hw[f] = face_h[f] + face_nw[f, 0] * tpos[0] + face_nw[f, 1] * tpos[1] + face_nw[f, 2] * tpos[2]
            # robots: grips (spring-damper to a body-fixed anchor) replace their contact while closed
            if prm[P_GRIP_ON] > 0.0:
                for r in range(robot_nodes.shape[0]):
                    if grip_on[r] == 0:
                        continue
                    n = robot_nodes[r]
                    ab0, ab1, ab2 = grip_anchor[r, 0], grip_anchor[r, 1], grip_anchor[r, 2]
                    ax = tpos[0] + R[0, 0] * ab0 + R[0, 1] * ab1 + R[0, 2] * ab2
                    ay = tpos[1] + R[1, 0] * ab0 + R[1, 1] * ab1 + R[1, 2] * ab2
                    az = tpos[2] + R[2, 0] * ab0 + R[2, 1] * ab1 + R[2, 2] * ab2
                    # damper against the target's material point at the robot; the reaction acts there
                    # too, so the pair is collinear (angular momentum exact) and the audit closes
                    vax_, vay_, vaz_ = _target_point_velocity(tpos, tvel, wrel, pos[n, 0], pos[n, 1], pos[n, 2])
                    kg, cg = prm[P_GRIP_K], prm[P_GRIP_C]
                    ex, ey, ez = pos[n, 0] - ax, pos[n, 1] - ay, pos[n, 2] - az
                    wx, wy, wz = vel[n, 0] - vax_, vel[n, 1] - vay_, vel[n, 2] - vaz_
                    fx = -kg * ex - cg * wx
                    fy = -kg * ey - cg * wy
                    fz = -kg * ez - cg * wz
                    if not apply:
                        continue
                    if math.sqrt(fx * fx + fy * fy + fz * fz) > prm[P_GRIP_STRENGTH]:
                        grip_on[r] = 0
                        # the spring's stored energy is lost when the gripper tears free
                        audit[A_DISS_GRIP] += 0.5 * kg * (ex * ex + ey * ey + ez * ez)
                        grip_free_at[r] = t + prm[P_GRIP_RETRY]
                        _record_event(events, ecount, t, EV_RELEASE, r, math.sqrt(fx * fx + fy * fy + fz * fz))
                        continue
                    frc[n, 0] += fx
                    frc[n, 1] += fy
                    frc[n, 2] += fz
                    audit[A_DISS_GRIP] += h * cg * (wx * wx + wy * wy + wz * wz)
                    _apply_to_target(tload, tpos, pos[n, 0], pos[n, 1], pos[n, 2], -fx, -fy, -fz)
            # nodes (tether nodes and robot spheres)
            for i in range(N):
                dx, dy, dz = pos[i, 0] - tpos[0], pos[i, 1] - tpos[1], pos[i, 2] - tpos[2]
                rad = node_radius[i] + prm[P_EDGE_R]  # the core inflated by the edge radius is the body
                node_depth[i] = 0.0
                d2 = dx * dx + dy * dy + dz * dz
                node_dist[i] = d2  # squared distance from the target's centre, for the segment broad phase
                node_sep[i] = np.inf
                if d2 > (bound + rad) ** 2:  # broad phase: bounding sphere
                    node_mem[i] = 0.0
                    continue
                # max face violation (face planes in LVLH): a lower bound of the distance; inside
                # (≤ 0) it is minus the depth
                sep, fnear, tie = _nearest_face(pos[i, 0], pos[i, 1], pos[i, 2], face_nw, face_hw)
                node_sep[i] = sep
                node_face[i] = -1 if tie else fnear
                if sep > rad:
                    node_mem[i] = 0.0
                    continue
                if sep <= 0.0:  # inside: depth and normal from the nearest face plane
                    dist, nx, ny, nz = sep, face_nw[fnear, 0], face_nw[fnear, 1], face_nw[fnear, 2]
                else:  # outside every face plane but near: GJK in the body frame
                    bx = R[0, 0] * dx + R[1, 0] * dy + R[2, 0] * dz  # p_b = Rᵀ (x − x_t)
                    by = R[0, 1] * dx + R[1, 1] * dy + R[2, 1] * dz
                    bz = R[0, 2] * dx + R[1, 2] * dy + R[2, 2] * dz
                    dist, nbx, nby, nbz, cbx, cby, cbz = point_query(bx, by, bz, verts, face_n, face_h, node_warm[i])
                    nx = R[0, 0] * nbx + R[0, 1] * nby + R[0, 2] * nbz
                    ny = R[1, 0] * nbx + R[1, 1] * nby + R[1, 2] * nbz
                    nz = R[2, 0] * nbx + R[2, 1] * nby + R[2, 2] * nbz
                delta = rad - dist
                if delta <= 0.0:
                    node_mem[i] = 0.0
                    continue
                node_depth[i] = delta
                if not apply:
                    continue
                is_robot = node_robot[i]
                if is_robot >= 0 and grip_on[is_robot] != 0:
                    continue  # a closed gripper holds the robot; its contact is the grip
                # the node is a point mass: slip is measured against the target's material point at the
                # node and the reaction acts there, on the force's line (momentum and energy exact)
                svx, svy, svz = _target_point_velocity(tpos, tvel, wrel, pos[i, 0], pos[i, 1], pos[i, 2])
                rvx, rvy, rvz = vel[i, 0] - svx, vel[i, 1] - svy, vel[i, 2] - svz
                if (is_robot >= 0 and prm[P_GRIP_ON] > 0.0 and t >= grip_free_at[is_robot]
                        and math.sqrt(rvx * rvx + rvy * rvy + rvz * rvz) < prm[P_GRIP_VMAX]):
                    grip_on[is_robot] = 1
                    w_switch -= hertz_potential(node_K[i], prm[P_EXP], delta)
                    for a in range(3):  # body-fixed anchor Rᵀ (x − x_t)
                        grip_anchor[is_robot, a] = R[0, a] * dx + R[1, a] * dy + R[2, a] * dz
                    _record_event(events, ecount, t, EV_GRIP, is_robot, math.sqrt(rvx * rvx + rvy * rvy + rvz * rvz))
                    node_mem[i] = 0.0
                    node_depth[i] = 0.0
                    continue
                if node_mem[i] == 0.0:  # a new episode: its potential appears at once
                    w_switch += hertz_potential(node_K[i], prm[P_EXP], delta)
                fx, fy, fz, fn, p_damp, p_fric, node_mem[i] = _contact(law, node_K[i], delta, nx, ny, nz, rvx, rvy, rvz,
                                                                       node_mem[i], inv_mass[i] + inv_mt, prm[P_DT])
                d_contact += p_damp
                d_fric += p_fric
                frc[i, 0] += fx
                frc[i, 1] += fy
                frc[i, 2] += fz
                _apply_to_target(tload, tpos, pos[i, 0], pos[i, 1], pos[i, 2], -fx, -fy, -fz)
                ncontact += 1
                peak_pen = max(peak_pen, delta)
                peak_fc = max(peak_fc, fn)
            # tether segments (capsules) touching the target between their end nodes
            if prm[P_SEGMENTS] > 0.0:
                rad = prm[P_TETHER_R] + prm[P_EDGE_R]
                seg_reach2 = (bound + rad + 0.5 * lmax) ** 2  # every point of a segment is within L/2 of an end
                # conservative advancement: a segment's gap to the target shrinks at most as fast as its
                # faster end node moves relative to the target's points, |v − v_t| + |ω_rel| R_bound. In
                # symplectic Euler the last step moved every body by h × its current velocity, so the
                # clearance left from an earlier query is decreased by that bound (5 % margin for the
                # change of ω within the step) before it is trusted
                w_r = 1.05 * math.sqrt(wrel[0] ** 2 + wrel[1] ** 2 + wrel[2] ** 2) * bound
                for e in range(E):
                    i, j = edges[e, 0], edges[e, 1]
                    prev_depth = seg_depth[e] if seg_mem[e] != 0.0 else 0.0
                    if apply and prev_depth > 0.0:
                        # book the episode as ended; re-booked below (+) if it goes on
                        w_switch -= hertz_potential(seg_K[e], prm[P_EXP], prev_depth)
                    seg_depth[e] = 0.0
                    # broad phase: every point of the segment is within L/2 of an end node
                    if min(node_dist[i], node_dist[j]) > seg_reach2:
                        seg_mem[e] = 0.0
                        seg_clear[e] = 0.0
                        continue
                    # both ends inside: the segment lies inside the convex target and its node contacts
                    # act; one end inside whose (unique) nearest face the segment leaves: the depth
                    # along the segment peaks at that end, again a node contact
                    sa, sb = node_sep[i], node_sep[j]
                    if sa <= 0.0 and sb <= 0.0:
                        seg_mem[e] = 0.0
                        continue
                    if ((sa <= 0.0 and _leaves_face(face_nw, node_face[i], pos, i, j))
                            or (sb <= 0.0 and _leaves_face(face_nw, node_face[j], pos, j, i))):
                        seg_mem[e] = 0.0
                        continue
                    if seg_clear[e] > 0.0:
                        if apply:
                            dvi = ((vel[i, 0] - tvel[0]) ** 2 + (vel[i, 1] - tvel[1]) ** 2
                                   + (vel[i, 2] - tvel[2]) ** 2)
                            dvj = ((vel[j, 0] - tvel[0]) ** 2 + (vel[j, 1] - tvel[1]) ** 2
                                   + (vel[j, 2] - tvel[2]) ** 2)
                            seg_clear[e] -= h * (1.05 * math.sqrt(max(dvi, dvj)) + w_r)
                        if seg_clear[e] > 0.0:
                            seg_mem[e] = 0.0
                            continue
                    ax, ay, az = pos[i, 0] - tpos[0], pos[i, 1] - tpos[1], pos[i, 2] - tpos[2]
                    bx_, by_, bz_ = pos[j, 0] - tpos[0], pos[j, 1] - tpos[1], pos[j, 2] - tpos[2]
                    # broad phase: the segment's bounding sphere against the target's
                    mx, my, mz = 0.5 * (ax + bx_), 0.5 * (ay + by_), 0.5 * (az + bz_)
                    hx, hy, hz = 0.5 * (bx_ - ax), 0.5 * (by_ - ay), 0.5 * (bz_ - az)
                    half = math.sqrt(hx * hx + hy * hy + hz * hz)
                    if mx * mx + my * my + mz * mz > (bound + rad + half) ** 2:
                        seg_mem[e] = 0.0
                        continue
                    a0 = R[0, 0] * ax + R[1, 0] * ay + R[2, 0] * az
                    a1 = R[0, 1] * ax + R[1, 1] * ay + R[2, 1] * az
                    a2 = R[0, 2] * ax + R[1, 2] * ay + R[2, 2] * az
                    b0 = R[0, 0] * bx_ + R[1, 0] * by_ + R[2, 0] * bz_
                    b1 = R[0, 1] * bx_ + R[1, 1] * by_ + R[2, 1] * bz_
                    b2 = R[0, 2] * bx_ + R[1, 2] * by_ + R[2, 2] * bz_
                    # mid phase: both ends beyond one face plane -> separated
                    separated = False
                    gap = 0.0
                    for f in range(face_h.shape[0]):
                        g = min(face_n[f, 0] * a0 + face_n[f, 1] * a1 + face_n[f, 2] * a2 - face_h[f],
                                face_n[f, 0] * b0 + face_n[f, 1] * b1 + face_n[f, 2] * b2 - face_h[f])
                        if g > rad:
                            separated = True
                            gap = max(gap, g - rad)  # a separating face plane bounds the distance below
                    if separated:
                        seg_mem[e] = 0.0
                        seg_clear[e] = gap
                        continue
                    dist, nbx, nby, nbz, s, cbx, cby, cbz = segment_query(a0, a1, a2, b0, b1, b2, verts, face_n,
                                                                          face_h, seg_warm[e])
                    delta = rad - dist
                    if delta < 0.0:
                        seg_clear[e] = -delta
                    # an end point is a node contact; the segment acts only between its nodes
                    if delta <= 0.0 or s <= 1e-9 or s >= 1.0 - 1e-9:
                        seg_mem[e] = 0.0
                        continue
                    seg_depth[e] = delta
                    if not apply:
                        continue
                    grad = 1.0
                    if dist < 0.0:  # deepest point may sit on an edge: use the depth's true gradient
                        nbx, nby, nbz, grad = _segment_depth_gradient(a0, a1, a2, b0, b1, b2, s, face_n, face_h,
                                                                      nbx, nby, nbz)
                    nx = R[0, 0] * nbx + R[0, 1] * nby + R[0, 2] * nbz
                    ny = R[1, 0] * nbx + R[1, 1] * nby + R[1, 2] * nbz
                    nz = R[2, 0] * nbx + R[2, 1] * nby + R[2, 2] * nbz
                    qx = (1.0 - s) * pos[i, 0] + s * pos[j, 0]
                    qy = (1.0 - s) * pos[i, 1] + s * pos[j, 1]
                    qz = (1.0 - s) * pos[i, 2] + s * pos[j, 2]
                    svx, svy, svz = _target_point_velocity(tpos, tvel, wrel, qx, qy, qz)
                    pvx = (1.0 - s) * vel[i, 0] + s * vel[j, 0]
                    pvy = (1.0 - s) * vel[i, 1] + s * vel[j, 1]
                    pvz = (1.0 - s) * vel[i, 2] + s * vel[j, 2]
                    inv_m_eff = (1.0 - s) ** 2 * inv_mass[i] + s * s * inv_mass[j] + inv_mt
                    if seg_mem[e] == 0.0:  # a new episode: its potential appears at once
                        w_switch += hertz_potential(seg_K[e], prm[P_EXP], delta)
                    else:  # it goes on: undo the booking of its end above
                        w_switch += hertz_potential(seg_K[e], prm[P_EXP], prev_depth)
                    fx, fy, fz, fn, p_damp, p_fric, seg_mem[e] = _contact(law, seg_K[e] * grad, delta, nx, ny, nz,
                                                                          pvx - svx, pvy - svy, pvz - svz, seg_mem[e],
                                                                          inv_m_eff, prm[P_DT])
                    d_contact += p_damp
                    d_fric += p_fric
                    frc[i, 0] += (1.0 - s) * fx
                    frc[i, 1] += (1.0 - s) * fy
                    frc[i, 2] += (1.0 - s) * fz
                    frc[j, 0] += s * fx
                    frc[j, 1] += s * fy
                    frc[j, 2] += s * fz
                    _apply_to_target(tload, tpos, qx, qy, qz, -fx, -fy, -fz)
                    ncontact += 1
                    peak_pen = max(peak_pen, delta)
                    peak_fc = max(peak_fc, fn)
            audit[A_DISS_CONTACT] += h * d_contact
            audit[A_DISS_FRICTION] += h * d_fric
            if apply:
                audit[A_WORK_SWITCH] += w_switch
            if apply:
                peaks[K_CONTACTS] = max(peaks[K_CONTACTS], ncontact)
                peaks[K_PENETRATION] = max(peaks[K_PENETRATION], peak_pen)
                peaks[K_CONTACT_FORCE] = max(peaks[K_CONTACT_FORCE], peak_fc)
        # --- thrust ------------------------------------------------------------------------------
        for r in range(robot_nodes.shape[0]):
            n = robot_nodes[r]
            frc[n, 0] += thrust[r, 0]
            frc[n, 1] += thrust[r, 1]
            frc[n, 2] += thrust[r, 2]
        if not apply:
            break
        # --- target (first, so that node distances below refer to its new position): translation
        # under HCW, rotation by Euler's equations
        w_orbit = 0.0
        if target_on:
            ox = 3.0 * n_mean * n_mean * tpos[0] + 2.0 * n_mean * tvel[1]
            oy = -2.0 * n_mean * tvel[0]
            oz = -n_mean * n_mean * tpos[2]
            v0x, v0y, v0z = tvel[0], tvel[1], tvel[2]
            tvel[0] += h * (tload[0] / t_mass + ox)
            tvel[1] += h * (tload[1] / t_mass + oy)
            tvel[2] += h * (tload[2] / t_mass + oz)
            w_orbit += 0.5 * h * t_mass * (ox * (tvel[0] + v0x) + oy * (tvel[1] + v0y) + oz * (tvel[2] + v0z))
            tpos[0] += h * tvel[0]
            tpos[1] += h * tvel[1]
            tpos[2] += h * tvel[2]
            # body torque τ_b = Rᵀ τ; I ω̇ = τ_b − ω × I ω
            tb0 = R[0, 0] * tload[3] + R[1, 0] * tload[4] + R[2, 0] * tload[5]
            tb1 = R[0, 1] * tload[3] + R[1, 1] * tload[4] + R[2, 1] * tload[5]
            tb2 = R[0, 2] * tload[3] + R[1, 2] * tload[4] + R[2, 2] * tload[5]
            L0 = inertia[0, 0] * tomega[0] + inertia[0, 1] * tomega[1] + inertia[0, 2] * tomega[2]
            L1 = inertia[1, 0] * tomega[0] + inertia[1, 1] * tomega[1] + inertia[1, 2] * tomega[2]
            L2 = inertia[2, 0] * tomega[0] + inertia[2, 1] * tomega[1] + inertia[2, 2] * tomega[2]
            g0 = tb0 - (tomega[1] * L2 - tomega[2] * L1)
            g1 = tb1 - (tomega[2] * L0 - tomega[0] * L2)
            g2 = tb2 - (tomega[0] * L1 - tomega[1] * L0)
            w0, w1, w2 = tomega[0], tomega[1], tomega[2]
            tomega[0] += h * (inv_inertia[0, 0] * g0 + inv_inertia[0, 1] * g1 + inv_inertia[0, 2] * g2)
            tomega[1] += h * (inv_inertia[1, 0] * g0 + inv_inertia[1, 1] * g1 + inv_inertia[1, 2] * g2)
            tomega[2] += h * (inv_inertia[2, 0] * g0 + inv_inertia[2, 1] * g1 + inv_inertia[2, 2] * g2)
            # the contact forces did work with the LVLH-relative surface velocity; the torque's
            # work on the frame rotation (τ_b · Rᵀ n ẑ) belongs to the orbital terms
            w_orbit += 0.5 * h * n_mean * (tb0 * R[2, 0] + tb1 * R[2, 1] + tb2 * R[2, 2]) * 2.0
            # quaternion kinematics q̇ = ½ q ⊗ (0, ω_rel) with ω_rel at the new rate
            u0 = 0.5 * (w0 + tomega[0]) - n_mean * R[2, 0]
            u1 = 0.5 * (w1 + tomega[1]) - n_mean * R[2, 1]
            u2 = 0.5 * (w2 + tomega[2]) - n_mean * R[2, 2]
            qw, qx, qy, qz = tquat[0], tquat[1], tquat[2], tquat[3]
            tquat[0] = qw + 0.5 * h * (-qx * u0 - qy * u1 - qz * u2)
            tquat[1] = qx + 0.5 * h * (qw * u0 + qy * u2 - qz * u1)
            tquat[2] = qy + 0.5 * h * (qw * u1 - qx * u2 + qz * u0)
            tquat[3] = qz + 0.5 * h * (qw * u2 + qx * u1 - qy * u0)
            qn = math.sqrt(tquat[0] ** 2 + tquat[1] ** 2 + tquat[2] ** 2 + tquat[3] ** 2)
            for a in range(4):
                tquat[a] /= qn
        # --- nodes: HCW + forces, semi-implicit Euler; power bookkeeping with v̄ = (v⁻ + v⁺)/2
        nn = n_mean * n_mean
        min_d2 = np.inf
        for i in range(N):
            ox = 3.0 * nn * pos[i, 0] + 2.0 * n_mean * vel[i, 1]
            oy = -2.0 * n_mean * vel[i, 0]
            oz = -nn * pos[i, 2]
            v0x, v0y, v0z = vel[i, 0], vel[i, 1], vel[i, 2]
            im = inv_mass[i]
            v1x = v0x + h * (frc[i, 0] * im + ox)
            v1y = v0y + h * (frc[i, 1] * im + oy)
            v1z = v0z + h * (frc[i, 2] * im + oz)
            vel[i, 0], vel[i, 1], vel[i, 2] = v1x, v1y, v1z
            w_orbit += node_mass[i] * (ox * (v1x + v0x) + oy * (v1y + v0y) + oz * (v1z + v0z))
            px_, py_, pz_ = pos[i, 0] + h * v1x, pos[i, 1] + h * v1y, pos[i, 2] + h * v1z
            pos[i, 0], pos[i, 1], pos[i, 2] = px_, py_, pz_
            d2 = (px_ - tpos[0]) ** 2 + (py_ - tpos[1]) ** 2 + (pz_ - tpos[2]) ** 2
            if d2 < min_d2:
                min_d2 = d2
        w_orbit *= 0.5 * h
        audit[A_WORK_ORBIT] += w_orbit
        t = t0 + (step + 1) * h
    if apply:
        w_d, w_t = held_force_work(pos, vel, x_win, v_win, fdrag, thrust, robot_nodes, h)
        audit[A_WORK_DRAG] += w_d
        audit[A_WORK_THRUST] += w_t
    for i in range(N):
        if not (math.isfinite(pos[i, 0]) and math.isfinite(pos[i, 1]) and math.isfinite(pos[i, 2])):
            return -(i + 1.0)
    return t


@njit(cache=True)
def mechanical_energy(t, prm, pos, vel, inv_mass, node_mass, node_K, node_radius, drag_area, robot_nodes, node_robot,
                      thrust, edges, EA, damping, rest, tension, seg_K,
                      tpos, tvel, tquat, tomega, inertia, inv_inertia, verts, face_n, face_h,
                      node_mem, node_depth, node_warm, seg_mem, seg_depth, seg_warm, seg_clear,
                      grip_on, grip_anchor, grip_free_at, audit, peaks, events, ecount,
                      frc, tload, R, node_dist, fdrag, node_sep, node_face, contact_flag, stiff, face_nw,
                      face_hw, x_win, v_win, out):
    """Energy terms at the current state into ``out``: kinetic (nodes + target, translation and
    rotation), tether elastic ½k(L−l0)², contact potential Kδ^(n+1)/(n+1), grip springs ½k|x−a|².
    Also refreshes ``tension`` and the contact depths (no memory, grip or event changes). Takes
    :func:`advance`'s arrays in its order."""
    advance(0, t, prm, pos, vel, inv_mass, node_mass, node_K, node_radius, drag_area, robot_nodes, node_robot,
            thrust, edges, EA, damping, rest, tension, seg_K,
            tpos, tvel, tquat, tomega, inertia, inv_inertia, verts, face_n, face_h,
            node_mem, node_depth, node_warm, seg_mem, seg_depth, seg_warm, seg_clear,
            grip_on, grip_anchor, grip_free_at, audit, peaks, events, ecount,
            frc, tload, R, node_dist, fdrag, node_sep, node_face, contact_flag, stiff, face_nw, face_hw,
            x_win, v_win)
    ke = 0.0
    for i in range(pos.shape[0]):
        ke += 0.5 * node_mass[i] * (vel[i, 0] ** 2 + vel[i, 1] ** 2 + vel[i, 2] ** 2)
    ke_t = 0.0
    if prm[P_TARGET_ON] > 0.0:
        ke_t = 0.5 * prm[P_T_MASS] * (tvel[0] ** 2 + tvel[1] ** 2 + tvel[2] ** 2)
        for a in range(3):
            for b in range(3):
                ke_t += 0.5 * tomega[a] * inertia[a, b] * tomega[b]
    elastic = 0.0
    for e in range(edges.shape[0]):
        i, j = edges[e, 0], edges[e, 1]
        L = math.sqrt((pos[j, 0] - pos[i, 0]) ** 2 + (pos[j, 1] - pos[i, 1]) ** 2 + (pos[j, 2] - pos[i, 2]) ** 2)
        if L > rest[e]:
            elastic += 0.5 * EA[e] / rest[e] * (L - rest[e]) ** 2
    ne = prm[P_EXP]
    contact = 0.0
    for i in range(pos.shape[0]):
        if node_depth[i] > 0.0:
            skip = False
            for r in range(robot_nodes.shape[0]):
                if robot_nodes[r] == i and grip_on[r] != 0:
                    skip = True
            if not skip:
                contact += hertz_potential(node_K[i], ne, node_depth[i])
    for e in range(edges.shape[0]):
        if seg_depth[e] > 0.0:
            contact += hertz_potential(seg_K[e], ne, seg_depth[e])
    grip = 0.0
    for r in range(robot_nodes.shape[0]):
        if grip_on[r] != 0:
            n = robot_nodes[r]
            s2 = 0.0
            for a in range(3):
                anc = tpos[a] + R[a, 0] * grip_anchor[r, 0] + R[a, 1] * grip_anchor[r, 1] + R[a, 2] * grip_anchor[r, 2]
                s2 += (pos[n, a] - anc) ** 2
            grip += 0.5 * prm[P_GRIP_K] * s2
    out[0] = ke
    out[1] = ke_t
    out[2] = elastic
    out[3] = contact
    out[4] = grip
