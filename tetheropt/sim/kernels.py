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

from .model import P_KV_TAU
from .gjk import _segment_planes, point_query, segment_query
from .model import (P_REEL_ACCEL, P_REEL_CLUTCH, P_REEL_MINLEN, P_REEL_STALL, P_REEL_VMAX, P_REELS_ON, REEL_MERGE_RATIO,
                    REEL_SPLIT_RATIO, P_CD, P_CHI, P_DIAM, P_DT, P_EXP, P_GRIP_C, P_GRIP_K, P_GRIP_ON, P_GRIP_RETRY,
                    P_GRIP_STRENGTH, P_GRIP_VMAX, P_KT, P_MU_D, P_MU_S, P_N, P_PEXP, P_RHO,
                    P_DRAG_EVERY, P_EDGE_R, P_GRIP_SETTLE, P_RMAX, P_SEGMENTS, P_T_MASS, P_T_RADIUS, P_TARGET_ON, P_TETHER_R, P_VAIR_X, P_VAIR_Y,
                    P_VAIR_Z, P_VMIN, P_VS)
from .model import P_DRAG_LAW, P_T_DRAG
from .model import P_ROLL_SPEED
from .model import P_SELF_CONTACT  # tether self-contact
from .self_contact import self_contact_step  # tether self-contact

# fast-math flags that keep IEEE inf/NaN semantics (the inf sentinels and the isfinite check of a
# diverging run stay exact): fused multiply-adds, reciprocal multiplication, no signed zeros. With
# error_model="numpy" a division by zero gives inf/NaN (no Python check per division): a run that
# produced one ends as SimulationDiverged at the finite check, as any other blow-up
FASTMATH = {"contract", "arcp", "nsz"}

# energy audit accumulators (J)
(A_DISS_TETHER, A_DISS_CONTACT, A_DISS_FRICTION, A_DISS_GRIP, A_WORK_THRUST, A_WORK_DRAG,
 A_WORK_ORBIT, A_WORK_SWITCH, A_WORK_REEL, A_DISS_CLUTCH, A_DISS_REEL, A_DISS_BREAK, A_WORK_ROLL,
 A_SIZE) = range(14)
# --- tether self-contact: kinetic energy its impulses remove (self_contact.self_contact_step) ---
A_DISS_SELF = A_SIZE
A_SIZE += 1
# --- end self-contact ---
# A_WORK_REEL: work of the reel motors on the tether (reeling in under tension: +; braking a
# pay-out: −); A_DISS_CLUTCH: heat of the slip clutches, ∫ T dl; A_DISS_REEL: kinetic and elastic
# energy lost when a reel takes a node in (an inelastic catch of the node's relative motion),
# less the contact potential of a node it lets out inside the target (a robot pressed into a
# soft one): the re-meshing's, not a contact's onset
# A_DISS_BREAK: the strain energy an element held when it broke (or its robot detached it);
# A_WORK_ROLL: the work of the roll drives, the change of a rolling robot's mount energy as its
# anchor moves over the surface
# A_WORK_SWITCH: the potential that contact episodes bring in (+) or take out (−) by starting or
# ending at a depth, where the penalty model is not continuous (a node or segment first found
# penetrating: the onset within a step). Reported beside the balance, not part of it, so that
# the size of these discontinuities stays visible.
# running maxima since the last output; the peak normal contact force over every body, and apart
# on the robots' spheres and on the tether (its nodes and segments, a payload's corners)
(K_TENSION, K_PENETRATION, K_CONTACT_FORCE, K_CONTACTS, K_ROBOT_CONTACT_FORCE, K_TETHER_CONTACT_FORCE,
 K_SIZE) = range(7)
# event kinds
EV_GRIP, EV_RELEASE, EV_OPEN = 1.0, 2.0, 3.0  # closed; torn off (value: load); opened on command
# an element broke (robot: the element's index, value: its tension); a robot let go of its tether
# (robot: the robot, value: the tension of the element it let go)
EV_BREAK, EV_DETACH = 4.0, 5.0
# what each robot does on the surface and with its tether end (``service`` (R, SV_SIZE), per robot):
# the body-frame anchor its rolling gripper heads for (NaN: none), the anchor's distance from the
# target's contact core (kept while rolling), 1 while it rolls, 1 once its arm is cut (detached or
# broken: its reel no longer acts), and the anchor's velocity while it rolls (body frame)
(SV_GOAL_X, SV_GOAL_Y, SV_GOAL_Z, SV_STANDOFF, SV_ROLLING, SV_CUT, SV_VX, SV_VY, SV_VZ, SV_SIZE) = range(10)
MAX_EVENTS = 256


@njit(cache=True, _nrt=False)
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


@njit(cache=True, _nrt=False)
def relative_rate_lvlh(tquat, tomega, n_mean, R, wb, wrel):
    """The target's rotation R (body -> LVLH) into ``R``, its angular velocity relative to LVLH
    ω_rel = ω − Rᵀ n ẑ in body axes into ``wb`` and in LVLH axes into ``wrel``."""
    quat_to_matrix(tquat, R)
    for a in range(3):
        wb[a] = tomega[a] - n_mean * R[2, a]
    for a in range(3):
        wrel[a] = R[a, 0] * wb[0] + R[a, 1] * wb[1] + R[a, 2] * wb[2]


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
def element_damping(d, tau, k):
    """d of eq. 1 for an element of stiffness k = EA/l: the model's fixed d (eq. 3) when tau = 0,
    else the material form's d = ηA/l = τ k at the element's current rest length (τ = η/E,
    ``Tether.element_damping_n_s_m``)."""
    return tau * k if tau > 0.0 else d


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


@njit(cache=True)
def paper_tether_drag(coef, vx, vy, vz, ex, ey, ez):
    """Eq. 10 (Aslanov & Ledkov) as the paper writes it, speed × normal velocity: −coef |v| v⊥ on
    half an element (``aero.tether_drag_law = "paper"``; arguments as :func:`cross_flow_drag`)."""
    vp = vx * ex + vy * ey + vz * ez
    px, py, pz = vx - vp * ex, vy - vp * ey, vz - vp * ez
    s = math.sqrt(vx * vx + vy * vy + vz * vz)
    return -coef * s * px, -coef * s * py, -coef * s * pz


@njit(cache=True)
def body_drag(c, vx, vy, vz):
    """Drag −c |v| v of a body (robot shell, target) at its centre, ``c = ρ · ½ c_d A``, v its
    velocity relative to the air (``aero.body_drag_acceleration`` × the mass)."""
    s = c * math.sqrt(vx * vx + vy * vy + vz * vz)
    return -s * vx, -s * vy, -s * vz


@njit(cache=True, inline='always')
def contact_law(prm):
    """The contact law's constants (n, χ, v_min, μs, μd, 1/v_s, p, k_t) as a tuple: scalars and a
    tuple only, so the inlined laws cost no reference counting."""
    return (prm[P_EXP], prm[P_CHI], prm[P_VMIN], prm[P_MU_S], prm[P_MU_D], 1.0 / prm[P_VS], prm[P_PEXP], prm[P_KT])


@njit(cache=True, _nrt=False)
def segment_depth_gradient(a0, a1, a2, b0, b1, b2, s, face_n, face_h, nbx, nby, nbz, c):
    """Outward gradient direction of a penetrating segment's depth δ = max_s min_f (h_f − n_f·p(s))
    (less ``s c``: a segment's own depth, ``c`` = δ_j − δ_i).

    Where two faces tie at the deepest point (an edge of the target), the LP dual weights them:
    ∇δ ∝ λ n_A + (1 − λ) n_B with λ β_A + (1 − λ) β_B = 0, β_f = n_f·(b − a) + c; its length is < 1.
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
        beta = face_n[f, 0] * dx + face_n[f, 1] * dy + face_n[f, 2] * dz + c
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
def _to_body(R, x, y, z):
    """Rᵀ (x, y, z): an LVLH vector in the target's body axes."""
    return (R[0, 0] * x + R[1, 0] * y + R[2, 0] * z, R[0, 1] * x + R[1, 1] * y + R[2, 1] * z,
            R[0, 2] * x + R[1, 2] * y + R[2, 2] * z)


@njit(cache=True, inline='always')
def _leaves_face(face_nw, f, pos, i, j):
    """Does the direction node i -> node j leave node i's nearest face f (n_f · (x_j − x_i) ≥ 0)?
    ``face_nw``: face normals in LVLH. ``f < 0`` (a tie: node i on a ridge) answers no, so the
    segment is queried in full."""
    if f < 0:
        return False
    return (face_nw[f, 0] * (pos[j, 0] - pos[i, 0]) + face_nw[f, 1] * (pos[j, 1] - pos[i, 1])
            + face_nw[f, 2] * (pos[j, 2] - pos[i, 2])) >= 0.0


@njit(cache=True, _nrt=False)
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
def _target_load(tpos, px, py, pz, fx, fy, fz):
    """Force f at point p (LVLH) as the target's (force, torque about its CoM): six numbers."""
    rx, ry, rz = px - tpos[0], py - tpos[1], pz - tpos[2]
    return fx, fy, fz, ry * fz - rz * fy, rz * fx - rx * fz, rx * fy - ry * fx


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


# contact buffer columns: one row per contact of the step (nodes, then segments), in the scratch
# array ``cbuf``; a node contact has CB_J < 0, a segment's point is (1 − s) x_i + s x_j
(CB_I, CB_J, CB_S, CB_NX, CB_NY, CB_NZ, CB_PX, CB_PY, CB_PZ, CB_FN, CB_IM, CB_FX, CB_FY, CB_FZ,
 CB_UX, CB_UY, CB_UZ, CB_RHO, CB_FD, CB_RATE, CB_G, CB_WI, CB_WJ, CB_SHARED, CB_ROLL, CB_LX, CB_LY, CB_LZ, CB_LM,
 CB_SLIP, CB_CLUSTER, CB_SIZE) = range(32)
# CB_FD: the normal force's damping part f_N − Kδ^n, CB_RATE its depth rate at the step's start,
# CB_G the depth gradient's length, CB_WI/CB_WJ 1 where a segment's end node's depth is subtracted,
# CB_SHARED 1 where the contact shares a node with another (only those need more than one sweep),
# CB_LX..CB_LM the sticking force λ and |λ|² of a contact alone on its nodes (friction_solve's first pass),
# CB_SLIP a shared contact's state in the sweeps: SLIP_STICK, SLIP_SLIDE (sliding since the first
# sweep: eq. 9) or SLIP_LIMIT (it stuck in an earlier sweep: held at the static limit μs f_N);
# CB_CLUSTER the root node of a shared contact's cluster (the contacts linked through shared nodes)
EXTRA_DEPTH_ITERATIONS = 24  # golden-section steps: the bracket shrinks to 0.618^24 ≈ 1e-5 of the segment
FRICTION_SWEEPS = 12  # Gauss-Seidel sweeps at most (one suffices for a node with a single contact)
FRICTION_TOLERANCE = 1e-6  # a cluster's sweeps stop when none of its contacts' friction changes by this × μs f_N
SLIP_STICK, SLIP_SLIDE, SLIP_LIMIT = 0.0, 1.0, 2.0  # CB_SLIP


@njit(cache=True, inline='always')
def _normal_force(law, K, delta, delta_rate, inv_impact, inv_m_eff, h):
    """Normal force of eqs. 4-8 at depth δ and rate δ̇ (see :func:`_hertz`); ``inv_impact`` is the
    episode's 1/δ̇⁻ (0: the episode starts now). Returns (f_N, its damping part f_N − Kδ^n, 1/δ̇⁻)."""
    if inv_impact == 0.0:
        inv_impact = 1.0 / max(delta_rate, law[2])
    fn, elastic = _hertz(K, law[0], law[1] * inv_impact, delta, delta_rate, h * inv_m_eff)
    return fn, fn - elastic, inv_impact


@njit(cache=True, inline='always')
def _record_contact(cbuf, c, i, j, s, nx, ny, nz, px, py, pz, fn, im_eff, rho, fd, rate, grad, wi, wj, ux, uy, uz):
    """Row c of the contact buffer: bodies, normal (target -> body), point, f_N, 1/m_eff, lever,
    damping force and depth rate, gradient length, which end nodes' depths are subtracted, and the
    relative velocity u0 of the body's point at the step's start."""
    cbuf[c, CB_UX] = ux
    cbuf[c, CB_UY] = uy
    cbuf[c, CB_UZ] = uz
    cbuf[c, CB_FD] = fd
    cbuf[c, CB_SHARED] = 0.0 if j < 0 else 1.0
    cbuf[c, CB_RATE] = rate
    cbuf[c, CB_G] = grad
    cbuf[c, CB_WI] = wi
    cbuf[c, CB_WJ] = wj
    cbuf[c, CB_I] = i
    cbuf[c, CB_J] = j
    cbuf[c, CB_S] = s
    cbuf[c, CB_NX] = nx
    cbuf[c, CB_NY] = ny
    cbuf[c, CB_NZ] = nz
    cbuf[c, CB_PX] = px
    cbuf[c, CB_PY] = py
    cbuf[c, CB_PZ] = pz
    cbuf[c, CB_FN] = fn
    cbuf[c, CB_IM] = im_eff
    cbuf[c, CB_FX] = 0.0
    cbuf[c, CB_FY] = 0.0
    cbuf[c, CB_FZ] = 0.0
    cbuf[c, CB_RHO] = rho
    cbuf[c, CB_ROLL] = 0.0


