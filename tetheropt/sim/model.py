"""SimModel: everything that does not change during a run, compiled once from a Problem.

As in MuJoCo's mjModel, every field is a flat float64/int64 array with its meaning, unit and
shape documented; the kernels read scalar constants from ``prm`` by the ``P_*`` indices below.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from ..aero import air_velocity_lvlh
from ..errors import ProblemError
from ..materials import MATERIALS
from ..problem import Problem
from .contact_laws import hertz_stiffness, hysteresis_factor

# indices into SimModel.prm (float64 scalars used by the kernels)
(P_DT, P_N, P_EXP, P_CHI, P_VMIN, P_MU_S, P_MU_D, P_VS, P_PEXP, P_KT, P_RHO, P_CD, P_DIAM,
 P_VAIR_X, P_VAIR_Y, P_VAIR_Z, P_T_MASS, P_T_RADIUS, P_TARGET_ON, P_SEGMENTS, P_GRIP_ON,
 P_GRIP_VMAX, P_GRIP_STRENGTH, P_GRIP_K, P_GRIP_C, P_GRIP_RETRY, P_TETHER_R, P_DRAG_EVERY, P_RMAX, P_EDGE_R,
 P_REELS_ON, P_REEL_VMAX, P_REEL_STALL, P_REEL_CLUTCH, P_REEL_MINLEN, P_REEL_ACCEL, P_GRIP_SETTLE, P_SIZE) = range(38)

# aerodynamics (tetheropt.aero): the target's ½ c_d A (m²), the tether's law (TETHER_DRAG_LAW_CODES)
P_T_DRAG, P_DRAG_LAW = P_SIZE, P_SIZE + 1
P_SIZE += 2
TETHER_DRAG_LAW_CODES = {"cross-flow": 0, "paper": 1}

# a reel keeps the element at the robot between these multiples of the arm's nominal element length:
# below the first the next node is taken onto the reel (merge), above the second a stowed node is
# let out (split). The band is wider than 2:1 so that a merge or split never triggers the other
REEL_MERGE_RATIO, REEL_SPLIT_RATIO = 0.5, 2.0

DAMPING_LAW_CODES = {"lankarani-nikravesh": 0, "flores": 1, "calibrated": 2}

# the speed at which a gripping robot rolls its anchor over the surface (m/s, robots.roll_speed_m_s)
P_ROLL_SPEED = P_SIZE
P_SIZE += 1

# the tether's retardation time τ = η/E (s) of the material damping form (d = τ k of each element at
# its current rest length); 0 under eq. 3 (d fixed per element, SimModel.damping)
P_KV_TAU = P_SIZE
P_SIZE += 1

# --- tether self-contact (tetheropt.sim.self_contact): on/off, and the Verlet list's margin (m) ---
P_SELF_CONTACT, P_SELF_MARGIN = P_SIZE, P_SIZE + 1
P_SIZE += 2
SELF_CONTACT_MARGIN_M = 0.01  # pairs within 2r + this at a build are candidates (measured: docs/models.md)
# --- end self-contact ---


@dataclass
class SimModel:
    """Static arrays of one simulation (SI units, LVLH frame, target body frame for geometry)."""

    problem: Problem
    node_mass: np.ndarray  # (N,) kg, lumped tether mass (+ robot mass on robot nodes)
    inv_mass: np.ndarray  # (N,) 1/kg
    node_radius: np.ndarray  # (N,) m, contact radius: tether radius, or robot radius
    node_K: np.ndarray  # (N,) N/m^n, Hertz stiffness K of eq. 4 for each node against the target
    robot_nodes: np.ndarray  # (R,) int, robot i is node robot_nodes[i]
    node_robot: np.ndarray  # (N,) int, the robot a node is, or -1 for tether nodes
    node_inv_inertia: np.ndarray  # (N,) 1/(kg m²), free robot spheres' 1/I = 1/(⅖ m r²); 0: does not turn
    robot_mass: np.ndarray  # (R,) kg
    drag_area: np.ndarray  # (N,) m^2, ½ c_d A of robot shells (robots.drag_*; 0 for tether nodes)
    edges: np.ndarray  # (E, 2) int
    EA: np.ndarray  # (E,) N, axial stiffness; k = EA / l0 (eq. 2)
    damping: np.ndarray  # (E,) N s/m at rest_length0, Tether.element_damping_n_s_m: eq. 3's
    #   d = 2ξ√(m_e k) = 2ξ A √(ρ E) (independent of l0), or the material form's ηA/l0
    rest_length0: np.ndarray  # (E,) m, initial rest lengths (the state holds the current ones;
    #   inf for an element stowed on a reel)
    seg_K: np.ndarray  # (E,) N/m^n, Hertz K of a tether segment (capsule) against the target
    verts: np.ndarray  # (V, 3) m, vertices of the target's contact core (the polytope shrunk by
    #   target.edge_radius_m; the contact surface is the core inflated by that radius), body frame,
    #   centred on the centre of mass; the polytope itself when the edges are sharp
    face_n: np.ndarray  # (F, 3) outward unit face normals, body frame
    face_h: np.ndarray  # (F,) m, core face offsets: inside the core ⇔ n·x ≤ h
    shape_verts: np.ndarray  # (V, 3) m, the target polytope's own vertices (for pictures, metrics)
    inertia: np.ndarray  # (3, 3) kg m², target inertia about its centre of mass, body frame
    inv_inertia: np.ndarray  # (3, 3)
    # arms and reels: arm_nodes[r] lists robot r's arm from the robot outward (entry 0 the robot,
    # then the nodes stowed on its reel, then the free arm), entry arm_count[r] is the junction
    # (the hub), −1 beyond; arm_edges[r, k] joins arm_nodes[r, k] and arm_nodes[r, k + 1]
    arm_nodes: np.ndarray  # (R, M + 1) int
    arm_edges: np.ndarray  # (R, M) int
    arm_count: np.ndarray  # (R,) int
    reel_k0: np.ndarray  # (R,) int, initial count of stowed nodes (entries 1..k of arm_nodes[r])
    reel_nominal: np.ndarray  # (R,) m, the arm's nominal element length (split/merge reference)
    node_origin: np.ndarray  # (N,) int, the topology node whose formation position a node starts at
    edge_robot: np.ndarray  # (E,) int, the robot whose arm an element is part of (reel elements included), −1: none
    break_load: np.ndarray  # (E,) N, the tension at which each element breaks (inf: tether.breakage = false)
    prm: np.ndarray  # (P_SIZE,) scalar constants, indexed by P_*
    breaking_load_n: float
    stable_dt_s: float  # largest stable explicit step (eigenvalue bound, see check_time_step)
    # the payload ([payload], tetheropt.sim.payload): bar[e] = 1 for an element that carries
    # compression as well as tension (the payload's truss and attachment bars; no segment contact)
    bar: np.ndarray = field(default_factory=lambda: np.zeros(0, np.int64))  # (E,) int
    payload_nodes: np.ndarray = field(default_factory=lambda: np.zeros(0, np.int64))  # (9,) int, 8 corners, centre
    payload_ref: np.ndarray = field(default_factory=lambda: np.zeros((0, 3)))  # (9, 3) m, payload frame
    payload_attach: np.ndarray = field(default_factory=lambda: np.zeros(0, np.int64))  # (R,) int, arm end nodes
    payload_attach_ref: np.ndarray = field(default_factory=lambda: np.zeros((0, 3)))  # (R, 3) m, payload frame
    payload_bar_k_n_m: float = 0.0  # the truss bars' stiffness

    @property
    def node_count(self) -> int:
        return int(self.node_mass.shape[0])

    @property
    def edge_count(self) -> int:
        return int(self.edges.shape[0])


def _stable_dt(node_mass, edges, k, d, contact_k_peak) -> tuple[float, str]:
    """Largest stable symplectic-Euler step for the stiffest damped mode.

    The linearised taut network along each axis is ``M ẍ + D ẋ + K x = 0`` with K, D the weighted
    graph Laplacians of k and d. For its top mode (ω² = λ_max(M⁻¹K), damping ratio ζ from the
    Rayleigh quotient of D), the semi-implicit Euler map is stable iff h < 2(√(1+ζ²) − ζ)/ω.
    A contact adds its linearised stiffness ``contact_k_peak`` (N/m) to the lightest node, in the
    same eigenproblem (a node in contact is still held by its elements: the two stiffnesses add).
    """
    n = node_mass.size
    bounds = []
    if edges.shape[0]:
        Kl = np.zeros((n, n))
        Dl = np.zeros((n, n))
        for (i, j), ke, de in zip(edges, k, d):
            for L, w in ((Kl, ke), (Dl, de)):
                L[i, i] += w
                L[j, j] += w
                L[i, j] -= w
                L[j, i] -= w
        light = int(np.argmin(node_mass))
        Kl[light, light] += contact_k_peak
        s = 1.0 / np.sqrt(node_mass)
        A = Kl * s[:, None] * s[None, :]
        w2, vecs = np.linalg.eigh(A)
        v = vecs[:, -1] * s  # top mode in physical coordinates (M-orthonormal)
        omega = math.sqrt(max(w2[-1], 0.0))
        zeta = float(v @ Dl @ v) / (2.0 * omega) if omega > 0 else 0.0
        what = "tether element" if contact_k_peak <= 0 else "tether element with the lightest node in contact"
        bounds.append((2.0 * (math.sqrt(1.0 + zeta * zeta) - zeta) / omega, f"{what} (ω = {omega:.4g} rad/s, ζ = {zeta:.3g})"))
    elif contact_k_peak > 0:
        m = float(node_mass.min())
        omega = math.sqrt(contact_k_peak / m)
        bounds.append((2.0 / omega, f"Hertz contact of the lightest node (ω = {omega:.4g} rad/s)"))
    if not bounds:
        return math.inf, "no stiff element"
    return min(bounds)


def rounded_core(verts: np.ndarray, face_n: np.ndarray, face_h: np.ndarray, radius_m: float):
    """Contact core of a polytope with edges rounded by ``radius_m``: the polytope shrunk by that
    radius (faces moved inward), whose inflation by a sphere of the same radius is the rounded
    body. Returns (core vertices (V, 3), core face offsets (F,)); the polytope for radius 0."""
    if radius_m <= 0.0:
        return verts, face_h
    inradius = float(face_h.min())  # the centre of mass is inside: distance to the nearest face
    if radius_m >= 0.5 * inradius:
        raise ProblemError("target.edge_radius_m", f"must be below half the target's inradius {0.5 * inradius:.4g} m"
                           f" (got {radius_m})")
    from scipy.spatial import ConvexHull, HalfspaceIntersection

    h = face_h - radius_m
    hs = HalfspaceIntersection(np.hstack([face_n, -h[:, None]]), np.zeros(3))
    pts = hs.intersections
    core = pts[ConvexHull(pts).vertices]
    return np.ascontiguousarray(core), np.ascontiguousarray(h)


def arm_chains(edges: np.ndarray, robot_nodes: np.ndarray, node_count: int, kind: str) -> list[list[int]]:
    """Each robot's arm from the robot to its junction: [robot, ..., junction]. The junction is the
    first node of degree ≠ 2 (the hub of an 'x' or a star), the middle node of a 'line'."""
    nbr = [[] for _ in range(node_count)]
    for i, j in edges:
        nbr[int(i)].append(int(j))
        nbr[int(j)].append(int(i))
    stop = node_count // 2 if kind == "line" else -1
    chains = []
    for r in robot_nodes:
        path, prev, cur = [int(r)], -1, int(r)
        while True:
            nxt = [x for x in nbr[cur] if x != prev]
            if not nxt:
                break
            prev, cur = cur, nxt[0]
            path.append(cur)
            if cur == stop or len(nbr[cur]) != 2:
                break
        chains.append(path)
    return chains


def _with_reels(topo, stored_length_m: float):
    """The topology with each arm's reel: ⌈stored / l_e⌉ + 1 extra nodes per robot, stowed (at the
    robot, elements of rest length inf) between the robot and its arm. Returns (edges, rest,
    node_count, node_origin, chains of node lists robot → junction, chain edge indices, stowed counts,
    nominal element lengths)."""
    edges = [tuple(map(int, e)) for e in topo.edges]
    rest = list(map(float, topo.rest_length_m))
    chains = arm_chains(topo.edges, topo.robot_nodes, topo.node_count, topo.kind) if len(edges) else []
    index = {frozenset(e): k for k, e in enumerate(edges)}
    n = topo.node_count
    origin = list(range(n))
    out_nodes, out_edges, stowed, nominal = [], [], [], []
    for path in chains:
        robot = path[0]
        e_robot = index[frozenset((robot, path[1]))]
        l_e = rest[e_robot]
        cap = int(math.ceil(stored_length_m / l_e - 1e-9)) + 1 if stored_length_m > 0 else 0
        new = list(range(n, n + cap))  # c_C ... c_1 from the robot outward
        n += cap
        origin += [robot] * cap
        if cap:
            i, j = edges[e_robot]
            edges[e_robot] = (new[-1], j) if i == robot else (i, new[-1])  # the arm now ends on c_1
        chain_e = []
        prev = robot
        for c in new:
            edges.append((prev, c))
            rest.append(math.inf)
            chain_e.append(len(edges) - 1)
            prev = c
        chain_e.append(e_robot)
        for a, b in zip(path[1:-1], path[2:]):
            chain_e.append(index[frozenset((a, b))])
        out_nodes.append([robot] + new + path[1:])
        out_edges.append(chain_e)
        stowed.append(cap)
        nominal.append(l_e)
    return (np.array(edges, np.int64).reshape(-1, 2), np.array(rest), n, np.array(origin, np.int64), out_nodes,
            out_edges, stowed, nominal)


def compile_model(problem: Problem, check_dt: bool = True) -> SimModel:
    """Compile the static arrays of ``problem``; refuse an unstable ``sim.dt_s``."""
    topo = problem.topology
    tet, rob, tgt, con, fr = problem.tether, problem.robots, problem.target, problem.contact, problem.friction
    A = tet.area_m2
    reels = problem.reels
    edges, l0, N, node_origin, chains, chain_edges, stowed, nominal = _with_reels(
        topo, reels.stored_length_m if problem.reels_on else 0.0)
    # --- the payload's truss (tetheropt.sim.payload): 9 nodes after the tether's, its bars and the
    # attachment bars (each arm's end node to every truss node) after the tether's elements
    pl_on = problem.payload.enabled
    if pl_on:
        from .payload import attachment_points, truss

        pl_ref, pl_frac, pl_bars = truss(problem.payload.size_m)
        pl_nodes = np.arange(N, N + 9, dtype=np.int64)
        pl_attach_ref = attachment_points(problem)
        pl_attach = np.array([path[-1] for path in chains], np.int64)
        n_tether_e = edges.shape[0]
        new_e, new_l = [], []
        for i, j in pl_bars:
            new_e.append((pl_nodes[i], pl_nodes[j]))
            new_l.append(float(np.linalg.norm(pl_ref[i] - pl_ref[j])))
        n_truss_e = len(new_e)
        att_count = np.zeros(len(pl_attach), np.int64)
        for r, end in enumerate(pl_attach):
            for q in range(9):
                d_ = float(np.linalg.norm(pl_attach_ref[r] - pl_ref[q]))
                if d_ > 1e-9:
                    new_e.append((end, pl_nodes[q]))
                    new_l.append(d_)
                    att_count[r] += 1
        edges = np.vstack([edges, np.array(new_e, np.int64)])
        l0 = np.concatenate([l0, new_l])
        node_origin = np.concatenate([node_origin, np.full(9, -1, np.int64)])
        N += 9
    E = edges.shape[0]
    bar = np.zeros(E, np.int64)
    if pl_on:
        bar[n_tether_e:] = 1
    # lumped masses of the nominal discretisation: a stowed node carries one nominal element
    node_mass = np.zeros(N)
    for (i, j), le in zip(topo.edges, topo.rest_length_m):
        for x in (i, j):
            node_mass[x] += 0.5 * tet.rho_kg_m3 * A * le
    for path, cap, le in zip(chains, stowed, nominal):
        node_mass[path[1:1 + cap]] = tet.rho_kg_m3 * A * le
    node_mass[topo.robot_nodes] += rob.mass_kg
    if pl_on:
        node_mass[pl_nodes] = pl_frac * problem.payload.mass_kg
    R = topo.robot_nodes.size
    M = max((len(p) for p in chains), default=1)
    arm_nodes = np.full((R, M + 1), -1, np.int64)
    arm_edges = np.full((R, max(M, 1)), -1, np.int64)
    arm_count = np.zeros(R, np.int64)
    for r, (path, ce) in enumerate(zip(chains, chain_edges)):
        arm_nodes[r, :len(path)] = path
        arm_edges[r, :len(ce)] = ce
        arm_count[r] = len(path) - 1
    if not chains:
        arm_nodes[:, 0] = topo.robot_nodes
    EA = np.full(E, tet.E_pa * A)
    damping = tet.element_damping_n_s_m(l0)
    tether_r = 0.5 * tet.diameter_m
    node_radius = np.full(N, tether_r)
    node_radius[topo.robot_nodes] = rob.radius_m

    poly = tgt.polyhedron
    target_on = poly is not None
    if target_on:
        com = poly.centroid
        shape_verts = np.ascontiguousarray(poly.vertices - com)
        face_n = np.ascontiguousarray(poly.face_normals)
        face_h = np.ascontiguousarray(poly.face_offsets - poly.face_normals @ com)
        verts, face_h = rounded_core(shape_verts, face_n, face_h, tgt.edge_radius_m)
        inertia = poly.inertia(tgt.mass_kg)
        t_radius = float(np.linalg.norm(shape_verts, axis=1).max())
    else:
        shape_verts = np.zeros((0, 3))
        verts = np.zeros((1, 3))
        face_n = np.zeros((1, 3))
        face_h = np.zeros(1)
        inertia = np.eye(3)
        t_radius = 0.0

    rm, bm = MATERIALS[rob.material], MATERIALS[tgt.material]
    if con.stiffness == "hertz":
        K_tether = hertz_stiffness(tether_r, tet.E_pa, tet.nu, math.inf, bm.youngs_modulus_pa, bm.poisson_ratio)
        K_robot = hertz_stiffness(rob.radius_m, rm.youngs_modulus_pa, rm.poisson_ratio, math.inf,
                                  bm.youngs_modulus_pa, bm.poisson_ratio)
    else:
        K_tether = K_robot = float(con.stiffness)
    node_robot = np.full(N, -1, np.int64)
    node_robot[topo.robot_nodes] = np.arange(rob.count)
    node_K = np.full(N, K_tether)
    node_inv_inertia = np.zeros(N)
    if rob.attitude == "free":
        node_inv_inertia[topo.robot_nodes] = 1.0 / (0.4 * rob.mass_kg * rob.radius_m**2)
    node_K[topo.robot_nodes] = K_robot
    seg_K = np.full(E, K_tether)
    if pl_on:  # the payload's corners touch as spheres of the corners' rounding, Hertz K of the materials
        pm = MATERIALS[problem.payload.material]
        node_radius[pl_nodes] = problem.payload.corner_radius_m
        node_K[pl_nodes] = hertz_stiffness(problem.payload.corner_radius_m, pm.youngs_modulus_pa, pm.poisson_ratio,
                                           math.inf, bm.youngs_modulus_pa, bm.poisson_ratio)
        seg_K[bar != 0] = 0.0

    n_mean = problem.orbit.mean_motion_rad_s
    rho = problem.air_density_kg_m3
    v_air = np.array(air_velocity_lvlh(problem.orbit.orbital_speed_m_s)) if rho > 0 else np.zeros(3)
    drag_area = np.zeros(N)
    drag_area[topo.robot_nodes] = 0.5 * problem.robot_drag_cd_area_m2

    prm = np.zeros(P_SIZE)
    prm[P_DT] = problem.sim.dt_s
    prm[P_N] = n_mean
    prm[P_EXP] = con.exponent
    prm[P_CHI] = hysteresis_factor(con.damping_model, con.restitution, con.exponent)
    prm[P_VMIN] = con.min_impact_speed_m_s
    prm[P_MU_S], prm[P_MU_D] = fr.static, fr.dynamic
    prm[P_VS], prm[P_PEXP], prm[P_KT] = fr.stribeck_velocity_m_s, fr.exponent, fr.slope_s_m
    prm[P_RHO], prm[P_CD], prm[P_DIAM] = rho, problem.aero.drag_coefficient, tet.diameter_m
    prm[P_VAIR_X:P_VAIR_Z + 1] = v_air
    prm[P_T_DRAG] = 0.5 * problem.target_drag_cd_area_m2 if target_on else 0.0
    prm[P_DRAG_LAW] = TETHER_DRAG_LAW_CODES[problem.aero.tether_drag_law]
    prm[P_T_MASS] = tgt.mass_kg
    prm[P_T_RADIUS] = t_radius
    prm[P_TARGET_ON] = 1.0 if target_on else 0.0
    prm[P_SEGMENTS] = 1.0 if (con.segments and E > 0) else 0.0
    prm[P_GRIP_ON] = 1.0 if rob.grip else 0.0
    prm[P_GRIP_VMAX] = rob.grip_max_speed_m_s
    prm[P_GRIP_STRENGTH] = rob.grip_strength_n
    prm[P_GRIP_K] = rob.grip_stiffness_n_m
    prm[P_GRIP_C] = 2.0 * rob.grip_damping_ratio * math.sqrt(rob.mass_kg * rob.grip_stiffness_n_m)
    prm[P_GRIP_RETRY] = rob.grip_retry_s
    prm[P_GRIP_SETTLE] = rob.grip_settle_s
    prm[P_TETHER_R] = tether_r
    prm[P_RMAX] = float(node_radius.max())
    prm[P_EDGE_R] = tgt.edge_radius_m if target_on else 0.0
    prm[P_DRAG_EVERY] = max(1, int(round(problem.aero.update_interval_s / problem.sim.dt_s)))
    prm[P_REELS_ON] = 1.0 if (problem.reels_on and chains) else 0.0
    prm[P_REEL_VMAX], prm[P_REEL_STALL] = reels.max_rate_m_s, reels.max_tension_n
    prm[P_REEL_CLUTCH], prm[P_REEL_MINLEN] = reels.clutch_tension_n, reels.min_length_m
    prm[P_REEL_ACCEL] = reels.max_accel_m_s2
    prm[P_KV_TAU] = tet.retardation_s
    break_load = np.full(E, math.inf)
    if tet.breakage:
        spread = np.random.default_rng(problem.sim.seed).standard_normal(E)
        break_load[:] = tet.breaking_load_n * (1.0 + tet.strength_scatter * np.clip(spread, -3.0, 3.0))
        break_load[bar != 0] = math.inf  # the payload's bars do not break
    prm[P_ROLL_SPEED] = rob.roll_speed_m_s
    edge_robot = np.full(E, -1, np.int64)
    for r in range(R):
        ce = arm_edges[r]
        edge_robot[ce[ce >= 0]] = r
    # --- tether self-contact: needs two elements that share no node ---
    prm[P_SELF_CONTACT] = 1.0 if (con.self_contact and E >= 3) else 0.0
    prm[P_SELF_MARGIN] = SELF_CONTACT_MARGIN_M

    # peak linearised contact stiffness n K δ^(n-1) of the lightest node: δ from its impact at the
    # largest speed it can have (approach + target surface speed), ½ m v² = K δ^(n+1)/(n+1), or
    # from being pressed by the tether's breaking load, K δ^n = T_break, whichever is deeper
    k_contact = 0.0
    if target_on:
        v_max = (np.linalg.norm(problem.initial.velocity_m_s) + np.linalg.norm(tgt.velocity_m_s)
                 + np.linalg.norm(tgt.angular_velocity_rad_s) * t_radius)
        m_light = float(node_mass.min())
        Kc = float(node_K[np.argmin(node_mass)])
        ne = con.exponent
        delta = ((ne + 1.0) * 0.5 * m_light * v_max**2 / Kc) ** (1.0 / (ne + 1.0))
        # the tether can press a node in harder than its own momentum does: up to its breaking load
        if E > 0:
            delta = max(delta, (tet.breaking_load_n / Kc) ** (1.0 / ne))
        k_contact = ne * Kc * delta ** (ne - 1.0)
        # the node's own contact and those of the segments on either side of it can press at once
        # (a segment's force goes to its end nodes by (1 − s), s): up to 1 + degree contacts
        if con.segments and E > 0:
            degree = np.bincount(topo.edges.ravel(), minlength=node_mass.size)[np.argmin(node_mass)]
            k_contact *= 1.0 + float(degree)
        k_grip = rob.grip_stiffness_n_m if rob.grip else 0.0
        k_contact = max(k_contact, k_grip * float(node_mass.min()) / rob.mass_kg)
    # the bound is that of the deployed tether; a reel may shorten the element at its robot to
    # REEL_MERGE_RATIO of its length, stiffening it by the inverse
    k_e = tet.E_pa * A / topo.rest_length_m
    if prm[P_REELS_ON] > 0.0:
        at_robot = np.isin(topo.edges, topo.robot_nodes).any(axis=1)
        k_e = np.where(at_robot, k_e / REEL_MERGE_RATIO, k_e)
    topo_mass = node_mass[:topo.node_count]
    d_e = damping[:topo.edge_count] if tet.damping_model == "paper" else tet.retardation_s * k_e
    bar_k = 0.0
    if pl_on:
        # the truss's bars: stiffness-proportional damping, their highest mode TRUSS_FREQUENCY_RATIO of
        # the tether's (whose stable step is dt_t ≤ 2/ω_t), so that they do not reduce the step;
        # each attachment's bars share the arm's nominal element's stiffness, undamped (the arm's own
        # element damps its end node; damped bars would cut the stable step by 17 %)
        from .payload import TRUSS_DAMPING_RATIO, TRUSS_FREQUENCY_RATIO

        dt_t, _ = _stable_dt(topo_mass, topo.edges, k_e, d_e, 0.0)
        w_truss = TRUSS_FREQUENCY_RATIO * 2.0 / dt_t
        m_t = node_mass[pl_nodes]
        unit = _stable_dt(m_t, pl_bars, np.ones(len(pl_bars)), np.zeros(len(pl_bars)), 0.0)[0]
        bar_k = w_truss**2 / (2.0 / unit) ** 2  # ω² scales with k: unit-k ω = 2/dt
        tau_b = 2.0 * TRUSS_DAMPING_RATIO / w_truss
        idx_t = np.arange(n_tether_e, n_tether_e + n_truss_e)
        EA[idx_t] = bar_k * l0[idx_t]
        damping[idx_t] = tau_b * bar_k
        k_arm = tet.E_pa * A / np.asarray(nominal, float)
        e_ = n_tether_e + n_truss_e
        for r in range(len(pl_attach)):
            sl = slice(e_, e_ + att_count[r])
            EA[sl] = k_arm[r] / att_count[r] * l0[sl]
            damping[sl] = 0.0
            e_ += att_count[r]
        # one eigenproblem over the deployed tether and the payload (model node -> its row)
        rows = np.full(N, -1, np.int64)
        rows[:topo.node_count] = np.arange(topo.node_count)
        rows[pl_nodes] = topo.node_count + np.arange(9)
        pe = edges[n_tether_e:]
        k_p = EA[n_tether_e:] / l0[n_tether_e:]
        d_p = damping[n_tether_e:]
        dt_max, what = _stable_dt(np.concatenate([topo_mass, m_t]), np.vstack([topo.edges, rows[pe]]),
                                  np.concatenate([k_e, k_p]), np.concatenate([d_e, d_p]), k_contact)
        what += " (tether and payload)"
    else:
        dt_max, what = _stable_dt(topo_mass, topo.edges, k_e, d_e, k_contact)
    if prm[P_REELS_ON] > 0.0:
        what += ", the element at a reel at its shortest"
    if check_dt and problem.sim.dt_s > dt_max:
        raise ProblemError("sim.dt_s", f"{problem.sim.dt_s:.3g} s is unstable for the stiffest element, {what}:"
                           f" largest stable step {dt_max:.3g} s (use at most {0.9 * dt_max:.2g} s)")
    return SimModel(problem=problem, node_mass=node_mass, inv_mass=1.0 / node_mass, node_radius=node_radius,
                    node_K=node_K, robot_nodes=topo.robot_nodes.astype(np.int64), node_robot=node_robot,
                    node_inv_inertia=node_inv_inertia,
                    robot_mass=np.full(rob.count, rob.mass_kg), drag_area=drag_area,
                    edges=edges, EA=EA, damping=damping, rest_length0=l0.copy(),
                    seg_K=seg_K, verts=verts, face_n=face_n, face_h=face_h, shape_verts=shape_verts,
                    inertia=inertia,
                    inv_inertia=np.linalg.inv(inertia), prm=prm, breaking_load_n=tet.breaking_load_n,
                    stable_dt_s=dt_max, arm_nodes=arm_nodes, arm_edges=arm_edges, arm_count=arm_count,
                    reel_k0=np.array(stowed if chains else [0] * R, np.int64),
                    reel_nominal=np.array(nominal if chains else [0.0] * R), node_origin=node_origin,
                    edge_robot=edge_robot, break_load=break_load, bar=bar,
                    **({} if not pl_on else dict(payload_nodes=pl_nodes, payload_ref=pl_ref, payload_attach=pl_attach,
                                                 payload_attach_ref=pl_attach_ref, payload_bar_k_n_m=bar_k)))