@njit(cache=True, inline='always')
def _body_point_velocity(cbuf, c, vel, node_omega, frc, node_tq, inv_mass, node_inv_inertia, n_mean, pos, h):
    """Velocity of the body's material point at contact c after a step of h under the forces
    gathered so far and the HCW terms (h = 0: now, as :func:`_body_point_velocity_now`): a node's,
    a segment's point (1 − s, s), or a robot's surface point at −ρ n̂, which turns with its spin.
    Self-contained: numba inlines one level of helpers, and a helper call that is not inlined costs
    a reference count per array."""
    i = int(cbuf[c, CB_I])
    j = int(cbuf[c, CB_J])
    im = inv_mass[i]
    nn = n_mean * n_mean
    vx = vel[i, 0] + h * (frc[i, 0] * im + 3.0 * nn * pos[i, 0] + 2.0 * n_mean * vel[i, 1])
    vy = vel[i, 1] + h * (frc[i, 1] * im - 2.0 * n_mean * vel[i, 0])
    vz = vel[i, 2] + h * (frc[i, 2] * im - nn * pos[i, 2])
    if j >= 0:
        s = cbuf[c, CB_S]
        im = inv_mass[j]
        wx = vel[j, 0] + h * (frc[j, 0] * im + 3.0 * nn * pos[j, 0] + 2.0 * n_mean * vel[j, 1])
        wy = vel[j, 1] + h * (frc[j, 1] * im - 2.0 * n_mean * vel[j, 0])
        wz = vel[j, 2] + h * (frc[j, 2] * im - nn * pos[j, 2])
        vx = (1.0 - s) * vx + s * wx
        vy = (1.0 - s) * vy + s * wy
        vz = (1.0 - s) * vz + s * wz
    rho = cbuf[c, CB_RHO]
    if rho > 0.0:
        ii = node_inv_inertia[i] * h
        wx = node_omega[i, 0] + ii * node_tq[i, 0]
        wy = node_omega[i, 1] + ii * node_tq[i, 1]
        wz = node_omega[i, 2] + ii * node_tq[i, 2]
        rx, ry, rz = -rho * cbuf[c, CB_NX], -rho * cbuf[c, CB_NY], -rho * cbuf[c, CB_NZ]
        vx += wy * rz - wz * ry
        vy += wz * rx - wx * rz
        vz += wx * ry - wy * rx
    return vx, vy, vz


@njit(cache=True, inline='always')
def _body_point_velocity_now(cbuf, c, vel, node_omega):
    """:func:`_body_point_velocity` with h = 0: the velocity of contact c's body point now."""
    i = int(cbuf[c, CB_I])
    j = int(cbuf[c, CB_J])
    vx, vy, vz = vel[i, 0], vel[i, 1], vel[i, 2]
    if j >= 0:
        s = cbuf[c, CB_S]
        vx = (1.0 - s) * vx + s * vel[j, 0]
        vy = (1.0 - s) * vy + s * vel[j, 1]
        vz = (1.0 - s) * vz + s * vel[j, 2]
    rho = cbuf[c, CB_RHO]
    if rho > 0.0:
        wx, wy, wz = node_omega[i, 0], node_omega[i, 1], node_omega[i, 2]
        rx, ry, rz = -rho * cbuf[c, CB_NX], -rho * cbuf[c, CB_NY], -rho * cbuf[c, CB_NZ]
        vx += wy * rz - wz * ry
        vy += wz * rx - wx * rz
        vz += wx * ry - wy * rx
    return vx, vy, vz


@njit(cache=True, inline='always')
def _surface_velocity(cbuf, c, tpos, vt, wt):
    """Velocity of the target's material point at contact c, for CoM velocity vt and ω_rel wt (LVLH)."""
    rx, ry, rz = cbuf[c, CB_PX] - tpos[0], cbuf[c, CB_PY] - tpos[1], cbuf[c, CB_PZ] - tpos[2]
    return (vt[0] + wt[1] * rz - wt[2] * ry, vt[1] + wt[2] * rx - wt[0] * rz, vt[2] + wt[0] * ry - wt[1] * rx)


@njit(cache=True, inline='always')
def _mark_shared(cbuf, n_rows, node):
    """Flag node ``node``'s own contact (rows [0, n_rows) sorted by node) as shared, if it has one."""
    lo, hi = 0, n_rows
    while lo < hi:
        mid = (lo + hi) // 2
        if cbuf[mid, CB_I] < node:
            lo = mid + 1
        else:
            hi = mid
    if lo < n_rows and int(cbuf[lo, CB_I]) == node:
        cbuf[lo, CB_SHARED] = 1.0


@njit(cache=True, inline='always')
def _cluster_root(parent, k):
    """Root of node k in the union-find forest ``parent`` (path halving)."""
    while parent[k] != k:
        parent[k] = parent[parent[k]]
        k = parent[k]
    return k


@njit(cache=True, fastmath=FASTMATH, error_model="numpy", _nrt=False)
def friction_solve(cbuf, nc, law, frc, node_tq, tload, pos, vel, node_omega, inv_mass, node_inv_inertia,
                   tpos, tvel, wrel, Iw, inv_mt, n_mean, h, vt, wt, node_cluster):
    """Friction of eq. 9 with true stick, resolved at the velocity level within the step
    (Moreau-Jean): every other force of the step is in ``frc``/``tload``; per contact the force
    that would stop the slip at the end of the step, λ = f − u_t / (h m_eff⁻¹), is taken when
    |λ| ≤ μs f_N (stick), else the contact slides with eq. 9's magnitude at its end-of-step slip
    speed, along λ. Projected Gauss-Seidel sweeps couple contacts that share a node (a node and
    its segments); a shared contact that stuck in an earlier sweep and then exceeds μs f_N is
    held at that limit (``CB_SLIP``), so the sweeps converge where a slide at eq. 9's lower
    value would stick again. Contacts linked through shared nodes form a cluster; clusters do not
    interact within the sweeps (the target's trial motion is that under every other force), so
    each is swept until its own contacts settle. Writes each contact's force into the buffer.
    ``vt``, ``wt``: (3,) work arrays; ``node_cluster``: (N,) int work array. Without a shared
    contact (``CB_SHARED``) the first sweep is exact and the only one.
    The target's load is summed in locals (it is not read within the sweeps), in the same order."""
    mu_s, mu_d, inv_vs, p, k_t = law[3], law[4], law[5], law[6], law[7]
    ot0 = 3.0 * n_mean * n_mean * tpos[0] + 2.0 * n_mean * tvel[1]
    ot1 = -2.0 * n_mean * tvel[0]
    ot2 = -n_mean * n_mean * tpos[2]
    # the target's trial motion under every force but friction: its change by the friction
    # reactions within the step (Σf h / M, 1e-6 m/s for the paper's 200 kg cube) is left to the
    # next step, so that contacts couple only through the nodes they share
    for a in range(3):
        vt[a] = tvel[a] + h * tload[a] * inv_mt
        wt[a] = wrel[a] + h * (Iw[a, 0] * tload[3] + Iw[a, 1] * tload[4] + Iw[a, 2] * tload[5])
    vt[0] += h * ot0
    vt[1] += h * ot1
    vt[2] += h * ot2
    tl0, tl1, tl2, tl3, tl4, tl5 = tload[0], tload[1], tload[2], tload[3], tload[4], tload[5]  # −d, −r × d added
    tx, ty, tz = tpos[0], tpos[1], tpos[2]
    # first pass: the sticking force λ of every contact alone on its nodes. No other contact
    # changes the forces on its nodes, so λ is the one the first sweep would find; computed in a
    # loop of its own, the square roots and divisions of many contacts overlap (in the sweep each
    # waits for the stick/slide decision before it)
    # the shared rows are chained through their CB_LM (unused for them): later sweeps visit only those
    first_shared = -1
    last_shared = -1
    for c in range(nc):
        if cbuf[c, CB_SHARED] != 0.0:
            if cbuf[c, CB_FN] > 0.0 and cbuf[c, CB_ROLL] == 0.0:
                if last_shared < 0:
                    first_shared = c
                else:
                    cbuf[last_shared, CB_LM] = c
                last_shared = c
            continue
        bx, by, bz = _body_point_velocity(cbuf, c, vel, node_omega, frc, node_tq, inv_mass, node_inv_inertia,
                                          n_mean, pos, h)
        rx, ry, rz = cbuf[c, CB_PX] - tx, cbuf[c, CB_PY] - ty, cbuf[c, CB_PZ] - tz
        sx = vt[0] + wt[1] * rz - wt[2] * ry
        sy = vt[1] + wt[2] * rx - wt[0] * rz
        sz = vt[2] + wt[0] * ry - wt[1] * rx
        nx, ny, nz = cbuf[c, CB_NX], cbuf[c, CB_NY], cbuf[c, CB_NZ]
        ux, uy, uz = bx - sx, by - sy, bz - sz
        un = ux * nx + uy * ny + uz * nz
        ux, uy, uz = ux - un * nx, uy - un * ny, uz - un * nz
        k_stop = 1.0 / (h * cbuf[c, CB_IM])  # the force that stops a unit slip within the step
        lx, ly, lz = cbuf[c, CB_FX] - ux * k_stop, cbuf[c, CB_FY] - uy * k_stop, cbuf[c, CB_FZ] - uz * k_stop
        cbuf[c, CB_LX], cbuf[c, CB_LY], cbuf[c, CB_LZ] = lx, ly, lz
        cbuf[c, CB_LM] = lx * lx + ly * ly + lz * lz
    if last_shared >= 0:
        cbuf[last_shared, CB_LM] = -1.0
        # clusters by union-find over the shared contacts' nodes; then node_cluster[root] holds the
        # last sweep in which the cluster's friction changed by FRICTION_TOLERANCE or more
        c = first_shared
        while c >= 0:
            for side in range(2):
                k = int(cbuf[c, CB_I]) if side == 0 else int(cbuf[c, CB_J])
                if k >= 0:
                    node_cluster[k] = k
            c = int(cbuf[c, CB_LM])
        c = first_shared
        while c >= 0:
            if cbuf[c, CB_J] >= 0.0:
                a = _cluster_root(node_cluster, int(cbuf[c, CB_I]))
                b = _cluster_root(node_cluster, int(cbuf[c, CB_J]))
                if a != b:
                    node_cluster[max(a, b)] = min(a, b)
            c = int(cbuf[c, CB_LM])
        c = first_shared
        while c >= 0:
            cbuf[c, CB_CLUSTER] = _cluster_root(node_cluster, int(cbuf[c, CB_I]))
            c = int(cbuf[c, CB_LM])
        c = first_shared
        while c >= 0:
            node_cluster[int(cbuf[c, CB_CLUSTER])] = -1
            c = int(cbuf[c, CB_LM])
    # the sweeps' test compares squares (no root or division in the chain of dependent updates)
    tol2 = FRICTION_TOLERANCE * FRICTION_TOLERANCE
    for sweep in range(FRICTION_SWEEPS):
        settled = True
        c = 0 if sweep == 0 else first_shared
        prev = -1
        while 0 <= c < nc:
            fn = cbuf[c, CB_FN]
            alone = cbuf[c, CB_SHARED] == 0.0
            if sweep == 0:
                c_next = c + 1
            else:  # a contact alone on its node is solved in the first sweep
                c_next = int(cbuf[c, CB_LM])
                if node_cluster[int(cbuf[c, CB_CLUSTER])] < sweep - 1:
                    # its cluster settled in the sweep before: out of the chain
                    if prev < 0:
                        first_shared = c_next
                    else:
                        cbuf[prev, CB_LM] = c_next
                    c = c_next
                    continue
                prev = c
            if fn <= 0.0 or cbuf[c, CB_ROLL] != 0.0:
                c = c_next
                continue  # a rolling shell slides free
            rx, ry, rz = cbuf[c, CB_PX] - tx, cbuf[c, CB_PY] - ty, cbuf[c, CB_PZ] - tz
            nx, ny, nz = cbuf[c, CB_NX], cbuf[c, CB_NY], cbuf[c, CB_NZ]
            h_im = h * cbuf[c, CB_IM]
            fx0, fy0, fz0 = cbuf[c, CB_FX], cbuf[c, CB_FY], cbuf[c, CB_FZ]
            if alone:
                lx, ly, lz, lm2 = cbuf[c, CB_LX], cbuf[c, CB_LY], cbuf[c, CB_LZ], cbuf[c, CB_LM]
            else:
                bx, by, bz = _body_point_velocity(cbuf, c, vel, node_omega, frc, node_tq, inv_mass, node_inv_inertia,
                                                  n_mean, pos, h)
                sx = vt[0] + wt[1] * rz - wt[2] * ry
                sy = vt[1] + wt[2] * rx - wt[0] * rz
                sz = vt[2] + wt[0] * ry - wt[1] * rx
                ux, uy, uz = bx - sx, by - sy, bz - sz
                un = ux * nx + uy * ny + uz * nz
                ux, uy, uz = ux - un * nx, uy - un * ny, uz - un * nz
                k_stop = 1.0 / h_im
                lx, ly, lz = fx0 - ux * k_stop, fy0 - uy * k_stop, fz0 - uz * k_stop
                lm2 = lx * lx + ly * ly + lz * lz
            cone = mu_s * fn
            if lm2 > cone * cone and not alone and sweep > 0 and cbuf[c, CB_SLIP] != SLIP_SLIDE:
                # it stuck in an earlier sweep: the slip its cluster allows within the step is below
                # what eq. 9's Stribeck decay needs, and sliding at μd there would let it stick again
                # in the next sweep (a stick-slip cycle of the sweeps): held at the static limit
                scale = cone / math.sqrt(lm2)
                lx, ly, lz = lx * scale, ly * scale, lz * scale
                cbuf[c, CB_SLIP] = SLIP_LIMIT
            elif lm2 > cone * cone:  # slides: eq. 9 at the end-of-step slip speed s = h m⁻¹ (|λ| − f(s))
                cbuf[c, CB_SLIP] = SLIP_SLIDE
                lm = math.sqrt(lm2)
                s_lo = h_im * (lm - cone)
                if k_t * s_lo >= 19.0 and _power(s_lo * inv_vs, p) > 40.0:
                    scale = mu_d * fn / lm  # past Stribeck's region and tanh's: eq. 9 is μd f_N to 1e-16
                else:
                    s_hi = h_im * lm
                    sl = h_im * (lm - mu_d * fn)
                    for _ in range(3):
                        sl = min(max(h_im * (lm - _anderson(fn, sl, mu_s, mu_d, inv_vs, p, k_t)), s_lo), s_hi)
                    scale = _anderson(fn, sl, mu_s, mu_d, inv_vs, p, k_t) / lm
                lx, ly, lz = lx * scale, ly * scale, lz * scale
            else:
                cbuf[c, CB_SLIP] = SLIP_STICK
            dx, dy, dz = lx - fx0, ly - fy0, lz - fz0
            d2 = dx * dx + dy * dy + dz * dz
            if d2 > 0.0:
                # d on the node(s) by (1 − s, s), its lever's torque on a robot; −d on the target at
                # the contact point (one line of action: momenta exact)
                i = int(cbuf[c, CB_I])
                j = int(cbuf[c, CB_J])
                s = cbuf[c, CB_S]
                frc[i, 0] += (1.0 - s) * dx
                frc[i, 1] += (1.0 - s) * dy
                frc[i, 2] += (1.0 - s) * dz
                if j >= 0:
                    frc[j, 0] += s * dx
                    frc[j, 1] += s * dy
                    frc[j, 2] += s * dz
                rho = cbuf[c, CB_RHO]
                if rho > 0.0:
                    qx, qy, qz = -rho * nx, -rho * ny, -rho * nz
                    node_tq[i, 0] += qy * dz - qz * dy
                    node_tq[i, 1] += qz * dx - qx * dz
                    node_tq[i, 2] += qx * dy - qy * dx
                tl0 -= dx
                tl1 -= dy
                tl2 -= dz
                tl3 -= ry * dz - rz * dy
                tl4 -= rz * dx - rx * dz
                tl5 -= rx * dy - ry * dx
                cbuf[c, CB_FX], cbuf[c, CB_FY], cbuf[c, CB_FZ] = lx, ly, lz
                if not alone and d2 >= tol2 * cone * cone:
                    settled = False
                    node_cluster[int(cbuf[c, CB_CLUSTER])] = sweep
            c = c_next
        if settled:
            break
    tload[0], tload[1], tload[2], tload[3], tload[4], tload[5] = tl0, tl1, tl2, tl3, tl4, tl5


@njit(cache=True, fastmath=FASTMATH, error_model="numpy", _nrt=False)
def contact_power(cbuf, nc, vel, node_omega, inv_mass, node_inv_inertia, n_mean, pos, tpos0, tvel, wrel1, node_geo):
    """The step's contact dissipation with step-averaged rates (W): damping Σ (f_N − Kδ^n)(ė0 + ė1)/2
    and friction Σ −f·(u0 + u1)/2, the rates after the step from the new velocities at the step's
    geometry (``tpos0``: target CoM at its start; ``wrel1``: the new ω_rel, LVLH). The audit thereby
    books what the forces did in symplectic Euler, also where an implicit damper stops a node
    within the step (its start-of-step rate would book twice that)."""
    p_damp = 0.0
    p_fric = 0.0
    for c in range(nc):
        bx, by, bz = _body_point_velocity_now(cbuf, c, vel, node_omega)
        sx, sy, sz = _surface_velocity(cbuf, c, tpos0, tvel, wrel1)
        ux, uy, uz = bx - sx, by - sy, bz - sz
        fx, fy, fz = cbuf[c, CB_FX], cbuf[c, CB_FY], cbuf[c, CB_FZ]
        p_fric -= 0.5 * (fx * (cbuf[c, CB_UX] + ux) + fy * (cbuf[c, CB_UY] + uy) + fz * (cbuf[c, CB_UZ] + uz))
        fd = cbuf[c, CB_FD]
        if fd != 0.0:  # ė = g δ̇(s) − (1 − s) δ̇_i − s δ̇_j (a node contact: −n·u)
            rate = -cbuf[c, CB_G] * (ux * cbuf[c, CB_NX] + uy * cbuf[c, CB_NY] + uz * cbuf[c, CB_NZ])
            s = cbuf[c, CB_S]
            for side in range(2):  # written out: a helper with a nested helper would not be inlined
                w = (1.0 - s) * cbuf[c, CB_WI] if side == 0 else s * cbuf[c, CB_WJ]
                if w == 0.0:
                    continue
                k = int(cbuf[c, CB_I]) if side == 0 else int(cbuf[c, CB_J])
                rx, ry, rz = pos[k, 0] - tpos0[0], pos[k, 1] - tpos0[1], pos[k, 2] - tpos0[2]
                vx = vel[k, 0] - (tvel[0] + wrel1[1] * rz - wrel1[2] * ry)
                vy = vel[k, 1] - (tvel[1] + wrel1[2] * rx - wrel1[0] * rz)
                vz = vel[k, 2] - (tvel[2] + wrel1[0] * ry - wrel1[1] * rx)
                rate += w * (node_geo[k, 1] * vx + node_geo[k, 2] * vy + node_geo[k, 3] * vz)  # − w δ̇_k
            p_damp += 0.5 * fd * (cbuf[c, CB_RATE] + rate)
    return p_damp, p_fric


@njit(cache=True, inline='always')
def _normal_speed(node_geo, i, pos, vel, tpos, tvel, wrel):
    """Node i's depth rate δ̇ = −n·(v − v_surface) along its contact normal ``node_geo[i, 1:4]``."""
    svx, svy, svz = _target_point_velocity(tpos, tvel, wrel, pos[i, 0], pos[i, 1], pos[i, 2])
    return -(node_geo[i, 1] * (vel[i, 0] - svx) + node_geo[i, 2] * (vel[i, 1] - svy)
             + node_geo[i, 3] * (vel[i, 2] - svz))


@njit(cache=True, inline='always')
def _grip_mount(r, n, kg, cg, grip_anchor, grip_normal, R, pos, vel, tpos, tvel, wrel, service):
    """Force of robot r's gripper mount on its node n: a spring-damper from the robot's centre to
    its body-fixed anchor, tension-only along the anchor's normal (eq. 1's law: it cannot push),
    full in the tangent plane. Returns (f (3), |e_t|², e_n, damping power)."""
    ab0, ab1, ab2 = grip_anchor[r, 0], grip_anchor[r, 1], grip_anchor[r, 2]
    nb0, nb1, nb2 = grip_normal[r, 0], grip_normal[r, 1], grip_normal[r, 2]
    ex = pos[n, 0] - (tpos[0] + R[0, 0] * ab0 + R[0, 1] * ab1 + R[0, 2] * ab2)
    ey = pos[n, 1] - (tpos[1] + R[1, 0] * ab0 + R[1, 1] * ab1 + R[1, 2] * ab2)
    ez = pos[n, 2] - (tpos[2] + R[2, 0] * ab0 + R[2, 1] * ab1 + R[2, 2] * ab2)
    nx = R[0, 0] * nb0 + R[0, 1] * nb1 + R[0, 2] * nb2
    ny = R[1, 0] * nb0 + R[1, 1] * nb1 + R[1, 2] * nb2
    nz = R[2, 0] * nb0 + R[2, 1] * nb1 + R[2, 2] * nb2
    svx, svy, svz = _target_point_velocity(tpos, tvel, wrel, pos[n, 0], pos[n, 1], pos[n, 2])
    # relative to the anchor, which moves over the body while the robot rolls
    va0, va1, va2 = service[r, SV_VX], service[r, SV_VY], service[r, SV_VZ]
    svx += R[0, 0] * va0 + R[0, 1] * va1 + R[0, 2] * va2
    svy += R[1, 0] * va0 + R[1, 1] * va1 + R[1, 2] * va2
    svz += R[2, 0] * va0 + R[2, 1] * va1 + R[2, 2] * va2
    wx, wy, wz = vel[n, 0] - svx, vel[n, 1] - svy, vel[n, 2] - svz
    e_n = ex * nx + ey * ny + ez * nz
    w_n = wx * nx + wy * ny + wz * nz
    etx, ety, etz = ex - e_n * nx, ey - e_n * ny, ez - e_n * nz
    wtx, wty, wtz = wx - w_n * nx, wy - w_n * ny, wz - w_n * nz
    T = kelvin_voigt_tension(kg, cg, e_n, 0.0, w_n)
    fx = -kg * etx - cg * wtx - T * nx
    fy = -kg * ety - cg * wty - T * ny
    fz = -kg * etz - cg * wtz - T * nz
    p_d = cg * (wtx * wtx + wty * wty + wtz * wtz) + (T - kg * max(e_n, 0.0)) * w_n
    return fx, fy, fz, etx * etx + ety * ety + etz * etz, e_n, p_d


@njit(cache=True, inline='always')
def _stop_roll(service, r):
    service[r, SV_ROLLING] = 0.0
    service[r, SV_VX] = service[r, SV_VY] = service[r, SV_VZ] = 0.0


@njit(cache=True, _nrt=False)
def roll_anchor(r, step, h, service, grip_anchor, grip_normal, verts, face_n, face_h, warm):
    """Move robot r's grip anchor (body frame) up to ``step`` metres toward its goal over the
    target's surface: along the chord to the goal, then back onto the surface at the anchor's
    standoff from the contact core (``SV_STANDOFF``), the mount's normal turned with the surface.
    Each step goes ``step`` along the chord's part in the tangent plane.
    On a convex body this walks around edges (over the rounded edge's arc). Arrival ends the roll."""
    gx, gy, gz = service[r, SV_GOAL_X], service[r, SV_GOAL_Y], service[r, SV_GOAL_Z]
    ax, ay, az = grip_anchor[r, 0], grip_anchor[r, 1], grip_anchor[r, 2]
    dx, dy, dz = gx - ax, gy - ay, gz - az
    d = math.sqrt(dx * dx + dy * dy + dz * dz)
    if d <= step:
        px, py, pz = gx, gy, gz
        service[r, SV_ROLLING] = 0.0
    else:  # a full step in the tangent plane toward the goal (along the chord when the goal is straight below)
        nx, ny, nz = grip_normal[r, 0], grip_normal[r, 1], grip_normal[r, 2]
        dn = dx * nx + dy * ny + dz * nz
        tx, ty, tz = dx - dn * nx, dy - dn * ny, dz - dn * nz
        tm = math.sqrt(tx * tx + ty * ty + tz * tz)
        if tm < 1e-3 * d:
            tx, ty, tz, tm = dx, dy, dz, d
        f = step / tm
        px, py, pz = ax + f * tx, ay + f * ty, az + f * tz
    dist, nx, ny, nz, cx, cy, cz = point_query(px, py, pz, verts, face_n, face_h, warm[r])
    if dist <= 0.0:  # (the anchor stands off the core; only a degenerate goal gets here)
        cx, cy, cz = px + (-dist) * nx, py + (-dist) * ny, pz + (-dist) * nz
    so = service[r, SV_STANDOFF]
    bx, by, bz = cx + so * nx, cy + so * ny, cz + so * nz
    if service[r, SV_ROLLING] != 0.0:  # the anchor's velocity over the body (the mount damps relative to it)
        service[r, SV_VX], service[r, SV_VY], service[r, SV_VZ] = (bx - ax) / h, (by - ay) / h, (bz - az) / h
    else:
        service[r, SV_VX] = service[r, SV_VY] = service[r, SV_VZ] = 0.0
    grip_anchor[r, 0], grip_anchor[r, 1], grip_anchor[r, 2] = bx, by, bz
    grip_normal[r, 0], grip_normal[r, 1], grip_normal[r, 2] = nx, ny, nz


@njit(cache=True, inline='always')
def _jacobian_sq(gx, gy, gz, node_geo, i, touching):
    """|g − n_i|² (node i touching) or |g|²: the squared length of ∂e/∂x_i / (1 − s)."""
    if touching:
        gx, gy, gz = gx - node_geo[i, 1], gy - node_geo[i, 2], gz - node_geo[i, 3]
    return gx * gx + gy * gy + gz * gz


@njit(cache=True, inline='always')
def _depth_along(a0, a1, a2, b0, b1, b2, s, verts, face_n, face_h, warm):
    """Signed distance and outward normal (body frame) of the point (1 − s) a + s b (GJK)."""
    d, nx, ny, nz, cx, cy, cz = point_query(a0 + s * (b0 - a0), a1 + s * (b1 - a1), a2 + s * (b2 - a2),
                                            verts, face_n, face_h, warm)
    return d, nx, ny, nz


@njit(cache=True, _nrt=False)
def _extra_depth_peak(a0, a1, a2, b0, b1, b2, rad, di, dj, verts, face_n, face_h, warm):
    """Maximum over s of a segment's own depth e(s) = δ(s) − (1 − s) δ_i − s δ_j (body frame ends
    a, b; δ = rad − signed distance, concave along a segment on a convex body, so e is unimodal):
    golden-section search. At the maximiser ∂e/∂s = 0, so −∂U/∂x needs no term in ∂s/∂x (Danskin)
    and the contact force is conservative. Returns (s, e, dist, n_b)."""
    g = 0.6180339887498949
    lo, hi = 0.0, 1.0
    x1, x2 = hi - g * (hi - lo), lo + g * (hi - lo)
    e1 = rad - _depth_along(a0, a1, a2, b0, b1, b2, x1, verts, face_n, face_h, warm)[0] - (1.0 - x1) * di - x1 * dj
    e2 = rad - _depth_along(a0, a1, a2, b0, b1, b2, x2, verts, face_n, face_h, warm)[0] - (1.0 - x2) * di - x2 * dj
    for _ in range(EXTRA_DEPTH_ITERATIONS):
        if e1 >= e2:
            hi, x2, e2 = x2, x1, e1
            x1 = hi - g * (hi - lo)
            e1 = (rad - _depth_along(a0, a1, a2, b0, b1, b2, x1, verts, face_n, face_h, warm)[0]
                  - (1.0 - x1) * di - x1 * dj)
        else:
            lo, x1, e1 = x1, x2, e2
            x2 = lo + g * (hi - lo)
            e2 = (rad - _depth_along(a0, a1, a2, b0, b1, b2, x2, verts, face_n, face_h, warm)[0]
                  - (1.0 - x2) * di - x2 * dj)
    sm = 0.5 * (lo + hi)
    dist, nbx, nby, nbz = _depth_along(a0, a1, a2, b0, b1, b2, sm, verts, face_n, face_h, warm)
    return sm, rad - dist - (1.0 - sm) * di - sm * dj, dist, nbx, nby, nbz


@njit(cache=True, _nrt=False)
def drag_forces(prm, pos, vel, edges, robot_nodes, drag_area, fdrag):
    """Aerodynamic forces (N, 3) into ``fdrag``: eq. 10 on every tether element, half to each end
    node (cross-flow or the paper's form, ``prm[P_DRAG_LAW]``), and body drag ½ρ c_d A |v| v on
    the robots' shells; velocities relative to the air (``tetheropt.aero``)."""
    rho = prm[P_RHO]
    paper = prm[P_DRAG_LAW] == 1.0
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
        for k in (i, j):
            if paper:
                fx, fy, fz = paper_tether_drag(coef, vel[k, 0] - vax, vel[k, 1] - vay, vel[k, 2] - vaz, ex, ey, ez)
            else:
                fx, fy, fz = cross_flow_drag(coef, vel[k, 0] - vax, vel[k, 1] - vay, vel[k, 2] - vaz, ex, ey, ez)
            fdrag[k, 0] += fx
            fdrag[k, 1] += fy
            fdrag[k, 2] += fz
    for r in range(robot_nodes.shape[0]):
        n = robot_nodes[r]
        fx, fy, fz = body_drag(rho * drag_area[n], vel[n, 0] - vax, vel[n, 1] - vay, vel[n, 2] - vaz)
        fdrag[n, 0] += fx
        fdrag[n, 1] += fy
        fdrag[n, 2] += fz


@njit(cache=True, _nrt=False)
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


@njit(cache=True, inline='always')
def _strain_energy(EA_e, rest_e, L):
    """Elastic energy ½ (EA/l) (L − l)² of an element of rest length l at length L (slack: 0)."""
    return 0.5 * EA_e / rest_e * (L - rest_e) ** 2 if L > rest_e else 0.0


@njit(cache=True, _nrt=False)
def _element_energy(EA_e, rest_e, pos, a, b):
    """:func:`_strain_energy` of an element between nodes a and b."""
    L = math.sqrt((pos[b, 0] - pos[a, 0]) ** 2 + (pos[b, 1] - pos[a, 1]) ** 2 + (pos[b, 2] - pos[a, 2]) ** 2)
    return _strain_energy(EA_e, rest_e, L)


@njit(cache=True, _nrt=False)
def _book_reel_work(reel_book, r, audit, w):
    """Book work ``w`` done on the tether by reel r: clutch heat (−w) while it slips, else the
    motor's; then clear the reel's record of the step."""
    if reel_book[r, 4] > 0.0:
        audit[A_DISS_CLUTCH] -= w
    else:
        audit[A_WORK_REEL] += w
    reel_book[r, 0] = -1.0


@njit(cache=True, _nrt=False)
def _composite_ke(vel, body_mass, n):
    return 0.5 * body_mass[n] * (vel[n, 0] ** 2 + vel[n, 1] ** 2 + vel[n, 2] ** 2)


@njit(cache=True, _nrt=False)
def _book_reel_end(reel_book, r, EA, rest, pos, a, b, audit):
    """Book the elastic part of a reel's work of this step once the step is done: the element's
    elastic energy change E(L1, l1) − E(L0, l0) less the work its elastic force T* did on its
    nodes, T* (L1 − L0) (``reel_book[r]`` = element, L0, l0, T*, slipping, the tension applied);
    then clear it (the tension stays: what the robot senses at its reel)."""
    e = int(reel_book[r, 0])
    if e < 0:
        return
    L1 = math.sqrt((pos[b, 0] - pos[a, 0]) ** 2 + (pos[b, 1] - pos[a, 1]) ** 2 + (pos[b, 2] - pos[a, 2]) ** 2)
    L0, l0, t_el = reel_book[r, 1], reel_book[r, 2], reel_book[r, 3]
    w = _strain_energy(EA[e], rest[e], L1) - _strain_energy(EA[e], l0, L0) - t_el * (L1 - L0)
    _book_reel_work(reel_book, r, audit, w)


@njit(cache=True, fastmath=FASTMATH, error_model="numpy", _nrt=False)
def _reel_damping(arm_nodes, arm_edges, arm_count, reel_k, edges, pos, vel, stiff, damping, rest, rest_rate, frc,
                  tension, apply, tau):
    """Correct each reel element's Kelvin-Voigt force (eq. 1) from the stretch rate L̇ the tether
    loop used to the material's strain rate L̇ − l̇ (a reel moving the rest length takes its part
    out): the force difference on its nodes; returns the change of the damping power. (The step's
    peak tension keeps the tether loop's value, within d |l̇| of this.)"""
    dp = 0.0
    for r in range(arm_nodes.shape[0]):
        if arm_count[r] <= 0:
            continue
        e = arm_edges[r, reel_k[r]]
        rr = rest_rate[e]
        if rr == 0.0:
            continue
        i, j = edges[e, 0], edges[e, 1]
        rx, ry, rz = pos[j, 0] - pos[i, 0], pos[j, 1] - pos[i, 1], pos[j, 2] - pos[i, 2]
        L = math.sqrt(rx * rx + ry * ry + rz * rz)
        l0 = rest[e]
        if not L > l0:
            continue
        ex, ey, ez = rx / L, ry / L, rz / L
        rate = (vel[j, 0] - vel[i, 0]) * ex + (vel[j, 1] - vel[i, 1]) * ey + (vel[j, 2] - vel[i, 2]) * ez
        k = stiff[e]
        d = element_damping(damping[e], tau, k)
        t_plain = kelvin_voigt_tension(k, d, L, l0, rate)
        t_mat = kelvin_voigt_tension(k, d, L, l0, rate - rr)
        dT = t_mat - t_plain
        frc[i, 0] += dT * ex
        frc[i, 1] += dT * ey
        frc[i, 2] += dT * ez
        frc[j, 0] -= dT * ex
        frc[j, 1] -= dT * ey
        frc[j, 2] -= dT * ez
        el = k * (L - l0)
        dp += (t_mat - el) * (rate - rr) - (t_plain - el) * rate
        if not apply:
            tension[e] = t_mat
    return dp


@njit(cache=True, _nrt=False)
def _book_reel_start(reel_book, r, EA, l1, audit):
    """A step whose reel element is merged or split: its elastic work E(L0, l1) − E(L0, l0) at the
    geometry of the step's start (the element is not the same after the step)."""
    e = int(reel_book[r, 0])
    L0, l0 = reel_book[r, 1], reel_book[r, 2]
    _book_reel_work(reel_book, r, audit, _strain_energy(EA[e], l1, L0) - _strain_energy(EA[e], l0, L0))


@njit(cache=True, _nrt=False)
def _chord_cuts_target(pos, a, b, R, tpos, rad, verts, face_n, face_h, warm_ab, warm_b):
    """Whether segment a-b (nodes; a a robot, whose centre is off the surface) would carry a segment
    contact of its own: its depth δ(s) = rad − dist exceeds, at its nearest point s, the share s δ_b
    of its touching end b's depth that the node contact already carries (the segment pass's
    e(s) = δ(s) − s δ_b, δ_b ≥ 0). ``warm_ab``, ``warm_b``: GJK warm starts of the segment and of b."""
    a0, a1, a2 = _to_body(R, pos[a, 0] - tpos[0], pos[a, 1] - tpos[1], pos[a, 2] - tpos[2])
    b0, b1, b2 = _to_body(R, pos[b, 0] - tpos[0], pos[b, 1] - tpos[1], pos[b, 2] - tpos[2])
    dist, _, _, _, s, _, _, _ = segment_query(a0, a1, a2, b0, b1, b2, verts, face_n, face_h, warm_ab)
    if dist >= rad or s >= 1.0 - 1e-9:
        return False
    dist_b = point_query(b0, b1, b2, verts, face_n, face_h, warm_b)[0]
    return rad - dist - s * max(rad - dist_b, 0.0) > 0.0


@njit(cache=True, fastmath=FASTMATH, error_model="numpy", _nrt=False)
def reel_step(h, prm, pos, vel, node_mass, body_mass, inv_mass, node_host, node_mem, EA, damping, rest, stiff,
              rest_rate, arm_nodes, arm_edges, arm_count, reel_k, reel_stored, arm_length, reel_cmd, reel_nominal,
              audit, reel_book, reel_speed, reel_clutch, service, tquat, R, tpos, verts, face_n, face_h, node_warm,
              seg_warm, seg_clear):
    """One step of every reel: the element at robot r (``arm_edges[r, reel_k[r]]``, from its
    innermost stowed node, which rides at the robot, to the first free one) changes its rest
    length l at the rate the motor, its stall and the clutch allow; the audit books the work.

    With T(l̇) = k (L − l − h l̇) + d (L̇ − l̇) the element's tension after the step at the rate l̇:
    the motor runs at the commanded rate; reeling in, no faster than keeps T ≤ ``max_tension_n``
    (stalled, it holds); the clutch slips (l̇ > 0) whenever T would exceed its setting
    ``reel_clutch[r]`` (at most ``clutch_tension_n``), so that T = that setting exactly. Pay-out stops when the reel is empty, reel-in at ``min_length_m``.
    Then the element is kept within [REEL_MERGE_RATIO, REEL_SPLIT_RATIO] × its nominal length: the
    next node is taken in (momentum conserved, the loss booked) or a stowed one let out on the
    element's line at the robot's velocity (momentum and energy unchanged). A node is not taken in
    while the chord from the robot to the node after it would cut into the target (the line bent
    round an edge next to the robot: the chord's segment contact would start deep, at once): the
    reel holds at the merge length until the line clears. ``tquat``, ``tpos``: the target's
    attitude and position now (``R``: (3, 3) work array); a changed or released element's segment
    clearance is reset."""
    vmax, stall, min_len = prm[P_REEL_VMAX], prm[P_REEL_STALL], prm[P_REEL_MINLEN]
    accel = prm[P_REEL_ACCEL]
    chords = prm[P_TARGET_ON] > 0.0 and prm[P_SEGMENTS] > 0.0  # without segment contact a chord is not sensed
    rad = prm[P_TETHER_R] + prm[P_EDGE_R]
    tau = prm[P_KV_TAU]
    for r in range(arm_nodes.shape[0]):
        M = arm_count[r]
        if M <= 0 or service[r, SV_CUT] != 0.0:  # a cut arm: the reel holds what it has
            continue
        k = reel_k[r]
        e = arm_edges[r, k]
        rb = arm_nodes[r, 0]
        a, b = arm_nodes[r, k], arm_nodes[r, k + 1]
        rx, ry, rz = pos[b, 0] - pos[a, 0], pos[b, 1] - pos[a, 1], pos[b, 2] - pos[a, 2]
        L = math.sqrt(rx * rx + ry * ry + rz * rz)
        Ldot = 0.0
        if L > 0.0:
            Ldot = ((vel[b, 0] - vel[a, 0]) * rx + (vel[b, 1] - vel[a, 1]) * ry + (vel[b, 2] - vel[a, 2]) * rz) / L
        l = rest[e]
        ke = EA[e] / l
        d = element_damping(damping[e], tau, ke)
        clutch = min(reel_clutch[r], prm[P_REEL_CLUTCH])  # the commanded slip setting, at most the hardware's
        u = reel_cmd[r]
        u = vmax if u > vmax else (-vmax if u < -vmax else u)
        du = h * accel
        u_m = reel_speed[r]
        u_m = min(u, u_m + du) if u >= u_m else max(u, u_m - du)  # the motor's rate slews to the command
        ldot = -u_m
        slip = False
        if L > l:
            base = ke * (L - l) + d * Ldot  # T at l̇ = 0
            den = ke * h + d
            if ldot < 0.0:  # reeling in: as fast as the stall tension allows, else hold
                ldot = min(max(ldot, (base - stall) / den), 0.0)
            reel_speed[r] = -ldot  # the motor turns with the drum until the clutch slips
            l_clutch = (base - clutch) / den
            if l_clutch > ldot:
                ldot = l_clutch
                slip = True
        else:
            reel_speed[r] = u_m
        dl = h * ldot
        if dl > 0.0:
            dl = min(dl, reel_stored[r])
        elif dl < 0.0:
            dl = max(dl, min(0.0, min_len - arm_length[r]))
        l_nom = reel_nominal[r]
        held = False  # the next node's merge would cut the target: hold at the merge length
        if l + dl < REEL_MERGE_RATIO * l_nom and k + 1 < M and chords:
            quat_to_matrix(tquat, R)
            held = _chord_cuts_target(pos, rb, arm_nodes[r, k + 2], R, tpos, rad, verts, face_n, face_h,
                                      seg_warm[arm_edges[r, k + 1]], node_warm[arm_nodes[r, k + 2]])
            if held:
                dl = max(dl, min(0.0, REEL_MERGE_RATIO * l_nom - l))
        l1 = l + dl
        k1 = EA[e] / l1
        d1 = element_damping(damping[e], tau, k1)  # the tether loop's d after the step
        # work done on the tether: the damping force's through the reel, −T_d dl (the tether loop
        # books d (L̇ − l̇)² as heat) now; the elastic part once the step is done (_book_reel_end)
        w = 0.0
        t_el = 0.0
        if L > l1:
            t_el = k1 * (L - l1)
            w = -(kelvin_voigt_tension(k1, d1, L, l1, Ldot - dl / h) - t_el) * dl
        reel_book[r, 0], reel_book[r, 1], reel_book[r, 2], reel_book[r, 3] = e, L, l, t_el
        reel_book[r, 4] = 1.0 if slip else 0.0
        reel_book[r, 5] = t_el - w / dl if dl != 0.0 else (kelvin_voigt_tension(k1, d1, L, l1, Ldot) if L > l1 else 0.0)
        if slip:
            audit[A_DISS_CLUTCH] -= w
        else:
            audit[A_WORK_REEL] += w
        rest[e] = l1
        stiff[e] = k1
        rest_rate[e] = dl / h
        reel_stored[r] -= dl
        arm_length[r] += dl
        if l1 < REEL_MERGE_RATIO * l_nom and k + 1 < M and not held:
            # the reel takes in node n = P[k+1]: it joins the robot (momentum kept), the next element
            # becomes the reel's with the two rest lengths
            n, e2, c = arm_nodes[r, k + 1], arm_edges[r, k + 1], arm_nodes[r, k + 2]
            before = (_composite_ke(vel, body_mass, rb) + _composite_ke(vel, body_mass, n)
                      + _element_energy(EA[e], l1, pos, a, n) + _element_energy(EA[e2], rest[e2], pos, n, c))
            m1 = body_mass[rb] + body_mass[n]
            for ax in range(3):
                v = (body_mass[rb] * vel[rb, ax] + body_mass[n] * vel[n, ax]) / m1
                vel[rb, ax] = v
                pos[n, ax] = pos[rb, ax]
            body_mass[rb] = m1
            inv_mass[rb] = 1.0 / m1
            body_mass[n] = 0.0
            inv_mass[n] = 0.0
            node_host[n] = rb
            node_mem[n] = 0.0
            for q in range(1, k + 2):
                s_ = arm_nodes[r, q]
                for ax in range(3):
                    vel[s_, ax] = vel[rb, ax]
            rest[e2] += l1
            stiff[e2] = EA[e2] / rest[e2]
            seg_clear[e2] = 0.0  # its line now starts at the robot: the clearance found before is void
            rest[e] = np.inf
            stiff[e] = 0.0
            rest_rate[e] = 0.0
            reel_k[r] = k + 1
            after = _composite_ke(vel, body_mass, rb) + _element_energy(EA[e2], rest[e2], pos, rb, c)
            audit[A_DISS_REEL] += before - after
            _book_reel_start(reel_book, r, EA, l1, audit)
        elif l1 > REEL_SPLIT_RATIO * l_nom and k >= 1:
            # the reel lets out its innermost stowed node a = P[k] on the element's line, one nominal
            # length from the free end: both parts keep the element's strain
            e0_ = arm_edges[r, k - 1]
            frac = (l1 - l_nom) / l1
            before = _composite_ke(vel, body_mass, rb) + _element_energy(EA[e], l1, pos, rb, b)
            for ax in range(3):
                pos[a, ax] = pos[rb, ax] + frac * (pos[b, ax] - pos[rb, ax])
                vel[a, ax] = vel[rb, ax]
            m_a = node_mass[a]
            body_mass[rb] -= m_a
            inv_mass[rb] = 1.0 / body_mass[rb]
            body_mass[a] = m_a
            inv_mass[a] = 1.0 / m_a
            node_host[a] = -1
            node_mem[a] = -1.0  # let out: a contact it starts in is the re-meshing's (the contact pass)
            rest[e] = l_nom
            stiff[e] = EA[e] / l_nom
            rest_rate[e] = 0.0
            rest[e0_] = l1 - l_nom
            stiff[e0_] = EA[e0_] / rest[e0_]
            seg_clear[e0_] = 0.0  # off the reel: no clearance known
            reel_k[r] = k - 1
            after = (_composite_ke(vel, body_mass, rb) + _composite_ke(vel, body_mass, a)
                     + _element_energy(EA[e], l_nom, pos, a, b) + _element_energy(EA[e0_], rest[e0_], pos, rb, a))
            audit[A_DISS_REEL] += before - after
            _book_reel_start(reel_book, r, EA, l1, audit)


@njit(cache=True, fastmath=FASTMATH, error_model="numpy", _nrt=False)
def advance(n_steps, t0, prm, pos, vel, inv_mass, node_mass, node_K, node_radius, drag_area, robot_nodes, node_robot,
            node_inv_inertia, node_omega,
            thrust, edges, EA, damping, rest, tension, seg_K,
            tpos, tvel, tquat, tomega, inertia, inv_inertia, verts, face_n, face_h,
            node_mem, node_depth, node_warm, seg_mem, seg_depth, seg_warm, seg_clear,
            grip_on, grip_anchor, grip_normal, grip_free_at, audit, peaks, events, ecount,
            frc, tload, R, node_dist, fdrag, node_sep, node_face, node_cluster, contact_flag, stiff, face_nw, face_hw,
            x_win, v_win, node_geo, cbuf, node_tq, Iw, vt_w, wt_w, wrel, wb, node_host, rest_rate, arm_nodes,
            arm_edges, arm_count, reel_k, reel_stored, arm_length, reel_cmd, grip_cmd, reel_nominal, node_mass0, reel_book, reel_speed, reel_clutch,
            grip_slow, service, roll_warm, edge_robot, break_load, bar, sc_pairs, sc_rows, sc_node, sc_elem,
            sc_order, sc_info):
    """Run ``n_steps`` symplectic-Euler substeps from time ``t0``; returns the new time.

    Per step: forces at (x, v); v ← v + h a; x ← x + h v (nodes and the target's CoM, HCW terms
    added to every body); Euler's equations and quaternion kinematics for the target. Returns a
    negative node index − 1 if a position became non-finite (the caller raises).

    ``n_steps = 0`` only evaluates the forces at the current state with nothing remembered (contact
    memory, grips, events, audit, drag) and the contact depths written: the energy audit's
    evaluation at output instants. The forces are written inline in the substep loop, not called:
    a call with this many arrays costs ~180 reference-count operations per step (about 1 µs, as
    much as the whole tether), which a single function never pays.

    ``inv_mass`` and ``node_mass`` are the state's (a robot moves with what its reel holds; a
    stowed node, ``node_host`` ≥ 0, rides at its robot: its forces go to the robot, it is not
    integrated, and after the step it is put back at the robot); ``node_mass0`` the nodes' own."""
    apply = n_steps > 0
    reels_on = prm[P_REELS_ON] > 0.0
    h = prm[P_DT] if apply else 0.0  # evaluation mode books nothing (audit increments are h × power)
    n_mean = prm[P_N]
    N = pos.shape[0]
    E = edges.shape[0]
    t_mass = prm[P_T_MASS]
    target_on = prm[P_TARGET_ON] > 0.0
    t = t0
    drag_on = prm[P_RHO] > 0.0
    drag_every = max(1, int(prm[P_DRAG_EVERY]))
    tau = prm[P_KV_TAU]  # material damping: d = τ k (element_damping)
    if not drag_on:
        for i in range(N):
            fdrag[i, 0] = 0.0
            fdrag[i, 1] = 0.0
            fdrag[i, 2] = 0.0
    for e in range(edges.shape[0]):  # k = EA / l0 (eq. 2); rest lengths are fixed within a call
        stiff[e] = EA[e] / rest[e]
    # a payload's bars are the last elements (model.compile_model): elements [E_cord, E) are bars
    E_cord = E
    while E_cord > 0 and bar[E_cord - 1] != 0:
        E_cord -= 1
    breakable = False  # any element that can break (tether.breakage; inf: never)
    for e in range(E):
        if break_load[e] < np.inf:
            breakable = True
            break
    breakable = breakable and apply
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
        if apply and reels_on:  # the reels move the rest length at the robots first
            reel_step(h, prm, pos, vel, node_mass0, node_mass, inv_mass, node_host, node_mem, EA, damping, rest,
                      stiff, rest_rate, arm_nodes, arm_edges, arm_count, reel_k, reel_stored, arm_length, reel_cmd,
                      reel_nominal, audit, reel_book, reel_speed, reel_clutch, service, tquat, R, tpos, verts, face_n,
                      face_h, node_warm, seg_warm, seg_clear)
        relative_rate_lvlh(tquat, tomega, n_mean, R, wb, wrel)  # R, and ω_rel in body and LVLH axes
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
        # the element most over its breaking load (if any) breaks after the loop: one break a step,
        # the unloading then travels from it at the wave speed
        brk_e, brk_T, brk_over = -1, 0.0, 0.0
        brk_i = brk_j = 0
        brk_x = brk_y = brk_z = brk_k = brk_s = brk_r = 0.0
        for e in range(E):
            l0 = rest[e]
            if l0 == np.inf:  # gone (broken, let go, or between two nodes stowed on a reel): no force, no reach
                if not apply:
                    tension[e] = 0.0
                continue
            i, j = edges[e, 0], edges[e, 1]
            rx, ry, rz = pos[j, 0] - pos[i, 0], pos[j, 1] - pos[i, 1], pos[j, 2] - pos[i, 2]
            L = math.sqrt(rx * rx + ry * ry + rz * rz)
            if L > lmax:
                lmax = L
            T = 0.0
            is_bar = e >= E_cord
            if L > l0 or is_bar:  # (a payload's bar, bar[e] = 1, pushes too)
                inv_l = 1.0 / L
                ex, ey, ez = rx * inv_l, ry * inv_l, rz * inv_l
                rate = (vel[j, 0] - vel[i, 0]) * ex + (vel[j, 1] - vel[i, 1]) * ey + (vel[j, 2] - vel[i, 2]) * ez
                k = stiff[e]
                if is_bar:  # --- payload bar: Kelvin-Voigt in tension and compression, its own d
                    T = k * (L - l0) + damping[e] * rate
                else:
                    T = kelvin_voigt_tension(k, element_damping(damping[e], tau, k), L, l0, rate)
                if breakable and T > break_load[e] and T - break_load[e] > brk_over:
                    brk_e, brk_T, brk_over, brk_i, brk_j = e, T, T - break_load[e], i, j
                    brk_x, brk_y, brk_z, brk_k, brk_s, brk_r = ex, ey, ez, k, L - l0, rate
                d_tether += (T - k * (L - l0)) * rate
                frc[i, 0] += T * ex
                frc[i, 1] += T * ey
                frc[i, 2] += T * ez
                frc[j, 0] -= T * ex
                frc[j, 1] -= T * ey
                frc[j, 2] -= T * ez
                if T > peak_t and not is_bar:
                    peak_t = T
            if not apply:  # tensions are output, refreshed by the evaluation at each sample
                tension[e] = T
        if brk_e >= 0:  # it breaks: its force is taken back, its strain energy is lost
            for a_, f_ in ((brk_i, brk_T), (brk_j, -brk_T)):
                frc[a_, 0] -= f_ * brk_x
                frc[a_, 1] -= f_ * brk_y
                frc[a_, 2] -= f_ * brk_z
            d_tether -= (brk_T - brk_k * brk_s) * brk_r
            audit[A_DISS_BREAK] += 0.5 * brk_k * brk_s * brk_s
            _record_event(events, ecount, t, EV_BREAK, brk_e, brk_T)
            rest[brk_e] = np.inf
            stiff[brk_e] = 0.0
            rest_rate[brk_e] = 0.0
            rr_ = edge_robot[brk_e]
            if rr_ >= 0:  # its robot's arm is cut: the reel stops, its pending booking with it
                service[rr_, SV_CUT] = 1.0
                if int(reel_book[rr_, 0]) == brk_e:
                    reel_book[rr_, 0] = -1.0
        if reels_on:  # the reel elements' damping acts on the material's strain rate L̇ − l̇
            d_tether += _reel_damping(arm_nodes, arm_edges, arm_count, reel_k, edges, pos, vel, stiff, damping,
                                      rest, rest_rate, frc, tension, apply, tau)
        audit[A_DISS_TETHER] += h * d_tether
        if apply and peak_t > peaks[K_TENSION]:
            peaks[K_TENSION] = peak_t
        # --- thrust (before contact: friction resolves against every other force of the step) ---
        for r in range(robot_nodes.shape[0]):
            n = robot_nodes[r]
            frc[n, 0] += thrust[r, 0]
            frc[n, 1] += thrust[r, 1]
            frc[n, 2] += thrust[r, 2]
        if reels_on:  # the innermost stowed node carries the reel's element: its force acts on the robot
            for r in range(robot_nodes.shape[0]):
                kr = reel_k[r]
                if kr > 0:
                    sn, rb = arm_nodes[r, kr], arm_nodes[r, 0]
                    for a in range(3):
                        frc[rb, a] += frc[sn, a]
                        frc[sn, a] = 0.0
        # --- contact with the target, eqs. 4-9 ----------------------------------------------------
        # skipped while every node is farther than the target's bounding sphere + the largest node
        # radius + half the longest element (then no node, robot or segment can touch); the pass after
        # contact ends still runs once, to clear the contact memories
        reach = prm[P_T_RADIUS] + prm[P_RMAX] + 0.5 * lmax
        near = min_d2 <= reach * reach
        nc = 0
        if prm[P_TARGET_ON] > 0.0 and (near or not apply or contact_flag[0] != 0):
            if apply:
                contact_flag[0] = 1 if near else 0
            w_switch = 0.0
            peak_pen = 0.0
            peak_fr = 0.0  # robots' spheres
            peak_ft = 0.0  # tether nodes and segments
            bound = prm[P_T_RADIUS]
            inv_mt = 1.0 / prm[P_T_MASS]
            law = contact_law(prm)
            # face planes in LVLH (n_w = R n_b, h_w = h + n_w · x_t): node tests need no rotation
            for f in range(face_h.shape[0]):
                for a in range(3):
                    face_nw[f, a] = R[a, 0] * face_n[f, 0] + R[a, 1] * face_n[f, 1] + R[a, 2] * face_n[f, 2]
                face_hw[f] = face_h[f] + face_nw[f, 0] * tpos[0] + face_nw[f, 1] * tpos[1] + face_nw[f, 2] * tpos[2]
            # the target's load from the normal forces, in locals (array += in the loops below would be
            # a store and a load per term); written back before the grippers, the sums in the same order
            tl0, tl1, tl2, tl3, tl4, tl5 = tload[0], tload[1], tload[2], tload[3], tload[4], tload[5]
            # nodes (tether nodes and robot spheres): normal force now, friction after every force is in
            for i in range(N):
                if apply and node_host[i] >= 0:  # stowed: its robot's sphere touches; a step reads no other entry
                    node_depth[i] = 0.0
                    continue
                dx, dy, dz = pos[i, 0] - tpos[0], pos[i, 1] - tpos[1], pos[i, 2] - tpos[2]
                rad = node_radius[i] + prm[P_EDGE_R]  # the core inflated by the edge radius is the body
                node_depth[i] = 0.0
                node_geo[i, 0] = np.inf
                d2 = dx * dx + dy * dy + dz * dz
                node_dist[i] = d2  # squared distance from the target's centre, for the segment broad phase
                node_sep[i] = np.inf
                if d2 > (bound + rad) ** 2 or node_host[i] >= 0:  # broad phase: bounding sphere; stowed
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
                    bx, by, bz = _to_body(R, dx, dy, dz)  # p_b = Rᵀ (x − x_t)
                    dist, nbx, nby, nbz, cbx, cby, cbz = point_query(bx, by, bz, verts, face_n, face_h, node_warm[i])
                    nx = R[0, 0] * nbx + R[0, 1] * nby + R[0, 2] * nbz
                    ny = R[1, 0] * nbx + R[1, 1] * nby + R[1, 2] * nbz
                    nz = R[2, 0] * nbx + R[2, 1] * nby + R[2, 2] * nbz
                node_geo[i, 0] = dist
                node_geo[i, 1] = nx
                node_geo[i, 2] = ny
                node_geo[i, 3] = nz
                delta = rad - dist
                if delta <= 0.0:
                    node_mem[i] = 0.0
                    continue
                node_depth[i] = delta
                if apply:  # a contact: its row, filled by the force pass below
                    cbuf[nc, CB_I] = i
                    nc += 1
            # forces of the touching nodes, in node order: a loop of its own, without the geometry's
            # branches, overlaps the square roots and divisions of consecutive contacts
            n_touch = nc
            nc = 0
            for c in range(n_touch):
                i = int(cbuf[c, CB_I])
                dx, dy, dz = pos[i, 0] - tpos[0], pos[i, 1] - tpos[1], pos[i, 2] - tpos[2]
                nx, ny, nz = node_geo[i, 1], node_geo[i, 2], node_geo[i, 3]
                delta = node_depth[i]
                # a tether node is a point mass: its contact acts at the node; a robot touches at its
                # surface, ρ = its radius below its centre, where its spin moves the point too
                r_id = node_robot[i]
                rho = node_radius[i] if r_id >= 0 else 0.0
                px, py, pz = pos[i, 0] - rho * nx, pos[i, 1] - rho * ny, pos[i, 2] - rho * nz
                svx, svy, svz = _target_point_velocity(tpos, tvel, wrel, px, py, pz)
                rvx, rvy, rvz = vel[i, 0] - svx, vel[i, 1] - svy, vel[i, 2] - svz
                if node_mem[i] == 0.0:  # a new episode: its potential appears at once
                    w_switch += hertz_potential(node_K[i], prm[P_EXP], delta)
                elif node_mem[i] < 0.0:  # let out by its reel this step into the target: the re-meshing
                    audit[A_DISS_REEL] -= hertz_potential(node_K[i], prm[P_EXP], delta)  # put it there
                    node_mem[i] = 0.0
                im_n = inv_mass[i] + inv_mt
                rate = -(rvx * nx + rvy * ny + rvz * nz)
                fn, fd, node_mem[i] = _normal_force(law, node_K[i], delta, rate, node_mem[i], im_n, h)
                frc[i, 0] += fn * nx
                frc[i, 1] += fn * ny
                frc[i, 2] += fn * nz
                # a gripper closes in an episode whose impact speed δ̇⁻ = 1/node_mem is below
                # grip_max_speed, once the robot's speed relative to the surface is too; or once the
                # robot has stayed in contact slower than that for grip_settle_s (it came to rest on
                # the surface, sliding or rolling, after a faster landing)
                slow_now = False
                if r_id >= 0 and prm[P_GRIP_ON] > 0.0 and grip_on[r_id] == 0:
                    slow_now = math.sqrt(rvx * rvx + rvy * rvy + rvz * rvz) < prm[P_GRIP_VMAX]
                    if slow_now:
                        if t - grip_slow[r_id, 1] > 1.5 * h:  # a new stretch of slow contact
                            grip_slow[r_id, 0] = t
                        grip_slow[r_id, 1] = t
                if (slow_now and grip_cmd[r_id] != 0 and t >= grip_free_at[r_id]
                        and (node_mem[i] * prm[P_GRIP_VMAX] > 1.0 or t - grip_slow[r_id, 0] >= prm[P_GRIP_SETTLE])):
                    # the gripper closes: its mount is anchored at the robot's centre, along this normal
                    grip_on[r_id] = 1
                    for a in range(3):  # body frame: Rᵀ (x − x_t), Rᵀ n
                        grip_anchor[r_id, a] = R[0, a] * dx + R[1, a] * dy + R[2, a] * dz
                        grip_normal[r_id, a] = R[0, a] * nx + R[1, a] * ny + R[2, a] * nz
                    _record_event(events, ecount, t, EV_GRIP, r_id, math.sqrt(rvx * rvx + rvy * rvy + rvz * rvz))
                a0, a1, a2, a3, a4, a5 = _target_load(tpos, px, py, pz, -fn * nx, -fn * ny, -fn * nz)
                tl0 += a0
                tl1 += a1
                tl2 += a2
                tl3 += a3
                tl4 += a4
                tl5 += a5
                if rho > 0.0:  # a sphere's surface point: 1/m + ρ²/I tangentially, and its spin ω × (−ρ n̂)
                    im_n += rho * rho * node_inv_inertia[i]
                    rvx += rho * (node_omega[i, 2] * ny - node_omega[i, 1] * nz)
                    rvy += rho * (node_omega[i, 0] * nz - node_omega[i, 2] * nx)
                    rvz += rho * (node_omega[i, 1] * nx - node_omega[i, 0] * ny)
                _record_contact(cbuf, nc, i, -1, 0.0, nx, ny, nz, px, py, pz, fn, im_n, rho, fd, rate, 1.0, 0.0, 0.0,
                                rvx, rvy, rvz)
                if r_id >= 0 and service[r_id, SV_ROLLING] != 0.0:  # a rolling shell: no friction
                    cbuf[nc, CB_ROLL] = 1.0
                nc += 1
                peak_pen = max(peak_pen, delta)
                if r_id >= 0:
                    peak_fr = max(peak_fr, fn)
                else:
                    peak_ft = max(peak_ft, fn)
            nc_nodes = nc  # node contacts are rows [0, nc_nodes), in node order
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
                    if e >= E_cord:  # a payload's bar is not a cord: no segment contact
                        seg_mem[e] = 0.0
                        seg_depth[e] = 0.0
                        continue
                    if node_host[i] >= 0 or node_host[j] >= 0:
                        if node_host[i] >= 0 and node_host[j] >= 0:  # on a reel
                            seg_mem[e] = 0.0
                            seg_depth[e] = 0.0
                            continue
                        # the reel's element: its stowed end is the robot's centre, and acts on the robot
                        i = node_host[i] if node_host[i] >= 0 else i
                        j = node_host[j] if node_host[j] >= 0 else j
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
                    # both ends inside the core, under the same nearest face: δ(s) = rad + min_f (h_f −
                    # n_f·x(s)) is that face's linear function all along (every other face's lies above
                    # it at both ends), so e ≡ 0 and the node contacts act alone. Under different
                    # faces the segment cuts through an edge region and e > 0 between its ends: the
                    # full query below (skipping it would start that episode at a depth once an end
                    # comes out). One end inside whose (unique) nearest face the segment leaves: the
                    # depth along the segment peaks at that end, again a node contact
                    sa, sb = node_sep[i], node_sep[j]
                    if sa <= 0.0 and sb <= 0.0:
                        if node_face[i] >= 0 and node_face[i] == node_face[j]:
                            seg_mem[e] = 0.0
                            continue
                    elif ((sa <= 0.0 and _leaves_face(face_nw, node_face[i], pos, i, j))
                            or (sb <= 0.0 and _leaves_face(face_nw, node_face[j], pos, j, i))):
                        seg_mem[e] = 0.0
                        continue
                    # both ends touching the same face, each closest to a point of it (their normal is
                    # the face's): the whole segment projects onto that convex face, its depth is linear
                    # in s and e = 0, so no query is needed (a net lying on a face)
                    fi = node_face[i]
                    if (sa > 0.0 and sb > 0.0 and fi >= 0 and node_face[j] == fi
                            and rad - node_geo[i, 0] > 0.0 and rad - node_geo[j, 0] > 0.0):
                        ci = (node_geo[i, 1] * face_nw[fi, 0] + node_geo[i, 2] * face_nw[fi, 1]
                              + node_geo[i, 3] * face_nw[fi, 2])
                        cj = (node_geo[j, 1] * face_nw[fi, 0] + node_geo[j, 2] * face_nw[fi, 1]
                              + node_geo[j, 3] * face_nw[fi, 2])
                        if ci > 1.0 - 1e-12 and cj > 1.0 - 1e-12:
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
                    if rest[e] == np.inf:  # broken or let go: no segment joins its ends (an episode ended above)
                        seg_mem[e] = 0.0
                        continue
                    ax, ay, az = pos[i, 0] - tpos[0], pos[i, 1] - tpos[1], pos[i, 2] - tpos[2]
                    bx_, by_, bz_ = pos[j, 0] - tpos[0], pos[j, 1] - tpos[1], pos[j, 2] - tpos[2]
                    a0, a1, a2 = _to_body(R, ax, ay, az)
                    b0, b1, b2 = _to_body(R, bx_, by_, bz_)
                    if sa <= 0.0 and sb <= 0.0:
                        # both ends inside the core (under different faces): so is the segment, and
                        # its own depth is the exact LP below; no distance query (s = 0 sends it there)
                        s, delta, dist, nbx, nby, nbz = 0.0, rad - sa, sa, 0.0, 0.0, 0.0
                    else:
                        # broad phase: the segment's bounding sphere against the target's
                        mx, my, mz = 0.5 * (ax + bx_), 0.5 * (ay + by_), 0.5 * (az + bz_)
                        hx, hy, hz = 0.5 * (bx_ - ax), 0.5 * (by_ - ay), 0.5 * (bz_ - az)
                        half = math.sqrt(hx * hx + hy * hy + hz * hz)
                        if mx * mx + my * my + mz * mz > (bound + rad + half) ** 2:
                            seg_mem[e] = 0.0
                            continue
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
                        if delta <= 0.0:
                            seg_mem[e] = 0.0
                            continue
                    # counted once: the segment carries only the depth its end nodes do not,
                    # e(s) = δ(s) − (1 − s) δ_i − s δ_j, the nodes' depths taken at the segment's radius
                    # and clamped at 0. Unclamped, e ≥ 0 (δ is concave along a segment on a convex
                    # body) and e = 0 lying on a face. Its maximum is δ's only where neither end
                    # touches; otherwise the ends' depths tilt it, so that δ peaking at an end (a
                    # node sunk under one face, the segment crossing an edge region to another)
                    # still leaves e > 0 between: e is searched for unless it falls from a touching end
                    gi, gj = rad - node_geo[i, 0], rad - node_geo[j, 0]
                    di, dj = max(gi, 0.0), max(gj, 0.0)
                    interior = 1e-9 < s < 1.0 - 1e-9
                    extra = delta - (1.0 - s) * di - s * dj
                    refined = False
                    if (di > 0.0 or dj > 0.0) and (not interior or extra > 0.0 or gi < 0.0 or gj < 0.0):
                        # e is concave with e = 0 at a touching end: if it does not rise from there
                        # (e' = −n·(x_j − x_i) − (δ_j − δ_i), n that node's normal) it is ≤ 0 everywhere,
                        # the usual case of a segment on a face lifting off at one end: no search
                        dxj = pos[j, 0] - pos[i, 0]
                        dyj = pos[j, 1] - pos[i, 1]
                        dzj = pos[j, 2] - pos[i, 2]
                        flat = (di > 0.0 and -(node_geo[i, 1] * dxj + node_geo[i, 2] * dyj + node_geo[i, 3] * dzj)
                                - (dj - di) <= 0.0)
                        flat = flat or (dj > 0.0 and -(node_geo[j, 1] * dxj + node_geo[j, 2] * dyj
                                                       + node_geo[j, 3] * dzj) - (dj - di) >= 0.0)
                        if flat:
                            extra = 0.0
                        else:
                            # e(s) = rad − δ_i + min_f (α_f − s (β_f + δ_j − δ_i)) − (depth below the planes
                            # outside the core): the face planes bound it from above, so their exact LP
                            # maximiser is e's wherever it lies inside the core (a segment sunk through
                            # an edge region); outside, the golden-section search on the GJK distance
                            cs = dj - di
                            # the LP's −max_s min_f (α_f − s (β_f + cs)), its maximiser and face
                            neg_max, pnx, pny, pnz, sp, _, _, _ = _segment_planes((a0, a1, a2), (b0, b1, b2),
                                                                                  face_n, face_h, cs)
                            if sp * cs - neg_max >= 0.0:  # the plane depth there ≥ 0: inside the core
                                s, extra, dist, nbx, nby, nbz = (sp, rad - di - neg_max, neg_max - sp * cs,
                                                                 pnx, pny, pnz)
                            else:
                                s, extra, dist, nbx, nby, nbz = _extra_depth_peak(a0, a1, a2, b0, b1, b2, rad, di,
                                                                                  dj, verts, face_n, face_h,
                                                                                  seg_warm[e])
                                refined = True
                    # an end point is a node contact; the segment acts only between its nodes
                    if extra <= 0.0 or s <= 1e-9 or s >= 1.0 - 1e-9:
                        seg_mem[e] = 0.0
                        continue
                    seg_depth[e] = extra
                    if not apply:
                        continue
                    grad = 1.0
                    if dist < 0.0 and not refined:  # deepest point on an edge: the depth's true gradient
                        nbx, nby, nbz, grad = segment_depth_gradient(a0, a1, a2, b0, b1, b2, s, face_n, face_h,
                                                                      nbx, nby, nbz, dj - di)
                    nx = R[0, 0] * nbx + R[0, 1] * nby + R[0, 2] * nbz
                    ny = R[1, 0] * nbx + R[1, 1] * nby + R[1, 2] * nbz
                    nz = R[2, 0] * nbx + R[2, 1] * nby + R[2, 2] * nbz
                    qx = (1.0 - s) * pos[i, 0] + s * pos[j, 0]
                    qy = (1.0 - s) * pos[i, 1] + s * pos[j, 1]
                    qz = (1.0 - s) * pos[i, 2] + s * pos[j, 2]
                    svx, svy, svz = _target_point_velocity(tpos, tvel, wrel, qx, qy, qz)
                    pvx = (1.0 - s) * vel[i, 0] + s * vel[j, 0] - svx
                    pvy = (1.0 - s) * vel[i, 1] + s * vel[j, 1] - svy
                    pvz = (1.0 - s) * vel[i, 2] + s * vel[j, 2] - svz
                    # ė = δ̇(s) − (1 − s) δ̇_i − s δ̇_j, each δ̇ = −n·(v − v_surface)
                    rate = -grad * (pvx * nx + pvy * ny + pvz * nz)
                    if di > 0.0:
                        rate -= (1.0 - s) * _normal_speed(node_geo, i, pos, vel, tpos, tvel, wrel)
                    if dj > 0.0:
                        rate -= s * _normal_speed(node_geo, j, pos, vel, tpos, tvel, wrel)
                    # e's generalised inverse mass Σ |∂e/∂x_k|² / m_k (the implicit damping's) and the
                    # friction's at the segment's point
                    inv_m_eff = (1.0 - s) ** 2 * inv_mass[i] + s * s * inv_mass[j] + inv_mt
                    ji = _jacobian_sq(grad * nx, grad * ny, grad * nz, node_geo, i, di > 0.0)
                    jj = _jacobian_sq(grad * nx, grad * ny, grad * nz, node_geo, j, dj > 0.0)
                    im_e = (1.0 - s) ** 2 * ji * inv_mass[i] + s * s * jj * inv_mass[j] + grad * grad * inv_mt
                    if seg_mem[e] == 0.0:  # a new episode: its potential appears at once
                        w_switch += hertz_potential(seg_K[e], prm[P_EXP], extra)
                    else:  # it goes on: undo the booking of its end above
                        w_switch += hertz_potential(seg_K[e], prm[P_EXP], prev_depth)
                    fn, fd, seg_mem[e] = _normal_force(law, seg_K[e], extra, rate, seg_mem[e], im_e, h)
                    # −∂U/∂x of U(e): g n at the segment's point, −n_i, −n_j at its (touching) end nodes
                    fx, fy, fz = fn * grad * nx, fn * grad * ny, fn * grad * nz
                    frc[i, 0] += (1.0 - s) * fx
                    frc[i, 1] += (1.0 - s) * fy
                    frc[i, 2] += (1.0 - s) * fz
                    frc[j, 0] += s * fx
                    frc[j, 1] += s * fy
                    frc[j, 2] += s * fz
                    a0, a1, a2, a3, a4, a5 = _target_load(tpos, qx, qy, qz, -fx, -fy, -fz)
                    tl0 += a0
                    tl1 += a1
                    tl2 += a2
                    tl3 += a3
                    tl4 += a4
                    tl5 += a5
                    for side in range(2):  # −n_k f_k on a touching end node k, f_k on the target there
                        kn = i if side == 0 else j
                        fk = -(1.0 - s) * fn if side == 0 else -s * fn
                        if (di if side == 0 else dj) > 0.0:
                            fx, fy, fz = fk * node_geo[kn, 1], fk * node_geo[kn, 2], fk * node_geo[kn, 3]
                            frc[kn, 0] += fx
                            frc[kn, 1] += fy
                            frc[kn, 2] += fz
                            a0, a1, a2, a3, a4, a5 = _target_load(tpos, pos[kn, 0], pos[kn, 1], pos[kn, 2], -fx, -fy,
                                                                  -fz)
                            tl0 += a0
                            tl1 += a1
                            tl2 += a2
                            tl3 += a3
                            tl4 += a4
                            tl5 += a5
                    _record_contact(cbuf, nc, i, j, s, nx, ny, nz, qx, qy, qz, fn, inv_m_eff, 0.0, fd, rate, grad,
                                    1.0 if di > 0.0 else 0.0, 1.0 if dj > 0.0 else 0.0, pvx, pvy, pvz)
                    nc += 1
                    peak_pen = max(peak_pen, extra)
                    peak_ft = max(peak_ft, fn)
            tload[0], tload[1], tload[2], tload[3], tload[4], tload[5] = tl0, tl1, tl2, tl3, tl4, tl5
            # grippers: the mount (robot centre to its body-fixed anchor) pulls the robot back along the
            # anchor's normal (tension only: pushing is the contact's job) and holds it tangentially
            if apply and prm[P_GRIP_ON] > 0.0:
                kg, cg = prm[P_GRIP_K], prm[P_GRIP_C]
                for r in range(robot_nodes.shape[0]):
                    if grip_on[r] == 0:
                        continue
                    n = robot_nodes[r]
                    if grip_cmd[r] == 0:  # commanded open: the mount lets go, its stored energy is lost
                        _, _, _, e_t2, e_n, _ = _grip_mount(r, n, kg, 0.0, grip_anchor, grip_normal, R, pos, vel,
                                                            tpos, tvel, wrel, service)
                        grip_on[r] = 0
                        _stop_roll(service, r)
                        audit[A_DISS_GRIP] += 0.5 * kg * (e_t2 + max(e_n, 0.0) ** 2)
                        _record_event(events, ecount, t, EV_OPEN, r, 0.0)
                        continue
                    if service[r, SV_ROLLING] != 0.0:  # its anchor rolls toward the goal; the drive's work booked
                        _, _, _, e_t2, e_n, _ = _grip_mount(r, n, kg, 0.0, grip_anchor, grip_normal, R, pos, vel,
                                                            tpos, tvel, wrel, service)
                        u0 = e_t2 + max(e_n, 0.0) ** 2
                        roll_anchor(r, h * prm[P_ROLL_SPEED], h, service, grip_anchor, grip_normal, verts,
                                    face_n, face_h, roll_warm)
                        sx_, sy_, sz_, e_t2, e_n, _ = _grip_mount(r, n, kg, 0.0, grip_anchor, grip_normal, R, pos,
                                                                  vel, tpos, tvel, wrel, service)
                        audit[A_WORK_ROLL] += 0.5 * kg * (e_t2 + max(e_n, 0.0) ** 2 - u0)
                    fx, fy, fz, e_t2, e_n, p_d = _grip_mount(r, n, kg, cg, grip_anchor, grip_normal, R, pos, vel,
                                                             tpos, tvel, wrel, service)
                    if service[r, SV_ROLLING] != 0.0:  # and the damper's force through the moving anchor, h f_d · v_a
                        va0, va1, va2 = service[r, SV_VX], service[r, SV_VY], service[r, SV_VZ]
                        audit[A_WORK_ROLL] += h * ((fx - sx_) * (R[0, 0] * va0 + R[0, 1] * va1 + R[0, 2] * va2)
                                                   + (fy - sy_) * (R[1, 0] * va0 + R[1, 1] * va1 + R[1, 2] * va2)
                                                   + (fz - sz_) * (R[2, 0] * va0 + R[2, 1] * va1 + R[2, 2] * va2))
                    f_mount = math.sqrt(fx * fx + fy * fy + fz * fz)
                    if f_mount > prm[P_GRIP_STRENGTH]:
                        grip_on[r] = 0
                        _stop_roll(service, r)
                        # the mount's stored energy is lost when the gripper tears free
                        audit[A_DISS_GRIP] += 0.5 * kg * (e_t2 + max(e_n, 0.0) ** 2)
                        grip_free_at[r] = t + prm[P_GRIP_RETRY]
                        _record_event(events, ecount, t, EV_RELEASE, r, f_mount)
                        continue
                    frc[n, 0] += fx
                    frc[n, 1] += fy
                    frc[n, 2] += fz
                    audit[A_DISS_GRIP] += h * p_d
                    _apply_to_target(tload, tpos, pos[n, 0], pos[n, 1], pos[n, 2], -fx, -fy, -fz)
            for c in range(nc_nodes, nc):  # node contacts at a segment contact's ends share a node
                for side in range(2):
                    _mark_shared(cbuf, nc_nodes, int(cbuf[c, CB_I]) if side == 0 else int(cbuf[c, CB_J]))
            if nc > 0 and prm[P_MU_S] > 0.0:
                # LVLH inverse inertia R I⁻¹ Rᵀ of the target, for the friction's trial spin
                for a in range(3):
                    for b in range(3):
                        acc = 0.0
                        for k1 in range(3):
                            for k2 in range(3):
                                acc += R[a, k1] * inv_inertia[k1, k2] * R[b, k2]
                        Iw[a, b] = acc
                # (robots' node_tq is zero here: cleared after every step)
                friction_solve(cbuf, nc, law, frc, node_tq, tload, pos, vel, node_omega, inv_mass,
                               node_inv_inertia, tpos, tvel, wrel, Iw, inv_mt, n_mean, h, vt_w, wt_w, node_cluster)
            if apply:
                audit[A_WORK_SWITCH] += w_switch
                peaks[K_CONTACTS] = max(peaks[K_CONTACTS], nc)
                peaks[K_PENETRATION] = max(peaks[K_PENETRATION], peak_pen)
                peaks[K_CONTACT_FORCE] = max(peaks[K_CONTACT_FORCE], peak_fr, peak_ft)
                peaks[K_ROBOT_CONTACT_FORCE] = max(peaks[K_ROBOT_CONTACT_FORCE], peak_fr)
                peaks[K_TETHER_CONTACT_FORCE] = max(peaks[K_TETHER_CONTACT_FORCE], peak_ft)
        # --- tether self-contact (self_contact.py): impulses as forces of this step, last of all ---
        if apply and prm[P_SELF_CONTACT] > 0.0:
            audit[A_DISS_SELF] += self_contact_step(prm, pos, vel, frc, inv_mass, node_radius, node_host, edges, rest, bar,
                                                    sc_pairs, sc_rows, sc_node, sc_elem, sc_order, sc_info)
        # --- end self-contact ---
        if not apply:
            break
        tp0, tp1, tp2 = tpos[0], tpos[1], tpos[2]
        # --- target (first, so that node distances below refer to its new position): translation
        # under HCW, rotation by Euler's equations
        w_orbit = 0.0
        if target_on:
            ox = 3.0 * n_mean * n_mean * tpos[0] + 2.0 * n_mean * tvel[1]
            oy = -2.0 * n_mean * tvel[0]
            oz = -n_mean * n_mean * tpos[2]
            v0x, v0y, v0z = tvel[0], tvel[1], tvel[2]
            dfx = dfy = dfz = 0.0  # the target's drag at its centre, every step (one body: cheap)
            if drag_on and prm[P_T_DRAG] > 0.0:
                dfx, dfy, dfz = body_drag(prm[P_RHO] * prm[P_T_DRAG], v0x - prm[P_VAIR_X], v0y - prm[P_VAIR_Y],
                                          v0z - prm[P_VAIR_Z])
            tvel[0] += h * ((tload[0] + dfx) / t_mass + ox)
            tvel[1] += h * ((tload[1] + dfy) / t_mass + oy)
            tvel[2] += h * ((tload[2] + dfz) / t_mass + oz)
            w_orbit += 0.5 * h * t_mass * (ox * (tvel[0] + v0x) + oy * (tvel[1] + v0y) + oz * (tvel[2] + v0z))
            audit[A_WORK_DRAG] += 0.5 * h * (dfx * (tvel[0] + v0x) + dfy * (tvel[1] + v0y) + dfz * (tvel[2] + v0z))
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
            if node_host[i] >= 0:  # stowed: put back at its robot below
                continue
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
        if reels_on:  # stowed nodes (not integrated above) are put back at their robot
            for r in range(robot_nodes.shape[0]):
                rb = arm_nodes[r, 0]
                for q in range(1, reel_k[r] + 1):
                    sn = arm_nodes[r, q]
                    for a in range(3):
                        pos[sn, a] = pos[rb, a]
                        vel[sn, a] = vel[rb, a]
                kr = reel_k[r]
                if apply:
                    _book_reel_end(reel_book, r, EA, rest, pos, arm_nodes[r, kr], arm_nodes[r, kr + 1], audit)
        # robots spin under their friction torques (solid spheres); the torques are cleared for the next step
        for r in range(robot_nodes.shape[0]):
            n = robot_nodes[r]
            ii = h * node_inv_inertia[n]
            for a in range(3):
                node_omega[n, a] += ii * node_tq[n, a]
                node_tq[n, a] = 0.0
        if nc > 0:  # contact dissipation with step-averaged rates (the new ω_rel, LVLH axes)
            relative_rate_lvlh(tquat, tomega, n_mean, R, wb, wt_w)
            vt_w[0], vt_w[1], vt_w[2] = tp0, tp1, tp2
            p_damp, p_fric = contact_power(cbuf, nc, vel, node_omega, inv_mass, node_inv_inertia, n_mean, pos, vt_w,
                                           tvel, wt_w, node_geo)
            audit[A_DISS_CONTACT] += h * p_damp
            audit[A_DISS_FRICTION] += h * p_fric
        t = t0 + (step + 1) * h
    if apply:
        w_d, w_t = held_force_work(pos, vel, x_win, v_win, fdrag, thrust, robot_nodes, h)
        audit[A_WORK_DRAG] += w_d
        audit[A_WORK_THRUST] += w_t
    for i in range(N):
        if not (math.isfinite(pos[i, 0]) and math.isfinite(pos[i, 1]) and math.isfinite(pos[i, 2])):
            return -(i + 1.0)
    return t


@njit(cache=True, inline="always")
def kinetic_energy(prm, vel, node_mass, robot_nodes, node_inv_inertia, node_omega, tvel, tomega, inertia):
    """``(network, target)`` kinetic energy: the nodes' ½mv² and the robots' spin ½Iω²; the target's
    ½Mv² + ½ωᵀIω (0 without a target)."""
    ke = 0.0
    for i in range(vel.shape[0]):
        ke += 0.5 * node_mass[i] * (vel[i, 0] ** 2 + vel[i, 1] ** 2 + vel[i, 2] ** 2)
    for r in range(robot_nodes.shape[0]):  # robot spin, ½ I |ω|²
        n = robot_nodes[r]
        if node_inv_inertia[n] > 0.0:
            ke += 0.5 * (node_omega[n, 0] ** 2 + node_omega[n, 1] ** 2 + node_omega[n, 2] ** 2) / node_inv_inertia[n]
    ke_t = 0.0
    if prm[P_TARGET_ON] > 0.0:
        ke_t = 0.5 * prm[P_T_MASS] * (tvel[0] ** 2 + tvel[1] ** 2 + tvel[2] ** 2)
        for a in range(3):
            for b in range(3):
                ke_t += 0.5 * tomega[a] * inertia[a, b] * tomega[b]
    return ke, ke_t


@njit(cache=True)
def mechanical_energy(t, prm, pos, vel, inv_mass, node_mass, node_K, node_radius, drag_area, robot_nodes, node_robot,
                      node_inv_inertia, node_omega,
                      thrust, edges, EA, damping, rest, tension, seg_K,
                      tpos, tvel, tquat, tomega, inertia, inv_inertia, verts, face_n, face_h,
                      node_mem, node_depth, node_warm, seg_mem, seg_depth, seg_warm, seg_clear,
                      grip_on, grip_anchor, grip_normal, grip_free_at, audit, peaks, events, ecount,
                      frc, tload, R, node_dist, fdrag, node_sep, node_face, node_cluster, contact_flag, stiff, face_nw,
                      face_hw, x_win, v_win, node_geo, cbuf, node_tq, Iw, vt_w, wt_w, wrel, wb, node_host, rest_rate,
                      arm_nodes, arm_edges, arm_count, reel_k, reel_stored, arm_length, reel_cmd, grip_cmd,
                      reel_nominal, node_mass0, reel_book, reel_speed, reel_clutch, grip_slow, service, roll_warm,
                      edge_robot, break_load, bar, sc_pairs, sc_rows, sc_node, sc_elem, sc_order, sc_info, out):
    """Energy terms at the current state into ``out``: kinetic (nodes + target, translation and
    rotation, robot spin ½Iω²), tether elastic ½k(L−l0)², contact potential Kδ^(n+1)/(n+1) (a
    segment's at its own depth e), gripper mounts ½k(|e_t|² + max(e_n, 0)²). Also refreshes ``tension`` and the contact depths (no memory, grip or event changes). Takes
    :func:`advance`'s arrays in its order."""
    advance(0, t, prm, pos, vel, inv_mass, node_mass, node_K, node_radius, drag_area, robot_nodes, node_robot,
            node_inv_inertia, node_omega,
            thrust, edges, EA, damping, rest, tension, seg_K,
            tpos, tvel, tquat, tomega, inertia, inv_inertia, verts, face_n, face_h,
            node_mem, node_depth, node_warm, seg_mem, seg_depth, seg_warm, seg_clear,
            grip_on, grip_anchor, grip_normal, grip_free_at, audit, peaks, events, ecount,
            frc, tload, R, node_dist, fdrag, node_sep, node_face, node_cluster, contact_flag, stiff, face_nw, face_hw,
            x_win, v_win, node_geo, cbuf, node_tq, Iw, vt_w, wt_w, wrel, wb, node_host, rest_rate, arm_nodes,
            arm_edges, arm_count, reel_k, reel_stored, arm_length, reel_cmd, grip_cmd, reel_nominal, node_mass0,
            reel_book, reel_speed, reel_clutch, grip_slow, service, roll_warm, edge_robot, break_load, bar, sc_pairs,
            sc_rows, sc_node, sc_elem, sc_order, sc_info)
    ke, ke_t = kinetic_energy(prm, vel, node_mass, robot_nodes, node_inv_inertia, node_omega, tvel, tomega, inertia)
    elastic = 0.0
    for e in range(edges.shape[0]):
        i, j = edges[e, 0], edges[e, 1]
        L = math.sqrt((pos[j, 0] - pos[i, 0]) ** 2 + (pos[j, 1] - pos[i, 1]) ** 2 + (pos[j, 2] - pos[i, 2]) ** 2)
        if L > rest[e] or bar[e] != 0:
            elastic += 0.5 * EA[e] / rest[e] * (L - rest[e]) ** 2
    ne = prm[P_EXP]
    contact = 0.0
    for i in range(pos.shape[0]):
        if node_depth[i] > 0.0:
            contact += hertz_potential(node_K[i], ne, node_depth[i])
    for e in range(edges.shape[0]):
        if seg_depth[e] > 0.0:
            contact += hertz_potential(seg_K[e], ne, seg_depth[e])
    grip = 0.0
    wz = np.zeros(3)
    for r in range(robot_nodes.shape[0]):
        if grip_on[r] != 0:
            _, _, _, e_t2, e_n, _ = _grip_mount(r, robot_nodes[r], 1.0, 0.0, grip_anchor, grip_normal, R, pos, vel,
                                                tpos, tvel, wz, service)
            grip += 0.5 * prm[P_GRIP_K] * (e_t2 + max(e_n, 0.0) ** 2)
    out[0] = ke
    out[1] = ke_t
    out[2] = elastic
    out[3] = contact
    out[4] = grip
