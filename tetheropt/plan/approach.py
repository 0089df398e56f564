"""The approach problem (issue 3): from a deployment point to the capture plane.

Built on :class:`~tetheropt.plan.transcription.MultipleShooting`. With ``d`` the approach
direction (unit, LVLH), ``e1, e2`` the formation basis of the plane with normal ``d``
(``topology.formation_basis``), ``c`` the target centre:

- start: the formation at ``approach.start_*`` (relative to the target), rest shape, plane normal
  ``d`` (what the simulator builds from ``initial.*`` with ``initial.normal = d``);
- path (each interval, on its end state): thrust norm ``|F_i|² ≤ F_max²`` ("thrust bound";
  ``F_max = robots.max_thrust_n · approach.thrust_fraction``, the headroom left to a tracker);
  fuel slack ``s_i² ≥ |F_i|²``, ``0 ≤ s_i ≤ F_max`` ("fuel slack", objective ``∫Σ s_i dt``, exact:
  ``s_i = |F_i|`` at the optimum); keep-out ``|r − c|² ≥ R²`` for robots and hub, before
  arrival ("keep-out"); every reduced element's strain ``δ/l0 ≤ strength/E`` ("tether strain";
  quasi-static arms: chord from the centroid ``≤ L (1 + F_max/EA)``, the stretch a thruster holds);
  dynamic tether, taut phase: every element's tension ``≥ approach.arm_tension_n`` ("arm tension");
- arrival (at ``t = T``): hub at ``c − standoff·d`` ("arrival position"); each robot in its 'x'
  corner: on the corner ray ``u_i`` in the plane, at a distance in ``[(1 − taut_tolerance)|ρ_i|,
  |ρ_i|]`` from the hub, interior tether nodes on the chord ("arrival shape"); every node moving at
  the target's velocity ``+ capture_speed·d`` ("arrival velocity").
- taut phase (quasi-static arms; ``approach.taut_phase_s``, "all" by default, else rounded up to
  whole intervals): on the last ``n_taut`` intervals every arm carries ``approach.arm_tension_n``:
  the model's tension parameter (``FormationModel`` ``p[1]``, set per interval through the
  transcription's ``stage_params``) pulls each robot with ``−T û_i`` towards the centroid, and the
  phase's states hold the 'x' rigid and open ("taut shape": robots 0..R−2 at their rest corners
  ``ρ_i`` from the centroid, so every chord is ``L``; "taut shape velocity": no relative motion
  where the phase opens). The plan then thrusts outward with ``T`` on every robot. A slack
  quasi-static arm pulls nothing, and the real, nearly massless tether's hub trails behind the
  robots' plane (measured: 1.2 m at 400 m / 60 s); held taut it trails by ``m_arm a L / 2T``.

Taut over the whole approach (``taut_phase_s = "all"``, the shipped problems): the decision
variables are formation coordinates (``FormationModel.formation_coordinates``: the robots' offsets
from their centroid) and the 'x' is held by fixing the offsets of robots 0..R−2 through
``lbx = ubx`` on ``x_1 … x_{N−1}`` (IPOPT removes fixed variables), instead of the 'taut shape'
rows; the strain rows (redundant then) and the phase-opening velocity rows (free then) are left
out. A shorter phase keeps the rows.

Dynamic reduced tether (``transcription.tether_model = "dynamic"``): Radau IIA collocation
(``integrator = "radau"``) in formation coordinates (tether nodes as offsets from the centroid: a
mm stretch is then not the difference of two km-sized positions). ``tether_form``:

- ``"slaved"`` (default): each element's tension is a state whose row is the material law in
  compliance form (``FormationModel._compliance``: taut phase ``δ + (d/k) δ̇ − T/k = 0``, the
  simulator's Kelvin-Voigt law with the real EA; slack intervals the smoothed law), and the tether
  nodes (mg against 3 kg robots: a singular perturbation) sit on the slow manifold — force balance
  of their elements against their inertia in the formation's acceleration, moving with the robots
  (``FormationModel._slaved_stage``);
- ``"compliant"``: tension states as above, the tether nodes with their own inertia (slower:
  24-71 IPOPT iterations where "slaved" needs 6-10);
- ``"force"``: ``T = k s·softplus(δ/s) + …`` in the dynamics (does not converge on the shipped
  problems).

Taut over the whole approach (compliance forms): the 'x' keeps its shape — each robot on its corner
ray from the robots' centroid, in the plane ("taut shape", x_1 … x_{N−1}) — but not its arms'
lengths; each pair of opposite arms carries ``arm_tension_n`` on average at the robots' elements
("arm pair tension"), every element at least ``TENSION_FLOOR`` of it ("arm tension"); the arms then
stretch by ``T/k`` and the hub trails behind the robots' plane by ``m_hub a L/(4T)`` (M = 0), as
physics says. At arrival the robots' 'x' is measured from their centroid; tether nodes are not
forced onto the chords and slaved nodes carry no velocity rows (both would contradict their own
balance, or repeat it). Cold start (``dynamic_init = "quasi-static"``): the converged quasi-static
plan of the same intervals (robots' path and thrust), the tether at its force balance in that
plan's acceleration with the robots' elements at the arm tension (``tether_equilibrium``), Radau
stages on the Hermite interpolant. The force form keeps the older rigid corners at
``CORNER_TENSION_FACTOR · arm_tension_n``.

Topology ``'none'``: no hub node; the robots arrive at ``c − standoff·d + ρ_i`` (same window).
"""

from __future__ import annotations

import dataclasses
import math
import time

import casadi as ca
import numpy as np

from ..errors import PlanFailed, ProblemError
from ..orbit import hcw_stm, inertial_rate, is_isotropic, torque_free_attitude
from ..symbolic import FormationModel, quat_to_matrix_np, target_inertia
from ..topology import formation_basis
from .result import Plan
from .solver import SolverSettings, load_solver
from .transcription import CACHE, MultipleShooting, raise_failed

_AXES = {"+x": (1, 0, 0), "-x": (-1, 0, 0), "+y": (0, 1, 0), "-y": (0, -1, 0), "+z": (0, 0, 1), "-z": (0, 0, -1)}
_MODELS: dict = {}
CORNER_TENSION_FACTOR = 2.0  # dynamic tether (force form), rigid 'x': corners where each element carries this × arm_tension_n
TENSION_ROW_SCALE = 1.0  # compliance rows divided by this × (tension scale)/k
TENSION_FLOOR = 0.5  # compliance form, rigid 'x' at the corners where each element carries arm_tension_n: rows T >= this × it
ATTITUDE_STEP_RAD = 0.05  # anisotropic target: RK4 substeps of its rotation turn it by at most this


def corner_factor(model) -> float:
    """Tension (× arm_tension_n) at which the dynamic tether's rigid 'x' holds its corners."""
    return 1.0 if model.compliant else CORNER_TENSION_FACTOR


def arrival_time_nominal(problem) -> float:
    d = problem.approach.duration_s
    return float(d) if not isinstance(d, tuple) else float(d[1])


def target_attitude(problem, t):
    """The target's attitude (body -> LVLH, ``(..., 4)``) and inertial angular velocity (body
    axes, ``(..., 3)``) at times ``t``: the torque-free rigid body the simulator integrates
    (``orbit.torque_free_attitude``: Euler's equations, seen from the turning LVLH frame), from
    ``target.attitude_quat`` and ``target.angular_velocity_deg_s`` (relative to LVLH) at t = 0."""
    tg = problem.target
    return torque_free_attitude(tg.attitude_quat, tg.angular_velocity_rad_s, target_inertia(problem),
                                problem.orbit.mean_motion_rad_s, t)


def approach_direction(problem) -> np.ndarray:
    """Unit approach direction (LVLH). ``"face"``: minus the outward normal of the target face that
    faces the start point at the arrival time, the attitude predicted by :func:`target_attitude`."""
    a = problem.approach
    d = a.direction
    if isinstance(d, str) and d != "face":
        return np.asarray(_AXES[d], float)
    if d == "face":
        poly = problem.target.polyhedron
        if poly is None:
            raise ProblemError("approach.direction", "'face' needs a target shape (target.shape is 'none')")
        q = target_attitude(problem, arrival_time_nominal(problem))[0]
        normals = np.asarray(poly.face_normals, float) @ quat_to_matrix_np(q).T  # LVLH
        towards_start = np.asarray(a.start_position_m, float)
        towards_start /= max(np.linalg.norm(towards_start), 1e-12)
        best = normals[int(np.argmax(normals @ towards_start))]
        return -best / np.linalg.norm(best)
    v = np.asarray(d, float)
    return v / np.linalg.norm(v)


def model_for(problem, settings: SolverSettings, dt_max: float) -> FormationModel:
    """A cached :class:`FormationModel` for the problem's structure and the settings."""
    sub = settings.substeps
    qs = settings.tether_model == "quasi-static"
    if sub == "auto":
        # RK4 substeps: rate·dt <= 0.2. Without tether dynamics the step propagates the target's
        # attitude on its own (FormationModel._attitude_step): only the orbit rate counts, and the
        # spin (a study parameter) leaves these alone; the dynamic tether's RK4 steps f, spin included
        rate = problem.orbit.mean_motion_rad_s
        if not qs and problem.tether.topology != "none":
            rate = max(rate, float(np.linalg.norm(problem.target.angular_velocity_rad_s)))
        sub = max(1, math.ceil(dt_max * rate / 0.2))
    # the target's rotation: exact in one step for an isotropic body (a cube: the spin is a number);
    # an anisotropic one takes RK4 substeps of at most ATTITUDE_STEP_RAD at its fastest rate
    # (|ω| <= |I ω0| / I_min: the angular momentum is conserved)
    J = target_inertia(problem)
    att = 1
    if not is_isotropic(J):
        w0 = inertial_rate(problem.target.attitude_quat, problem.target.angular_velocity_rad_s,
                           problem.orbit.mean_motion_rad_s)
        w_max = float(np.linalg.norm(J @ w0)) / float(np.linalg.eigvalsh(J)[0])
        att = max(1, math.ceil(w_max * dt_max / ATTITUDE_STEP_RAD))
    t = problem.tether
    key = (problem.tether.topology, qs, problem.robots.count, settings.tether_nodes_per_arm, sub, settings.smoothing_m,
           settings.norm_eps_m, settings.radau_stages, settings.tether_form, problem.robots.mass_kg, t.E_pa, t.rho_kg_m3, t.xi, t.diameter_m, t.arm_length_m,
           problem.initial.yaw_deg, t.nodes, tuple(np.round(J, 12).ravel()), att)
    if key not in _MODELS:
        _MODELS[key] = FormationModel(problem, settings.tether_nodes_per_arm, substeps=sub,
                                      smoothing_m=settings.smoothing_m, norm_eps_m=settings.norm_eps_m,
                                      quasi_static=qs, radau_stages=settings.radau_stages,
                                      tether_form=settings.tether_form, attitude_substeps=att)
    return _MODELS[key]


class ApproachNLP:
    """The symbolic pieces of the approach problem for one model, size and objective kind."""

    def __init__(self, model: FormationModel, N: int, objective: str, settings: SolverSettings, integrator: str,
                 taut_all: bool = False, known_target: bool = False):
        self.model, self.N, self.objective = model, N, objective
        m = model
        R = m.robots
        nx, nu = m.nx, m.nu
        ns = R if objective == "fuel" else 0
        self.ns = ns
        self.n_taut_rows = 0  # rows of each 'taut shape' group
        self.taut_vel = False  # the 'taut shape velocity' group exists
        self.taut_all = bool(taut_all)
        self.n_tension_rows = 0  # rows of the dynamic tether's 'arm tension' group
        self.n_dyn_shape = 0  # compliance form, taut over the whole approach: 'taut shape' rows
        self.n_pair_rows = 0  # ... and 'arm pair tension' rows
        x = ca.SX.sym("x", nx)
        u = ca.SX.sym("u", nu)
        s = ca.SX.sym("s", ns)
        # extra parameters: d (3), e1 (3), e2 (3), standoff, capture speed
        self.n_extra = 11
        Pe = ca.SX.sym("Pe", self.n_extra)
        d, e1, e2 = Pe[0:3], Pe[3:6], Pe[6:9]
        standoff, vcap = Pe[9], Pe[10]
        sl = m.slices
        n3 = 3 * m.nodes
        pos = ca.reshape(x[0:n3], 3, m.nodes)
        vel = ca.reshape(x[n3:2 * n3], 3, m.nodes)
        c = x[sl["target_pos"]]
        cv = x[sl["target_vel"]]

        # ---- path ----
        F = ca.reshape(u, 3, R)
        groups, rows = [], []
        thrust = ca.sum1(F ** 2).T
        rows.append(thrust)
        groups.append(("thrust bound", R))
        if ns:
            rows.append(s ** 2 - thrust)
            groups.append(("fuel slack", R))
        centroid = ca.sum2(pos[:, :R]) / R
        ko = [pos[:, i] for i in range(R)]
        if m.tethered:
            ko.append(pos[:, m.hub])
        elif m.arms:
            ko.append(centroid)
        rows.append(ca.vertcat(*[ca.sumsqr(r - c) for r in ko]))
        groups.append(("keep-out", len(ko)))
        self.n_keepout = len(ko)
        E = len(m.elements)
        if E:
            l0 = np.array([e.rest_length_m for e in m.elements])
            rows.append(m.stretch(x) / l0)
            groups.append(("tether strain", E))
            # taut phase of the dynamic tether: every element carries at least the arm tension
            rows.append(m.tension(x))
            groups.append(("arm tension", E))
            self.n_tension_rows = E
            if taut_all and m.compliant:
                # compliance form, taut over the whole approach: the 'x' keeps its shape (each robot
                # on its corner ray from the robots' centroid, in the plane) but not its arms' lengths,
                # and each pair of opposite arms carries the arm tension on average at the robots'
                # elements (per-element T ≥ floor): the arms stretch by T/k and the hub trails as the
                # physics says, instead of a rigid 'x' whose tension would grow with the hub's lag
                off = m.robot_offsets_m
                cen = ca.sum2(pos[:, :R]) / R
                sh = []
                for i in range(R):
                    ci = off[i] / np.linalg.norm(off[i])
                    ui = ci[0] * e1 + ci[1] * e2
                    wi = ca.cross(d, ui)
                    if i < R - 1:  # (Σ (r_i − c) = 0: the R-th in-plane row is dependent)
                        sh.append(ca.dot(pos[:, i] - cen, d))
                    sh.append(ca.dot(pos[:, i] - cen, wi))
                rows.append(ca.vertcat(*sh))
                groups.append(("taut shape", len(sh)))
                self.n_dyn_shape = len(sh)
                pairs = arm_pairs(off)
                outer = [max(ie for ie, e in enumerate(m.elements) if e.arm == a_) for a_ in range(R)]
                Tst = m.tension(x)
                rows.append(ca.vertcat(*[0.5 * (Tst[outer[i]] + Tst[outer[j]]) for i, j in pairs]))
                groups.append(("arm pair tension", len(pairs)))
                self.n_pair_rows = len(pairs)
        elif m.arms:  # quasi-static: arm chord from the hub (centroid) to each robot
            # (a taut phase over the whole approach pins every chord at L on x_1 … x_{N−1} and the
            # arrival window holds x_N: the strain rows and the phase-opening velocity rows would be
            # redundant or free on every interval, and each free row costs IPOPT a slack: dropped)
            E = 0 if taut_all else R
            if E:
                rows.append(ca.vertcat(*[ca.sqrt(ca.sumsqr(pos[:, i] - centroid) + m.norm_eps_m ** 2)
                                         / m.arm_length_m - 1 for i in range(R)]))
                groups.append(("tether strain", E))
            # taut phase: robots 0..R-2 at their rest corners ρ_i (plane basis e1, e2, normal d)
            # from the centroid (robot R-1 follows: Σ(r_i − c) = Σρ_i = 0), and their velocities
            # relative to the centroid's (held at 0 where the phase opens); free elsewhere
            # (taut over the whole approach: the decision variables are formation coordinates, the
            # robots' offsets from the centroid, and the shape is held by fixing the offsets of
            # robots 0..R-2 at their corners through lbx = ubx on x_1 … x_{N−1}: IPOPT removes fixed
            # variables, so the shape costs neither rows nor variables)
            if not taut_all:
                vc = ca.sum2(vel[:, :R]) / R
                off = m.robot_offsets_m
                rows.append(ca.vertcat(*[pos[:, i] - centroid - (off[i, 0] * e1 + off[i, 1] * e2 + off[i, 2] * d)
                                         for i in range(R - 1)]))
                groups.append(("taut shape", 3 * (R - 1)))
                rows.append(ca.vertcat(*[vel[:, i] - vc for i in range(R - 1)]))
                groups.append(("taut shape velocity", 3 * (R - 1)))
                self.taut_vel = True
                self.n_taut_rows = 3 * (R - 1)
        self.E = E
        self.path_groups = groups
        self.path = ca.Function("path", [x, u, s, Pe], [ca.vertcat(*rows)])

        # ---- terminal ----
        hub_goal = c - standoff * d
        # quasi-static arms: the shape is measured from the hub's goal point (measuring it from the
        # robots' centroid would make the shape rows linearly dependent: Σ(r_i − centroid) = 0)
        hub = pos[:, m.hub] if m.tethered else hub_goal
        tg, tgroups = [], []
        if m.tethered:
            tg.append(hub - hub_goal)
            tgroups.append(("arrival position", 3))
        shape_eq, shape_rad = [], []
        off = m.robot_offsets_m
        # compliance form: the robots' 'x' measured from their centroid (the hub trails behind their
        # plane by m_hub a L/(4T) while the formation accelerates: physics, not a shape error; Σ(r_i − c)
        # = 0 makes one normal row dependent); its tether nodes are not put on the chords (their sag
        # is the same physics) and slaved nodes' velocities follow the robots' (their rows would be
        # redundant)
        rel = ca.sum2(pos[:, :R]) / R if m.compliant else hub
        for i in range(R):
            ci = off[i] / np.linalg.norm(off[i])
            ui = ci[0] * e1 + ci[1] * e2
            wi = ca.cross(d, ui)
            r = pos[:, i] - rel
            shape_eq += ([ca.dot(r, d)] if not (m.compliant and i == R - 1) else []) + [ca.dot(r, wi)]
            shape_rad.append(ca.dot(pos[:, i] - hub, ui) / np.linalg.norm(off[i]))
        interior = []
        for a in range(R if m.tethered and not m.compliant else 0):
            for j in range(1, m.M + 1):
                interior.append(pos[:, m.interior_node(a, j)] - (hub + (j / (m.M + 1)) * (pos[:, a] - hub)))
        tg += [ca.vertcat(*shape_eq), ca.vertcat(*shape_rad)] + interior
        tgroups.append(("arrival shape", len(shape_eq) + R + 3 * len(interior)))
        vn = R if m.slaved else m.nodes
        tg.append(ca.vec(vel[:, :vn] - ca.repmat(cv + vcap * d, 1, vn)))
        tgroups.append(("arrival velocity", 3 * vn))
        self.terminal_groups = tgroups
        self.terminal = ca.Function("terminal", [x, Pe], [ca.vertcat(*tg)])
        self.n_shape_eq = len(shape_eq)

        # ---- objective ----
        dt = ca.SX.sym("dt")
        if objective == "energy":
            l = ca.sumsqr(u) * dt
        elif objective == "fuel":
            l = ca.sum1(s) * dt
        else:
            l = ca.SX(0)
        stage = ca.Function("stage", [x, u, s, dt], [l])
        self.ms = MultipleShooting(m, N, np_extra=self.n_extra, ns=ns, path=self.path, path_groups=groups,
                                   terminal=self.terminal, terminal_groups=tgroups, stage_cost=stage,
                                   time_weight=1.0 if objective == "time" else 0.0, defect=integrator,
                                   ipopt=settings.ipopt, warm=settings.warm_start, expand=settings.expand,
                                   map_mode=settings.map_mode, stage_params=1,  # p[1]: arm tension
                                   coordinates=model.formation_coordinates() if model.tethered or taut_all
                                   else None,
                                   known_states=np.r_[model.slices["target_pos"].start:model.slices["target_omega"].stop]
                                   if known_target else None)
        self.known_target = bool(known_target)


def arm_pairs(offsets) -> list[tuple[int, int]]:
    """Opposite arms of the formation (corner rays ``u_i ≈ −u_j``): the robots' centroid ties each
    pair's lengths, so a pair carries one free length."""
    u = np.asarray(offsets, float)
    u = u / np.linalg.norm(u, axis=1, keepdims=True)
    pairs, used = [], set()
    for i in range(len(u)):
        if i in used:
            continue
        j = int(np.argmin(u @ u[i]))
        if j == i or j in used or u[i] @ u[j] > -1 + 1e-9:
            raise ProblemError("tether.topology", "the dynamic tether's taut phase needs arms in opposite pairs"
                                                  " (the 'x')")
        pairs.append((i, j))
        used |= {i, j}
    return pairs


def get_nlp(model, N, objective, settings, integrator, taut_all: bool = False,
            known_target: bool = False) -> ApproachNLP:
    """The cached :class:`ApproachNLP` of this structure (``taut_all``: quasi-static arms taut over
    the whole approach, which drops the groups that would be redundant or free; ``known_target``:
    fixed final time and an explicit step, so the uncontrolled target's trajectory is computed
    ahead and fixed instead of solved for)."""
    taut_all = bool(taut_all) and model.arms
    known_target = bool(known_target) and integrator in ("rk4", "imex")
    key = ("approach", model.key, N, objective, integrator, settings.ipopt_key(), settings.expand, settings.map_mode,
           taut_all, known_target)
    return CACHE.get(key, lambda: ApproachNLP(model, N, objective, settings, integrator, taut_all, known_target))


def _state_names(model) -> list[str]:
    names = []
    for kind in ("node_pos", "node_vel"):
        names += [f"{kind}[{i}].{c}" for i in range(model.nodes) for c in "xyz"]
    names += [f"target_pos.{c}" for c in "xyz"] + [f"target_vel.{c}" for c in "xyz"]
    names += [f"target_quat.{c}" for c in "wxyz"] + [f"target_omega.{c}" for c in "xyz"]
    names += [f"tension[{e}]" for e in range(model.n_tension)]
    return names


def _target_track(problem, t: np.ndarray, n: float) -> np.ndarray:
    """The uncontrolled target at times ``t``: ``(len(t), 13)`` position, velocity (HCW at mean
    motion ``n``), attitude and inertial rate (:func:`target_attitude`), the model's layout."""
    r0 = np.concatenate([problem.target.position_m, problem.target.velocity_m_s]).astype(float)
    t = np.asarray(t, float)
    out = np.zeros((len(t), 13))
    for k, tk in enumerate(t):
        out[k, :6] = hcw_stm(n, tk) @ r0
    out[:, 6:10], out[:, 10:13] = target_attitude(problem, t)
    return out


def approach(problem, solver=None, *, warm_start: Plan | None = None, settings: SolverSettings | None = None,
             raise_on_fail: bool = True) -> Plan:
    """Plan the approach of ``problem.approach`` (see the module docstring) -> :class:`Plan`.

    ``solver``: a solver file path, a mapping of its shape, or ``None`` (defaults).
    ``warm_start``: a previous Plan of the same structure (primal point and multipliers reused).
    Raises :class:`~tetheropt.errors.PlanFailed` (IPOPT's status, the violated constraint groups).
    """
    a = problem.approach
    if a is None:
        raise ProblemError("approach", "the problem has no [approach] section")
    st = settings or load_solver(solver)
    N = st.intervals or a.intervals
    free = isinstance(a.duration_s, tuple)
    Tlo, Thi = (a.duration_s if free else (a.duration_s, a.duration_s))
    model = model_for(problem, st, Thi / N)
    integrator = st.integrator if st.integrator != "auto" else ("radau" if model.tethered else "rk4")
    n_taut = taut_intervals(problem, N, model)
    t_build = time.perf_counter()
    nlp = get_nlp(model, N, a.objective, st, integrator, taut_all=n_taut == N, known_target=not free)
    build_s = time.perf_counter() - t_build
    ms = nlp.ms
    R = model.robots
    n_orb = problem.orbit.mean_motion_rad_s
    pm = model.params(n_orb)  # this problem's numbers, not the cached model's

    d = approach_direction(problem)
    basis = formation_basis(d)
    e1, e2 = basis[0], basis[1]
    target0 = _target_track(problem, np.zeros(1), n_orb)[0]  # (the attitude normalised, the inertial rate)
    hub0 = np.asarray(problem.target.position_m, float) + np.asarray(a.start_position_m, float)
    vel0 = np.asarray(problem.target.velocity_m_s, float) + np.asarray(a.start_velocity_m_s, float)
    x0 = model.formation_state(hub0, vel0, d, target0[:3], target0[3:6], target0[6:10], target0[10:])
    if model.tethered:  # the reduced tether at rest in its smoothed law's equilibrium length
        x0 = tether_at_tension(model, x0, corner_factor(model) * a.arm_tension_n if n_taut == N else 0.0)

    Lc = max(float(np.linalg.norm(a.start_position_m)), 10.0 * model.arm_length_m, 1.0)
    Vc = max(a.capture_speed_m_s, float(np.linalg.norm(a.start_velocity_m_s)), 1.0)
    xs = np.ones(model.nx)
    xs[model.slices["node_pos"]] = Lc
    xs[model.slices["node_vel"]] = Vc
    xs[model.slices["target_pos"]] = Lc
    xs[model.slices["target_vel"]] = Vc
    ds = MultipleShooting.defect_scale(model, xs)  # rows: absolute states (mass-weighted)
    if ms.coordinates is not None:  # formation coordinates: offsets from the centroid, in metres and m/s
        n3 = 3 * model.nodes
        c = slice(3 * (R - 1), 3 * R)
        cen = xs[c].copy(), xs[n3:n3 + 3 * R][c].copy()
        xs[0:n3] = model.arm_length_m
        xs[n3:2 * n3] = 1.0
        xs[c], xs[n3 + 3 * (R - 1):n3 + 3 * R] = cen
        # the tether nodes' rows: kinematics in metres of offset; momentum as a force balance
        # (m Δv − dt ΣF, mass relative to the heaviest node, per m/s)
        wm = model.node_mass_kg / model.node_mass_kg.max()
        ds[3 * R:n3] = model.arm_length_m
        ds[n3 + 3 * R:2 * n3] = 1.0 / np.repeat(wm[R:], 3)
    if model.compliant:  # tension states in units of the arm tension; their rows in metres of that tension's stretch
        Ts = max(a.arm_tension_n, 1e-2)
        xs[model.slices["tension"]] = Ts
        ds[model.slices["tension"]] = Ts / np.array([e.stiffness_n_m for e in model.elements]) * TENSION_ROW_SCALE
    if model.slaved:  # slaved tether nodes: force balances (N, in units of the tension) and velocity rows (m/s)
        n3 = 3 * model.nodes
        ds[3 * R:n3] = max(a.arm_tension_n, 1e-2)
        ds[n3 + 3 * R:2 * n3] = 1.0
    Pe = np.concatenate([d, e1, e2, [a.standoff_m, a.capture_speed_m_s]])
    tension = np.zeros(N)
    tension[N - n_taut:] = a.arm_tension_n
    P = np.concatenate([pm, xs, ds, Pe, tension])

    # bounds on w
    nx, nu, ns = model.nx, model.nu, nlp.ns
    Fmax = problem.robots.max_thrust_n * a.thrust_fraction  # the plan's bound (approach.thrust_fraction)
    lbx = np.full(ms.nw, -np.inf)
    ubx = np.full(ms.nw, np.inf)
    lbx[0:nx] = ubx[0:nx] = ms.encode(x0, xs)
    o = ms.offsets
    lbx[o["U"]:o["U"] + N * nu] = -Fmax
    ubx[o["U"]:o["U"] + N * nu] = Fmax
    if ns:
        lbx[o["S"]:o["S"] + N * ns] = 0.0
        ubx[o["S"]:o["S"] + N * ns] = Fmax
    lbx[o["T"]], ubx[o["T"]] = Tlo, Thi
    if nlp.known_target:  # the target's trajectory under the same discrete step, fixed (its rows are left out)
        tsl = np.r_[model.slices["target_pos"].start:model.slices["target_omega"].stop]
        xk = x0.copy()
        zero_u = np.zeros(nu)
        for k in range(1, N + 1):
            xk = np.array(model.step(xk, zero_u, pm, Thi / N)).ravel()  # (target rows: independent of the rest)
            lbx[k * nx + tsl] = ubx[k * nx + tsl] = xk[tsl] / xs[tsl]
    if nlp.taut_all and N > 1 and not nlp.n_dyn_shape:  # the 'x' rigid at its corners on x_1 … x_{N−1} (offset slots of robots 0..R−2)
        stretch = 1.0
        if model.tethered:  # the chord at which every element carries the arm tension (tether_at_tension)
            xt = tether_at_tension(model, model.formation_state(np.zeros(3), np.zeros(3), d),
                                   corner_factor(model) * a.arm_tension_n)
            stretch = float(np.linalg.norm(xt[0:3])) / model.arm_length_m
        corners = stretch * (model.robot_offsets_m @ basis)[: R - 1].ravel() / xs[0:3 * (R - 1)]
        for k in range(1, N):
            lbx[k * nx:k * nx + 3 * (R - 1)] = ubx[k * nx:k * nx + 3 * (R - 1)] = corners

    # bounds on g
    lbg = np.zeros(ms.ng)
    ubg = np.zeros(ms.ng)
    base, npath = ms.path_block
    blk_l = np.zeros((N, npath))
    blk_u = np.zeros((N, npath))
    col = 0
    k0 = max(N - n_taut - 1, 0)  # first path row of the taut phase (row k holds x_{k+1})
    blk_l[:, col:col + R], blk_u[:, col:col + R] = 0.0, Fmax ** 2
    col += R
    if ns:
        blk_l[:, col:col + R], blk_u[:, col:col + R] = 0.0, np.inf
        col += R
    K = nlp.n_keepout
    blk_l[:, col:col + K], blk_u[:, col:col + K] = a.keep_out_radius_m ** 2, np.inf
    blk_l[-1, col:col + K] = -np.inf  # "before arrival": not at the arrival node
    col += K
    if nlp.E:
        # dynamic tether: each element below its breaking strain. Quasi-static arms: an arm carries
        # no tension in the model, so its chord may not exceed L by more than the stretch the robots'
        # thrusters could hold against it (F_max/EA, 5e-5 for the LEO problem); the breaking strain
        # (12 %) would let the plan stretch a 2 m arm by up to 24 cm, which the real tether resists with kN
        ub = model.breaking_strain if model.tethered else \
            problem.robots.max_thrust_n / (problem.tether.E_pa * problem.tether.area_m2)
        blk_l[:, col:col + nlp.E], blk_u[:, col:col + nlp.E] = -np.inf, ub
        col += nlp.E
    if nlp.n_tension_rows:  # dynamic tether: tension >= T on the taut phase's states (arrival included)
        E = nlp.n_tension_rows
        blk_l[:, col:col + E], blk_u[:, col:col + E] = -np.inf, np.inf
        if n_taut:
            blk_l[N - n_taut:, col:col + E] = a.arm_tension_n * (TENSION_FLOOR if model.compliant and nlp.taut_all
                                                                  else 1.0)
        col += E
    if nlp.n_dyn_shape:  # x_1 … x_{N−1} in the 'x' shape (x_N: the arrival rows); pairs at the tension
        ns_ = nlp.n_dyn_shape
        blk_l[:, col:col + ns_], blk_u[:, col:col + ns_] = -np.inf, np.inf
        blk_l[:N - 1, col:col + ns_] = blk_u[:N - 1, col:col + ns_] = 0.0
        col += ns_
        npr = nlp.n_pair_rows
        blk_l[:, col:col + npr] = blk_u[:, col:col + npr] = a.arm_tension_n
        col += npr
    if nlp.n_taut_rows:
        # taut phase, states x_{N−n_taut} … x_{N−1} (path row k holds x_{k+1}; x_N: the arrival
        # rows): the 'x' rigid and open, each robot at its corner of the rest shape from the
        # centroid, so each arm at its length L (an arm carrying T stretches by T/EA ~ 1e-5 of it).
        # Held exactly, not in the taut window: in a window the robots would fall inwards under T
        # (a slack arm pulling); and only the shape, not the chords: with the chords alone the
        # optimiser spins the 'x' so that T is centripetal (less outward thrust) and arrives after a
        # half flip. The relative velocities are 0 where the phase opens (else the robots bounce
        # between the nodes); held at every node they would be redundant (and degenerate).
        nr = nlp.n_taut_rows
        ncol = 2 * nr if nlp.taut_vel else nr
        blk_l[:, col:col + ncol], blk_u[:, col:col + ncol] = -np.inf, np.inf
        if n_taut:
            blk_l[k0:N - 1, col:col + nr] = blk_u[k0:N - 1, col:col + nr] = 0.0
            if N - n_taut >= 1:  # (a phase from t = 0 opens at the start state, at rest in its shape)
                blk_l[k0, col + nr:col + 2 * nr] = blk_u[k0, col + nr:col + 2 * nr] = 0.0
        col += ncol
    lbg[base:base + N * npath] = blk_l.ravel()
    ubg[base:base + N * npath] = blk_u.ravel()
    # terminal: the radial shape rows are the window [(1 - tol), 1]
    rows_term = base + N * npath
    rad0 = rows_term + (3 if model.tethered else 0) + nlp.n_shape_eq
    lbg[rad0:rad0 + R] = 1.0 - a.taut_tolerance
    ubg[rad0:rad0 + R] = 1.0 + (model.breaking_strain if model.compliant else 0.0)  # (a taut exact-law arm is
    # longer than L by T L/EA; the strain rows bound it)

    # initial guess
    init_info = {}
    if warm_start is not None:
        if warm_start.w.shape != (ms.nw,) or warm_start.lam_g.shape != (ms.ng,):
            raise ProblemError("warm_start", f"plan has another structure ({warm_start.w.shape[0]} variables,"
                                             f" this problem {ms.nw})")
        w0, lam_g0, lam_x0 = warm_start.w.copy(), warm_start.lam_g, warm_start.lam_x
        if st.warm_predictor and not model.tethered:  # first-order parametric-sensitivity predictor
            # (MultipleShooting.predict). Not on the dynamic tether: there (stiff nonlinear stage rows)
            # IPOPT took 142 iterations from the prediction against 2 from the plain warm start
            # (N = 50, M = 0, measured)
            t_pred = time.perf_counter()
            w0, lam_g0, lam_x0 = ms.predict(w0=w0, lam_g0=lam_g0, lam_x0=lam_x0, P=P, lbx=lbx, ubx=ubx,
                                            lbg=lbg, ubg=ubg)
            init_info = {"predictor_s": time.perf_counter() - t_pred}
        w0[0:nx] = ms.encode(x0, xs)
    else:
        geo = tension * (corner_factor(model) if model.tethered and nlp.taut_all else 1.0)
        if model.tethered and st.dynamic_init == "quasi-static":
            t_init = time.perf_counter()
            init = approach(problem, settings=dataclasses.replace(st, tether_model="quasi-static", integrator="auto"),
                            raise_on_fail=False)
            init_info = {"init_plan_s": time.perf_counter() - t_init, "init_plan_iterations": init.iterations,
                         "init_plan_status": init.status}
            w0 = _guess_from_plan(problem, model, nlp, init, x0, xs, d, N, geo)
        else:
            w0 = _initial_guess(problem, model, nlp, x0, xs, d, Tlo, Thi, N, Fmax, geo)
        lam_g0 = lam_x0 = None
        if st.cold_predictor and not model.tethered and a.objective == "energy" and not free:
            # the predictor's Newton step from the guess with no multipliers: the equality-constrained
            # optimum (the LTI step and ∫|F|² make it a QP) with the violated rows made active; IPOPT
            # then starts at a converged point's barrier level (0 iterations on the shipped problems,
            # where the cold solve took 9-14, and 115 at N = 200 for 14.5 m/s)
            t_pred = time.perf_counter()
            w_guess = w0
            w0, lam_g0, lam_x0 = ms.predict(w0=w0, lam_g0=np.zeros(ms.ng), lam_x0=np.zeros(ms.nw), P=P, lbx=lbx,
                                            ubx=ubx, lbg=lbg, ubg=ubg)
            init_info = {**init_info, "cold_predictor_s": time.perf_counter() - t_pred}

    res = ms.solve(P=P, w0=w0, lbx=lbx, ubx=ubx, lbg=lbg, ubg=ubg, lam_g0=lam_g0, lam_x0=lam_x0)
    if "cold_predictor_s" in init_info and not res.success:  # IPOPT failed from it: the plain cold solve
        t_pred = res.solve_s
        res = ms.solve(P=P, w0=w_guess, lbx=lbx, ubx=ubx, lbg=lbg, ubg=ubg, lam_g0=None, lam_x0=None)
        res.solve_s += t_pred
        init_info["predictor_fallback"] = True
    if warm_start is not None and "predictor_s" in init_info and not res.success:  # the predictor misled IPOPT: plain warm start
        t_pred = res.solve_s
        w0 = warm_start.w.copy()
        w0[0:nx] = ms.encode(x0, xs)
        res = ms.solve(P=P, w0=w0, lbx=lbx, ubx=ubx, lbg=lbg, ubg=ubg, lam_g0=warm_start.lam_g,
                       lam_x0=warm_start.lam_x)
        res.solve_s += t_pred
        init_info["predictor_fallback"] = True
    plan = _make_plan(problem, model, nlp, res, xs, P, build_s, d, integrator, st, n_taut)
    plan.meta.update(init_info)
    if not res.success and raise_on_fail:
        T = Thi
        dv_need = float(np.linalg.norm(a.capture_speed_m_s * d + problem.target.velocity_m_s - vel0))
        dv_cap = Fmax / model.node_mass_kg[0] * T
        hint = ""
        if dv_need > dv_cap:
            bound = f"robots.max_thrust_n = {problem.robots.max_thrust_n:g} N" + (
                f" × approach.thrust_fraction = {a.thrust_fraction:g}" if a.thrust_fraction < 1 else "")
            hint = (f"the arrival needs Δv ≥ {dv_need:.3g} m/s per robot but {bound}"
                    f" gives at most {dv_cap:.3g} m/s in {T:g} s")
        raise_failed(ms, res, lbg, ubg, plan, hint)
    return plan


def tether_at_tension(model, x, tension_n: float) -> np.ndarray:
    """``x`` with the reduced tether's arms straightened about the hub so that every element, at
    rest, carries ``tension_n`` in the smoothed law: ``k s softplus(δ/s) = T`` ⇒ ``δ = s ln(e^(T/ks) − 1)``
    (``T = 0``: 1e-9 of ``k s``, i.e. slack by ``20.7 s``; the smoothed tether at its rest length
    carries ``k s ln 2``, several N for the shipped cord)."""
    x = np.array(x, float)
    e = model.elements[0]
    ks = e.stiffness_n_m * model.smoothing_m
    y = max(float(tension_n), 1e-9 * ks) / ks
    delta = model.smoothing_m * (math.log(math.expm1(y)) if y < 30 else y)
    if model.compliant:  # compliance form: a taut element obeys the exact law T = k δ; slack ones the smoothed one
        if tension_n > 0:
            delta = float(tension_n) / e.stiffness_n_m
        x[model.slices["tension"]] = max(float(tension_n), 1e-9 * ks)
    scale = 1.0 + delta / e.rest_length_m
    pos = x[model.slices["node_pos"]].reshape(model.nodes, 3)
    hub = pos[model.hub].copy()
    pos[:] = hub + (pos - hub) * scale
    x[model.slices["node_pos"]] = pos.ravel()
    return x


def taut_intervals(problem, N: int, model) -> int:
    """Shooting intervals of the taut phase: the last ``approach.taut_phase_s`` rounded up to whole
    intervals of the shortest admissible duration (0 without tether arms or tension)."""
    a = problem.approach
    if not model.arms or a.arm_tension_n <= 0:
        return 0
    if a.taut_phase_s == "all":
        return N
    if a.taut_phase_s <= 0:
        return 0
    Tlo = a.duration_s[0] if isinstance(a.duration_s, tuple) else a.duration_s
    return min(N, math.ceil(a.taut_phase_s * N / Tlo - 1e-9))


def _initial_guess(problem, model, nlp, x0, xs, d, Tlo, Thi, N, Fmax, tension) -> np.ndarray:
    """Cubic (Hermite) hub path from start to arrival; the formation in its rest shape (dynamic
    tether: taut intervals at the length where each element carries ``tension``, slack ones shrunk
    into the taut window); Radau stages on the same path at their collocation times; thrust =
    what that path needs (plus the arm tension, outward, in the taut phase), clipped."""
    a = problem.approach
    T = 0.5 * (Tlo + Thi)
    t = np.linspace(0.0, T, N + 1)
    n = problem.orbit.mean_motion_rad_s
    tgt = _target_track(problem, t, n)
    hub0 = x0[model.slices["node_pos"]].reshape(model.nodes, 3)
    h0 = hub0[model.hub] if model.tethered else hub0[: model.robots].mean(axis=0) - 0.0
    if not model.tethered:
        h0 = np.asarray(problem.target.position_m, float) + np.asarray(a.start_position_m, float)
    v0 = x0[model.slices["node_vel"]][:3]
    h1 = tgt[-1, :3] - a.standoff_m * d
    v1 = tgt[-1, 3:6] + a.capture_speed_m_s * d
    shrink = 1.0 - 0.5 * a.taut_tolerance

    def states_at(tt, ten):
        """Formation states along the cubic hub path at times ``tt`` (``ten``: arm tension there)."""
        s = np.asarray(tt, float) / T
        h00, h10, h01, h11 = 2 * s**3 - 3 * s**2 + 1, s**3 - 2 * s**2 + s, -2 * s**3 + 3 * s**2, s**3 - s**2
        hub = h00[:, None] * h0 + h10[:, None] * T * v0 + h01[:, None] * h1 + h11[:, None] * T * v1
        dh00, dh10, dh01, dh11 = 6 * s**2 - 6 * s, 3 * s**2 - 4 * s + 1, -6 * s**2 + 6 * s, 3 * s**2 - 2 * s
        hubv = (dh00[:, None] * h0 + dh10[:, None] * T * v0 + dh01[:, None] * h1 + dh11[:, None] * T * v1) / T
        tg = _target_track(problem, tt, n)
        out = np.zeros((len(s), model.nx))
        for k in range(len(s)):
            xk = model.formation_state(hub[k], hubv[k], d, tg[k, :3], tg[k, 3:6], tg[k, 6:10], tg[k, 10:])
            if model.tethered and ten[k] > 0:  # taut: each element at its tension's length
                xk = tether_at_tension(model, xk, ten[k])
            elif model.tethered:
                pos = xk[model.slices["node_pos"]].reshape(model.nodes, 3)
                pos[:] = hub[k] + (pos - hub[k]) * shrink
                xk[model.slices["node_pos"]] = pos.ravel()
            out[k] = xk
        return out, hub, hubv

    X, hub, hubv = states_at(t, np.concatenate([[tension[0] if N else 0.0], tension]))
    X[0] = x0
    acc = np.diff(hubv, axis=0) / np.diff(t)[:, None]
    m = model.node_mass_kg[0]
    F = np.zeros((N, model.robots, 3))
    off = model.robot_offsets_m @ formation_basis(d)
    out = off / np.maximum(np.linalg.norm(off, axis=1, keepdims=True), 1e-12)
    for k in range(N):
        r, v = hub[k], hubv[k]
        grav = np.array([3 * n * n * r[0] + 2 * n * v[1], -2 * n * v[0], -n * n * r[2]])
        f = m * (acc[k] - grav) + tension[k] * out
        nf = np.linalg.norm(f, axis=1, keepdims=True)
        F[k] = f * np.minimum(1.0, 0.95 * Fmax / np.maximum(nf, 1e-300))
    parts = [nlp.ms.encode(X, xs).ravel(), F.reshape(N, -1).ravel()]
    if nlp.ns:
        parts.append(np.linalg.norm(F, axis=2).ravel() + 1e-3 * Fmax)
    if nlp.ms.nc:  # Radau stages: the same path at the collocation points
        from ..symbolic.model import RADAU_IIA
        c = RADAU_IIA[model.radau_stages][1][:-1]
        st = np.stack([states_at(t[:-1] + cj * (T / N), tension)[0] for cj in c], axis=1)  # (N, stages-1, nx)
        parts.append(nlp.ms.encode(st, xs).ravel())
    parts.append([T])
    return np.concatenate(parts)


def tether_equilibrium(model, x, accel, iters: int = 30, hold_tension: float | None = None) -> np.ndarray:
    """``x`` with the tether nodes (hub and interior) moved to their quasi-static force balance
    while the whole formation accelerates at ``accel`` (m/s², the robots held where ``x`` has
    them): each tether node's elements, at the exact taut law ``T = k δ``, supply ``m_i·accel``
    (the hub trailing behind the robots' plane: the slaved, massless-limit nodes of a singular
    perturbation). Newton on the ``3·(nodes − robots)`` balance equations from ``x``; the tension
    states (compliance form) set to ``k δ``. At the straight, unaccelerated shape a stretch is
    only second order in a node's sideways offset, so a guess there gives IPOPT a singular
    tension linearisation; at the balance it does not."""
    x = np.array(x, float)
    R, nodes = model.robots, model.nodes
    pos = x[model.slices["node_pos"]].reshape(nodes, 3).copy()
    free = np.arange(R, nodes)
    mass = model.node_mass_kg
    acc = np.asarray(accel, float)
    els = model.elements

    def forces(P):
        F = -mass[:, None] * acc[None, :]
        Ten = np.zeros(len(els))
        for ie, e in enumerate(els):
            r = P[e.j] - P[e.i]
            ell = np.linalg.norm(r)
            Ten[ie] = e.stiffness_n_m * (ell - e.rest_length_m)
            F[e.i] += Ten[ie] * r / ell
            F[e.j] -= Ten[ie] * r / ell
        return F, Ten

    outer = [max(ie for ie, e in enumerate(els) if e.arm == a_) for a_ in range(R)]
    for _ in range(iters):
        F, Ten = forces(pos)
        res = F[free].ravel()
        if hold_tension is not None:  # the robots slide along their elements until those carry hold_tension
            moved = 0.0
            for a_ in range(R):
                e = els[outer[a_]]
                r = pos[e.j] - pos[e.i]
                dl = (hold_tension - Ten[outer[a_]]) / e.stiffness_n_m
                pos[e.j] += dl * r / np.linalg.norm(r)
                moved = max(moved, abs(dl))
            if moved > 1e-15:
                F, Ten = forces(pos)
                res = F[free].ravel()
        elif np.abs(res).max() < 1e-13:
            break
        J = np.zeros((res.size, res.size))  # finite differences are too coarse at k ~ 1e4: analytic
        idx = {n: i for i, n in enumerate(free)}
        for ie, e in enumerate(els):
            r = pos[e.j] - pos[e.i]
            ell = np.linalg.norm(r)
            u = r / ell
            K = e.stiffness_n_m * np.outer(u, u) + (Ten[ie] / ell) * (np.eye(3) - np.outer(u, u))  # dF_i/dr
            for a, sa in ((e.i, 1.0), (e.j, -1.0)):
                if a not in idx:
                    continue
                for b, sb in ((e.j, 1.0), (e.i, -1.0)):  # F_a = sa T u, r = P_j − P_i
                    if b in idx:
                        J[3 * idx[a]:3 * idx[a] + 3, 3 * idx[b]:3 * idx[b] + 3] += sa * sb * K
        step = np.linalg.solve(J, -res)
        pos[free] += step.reshape(-1, 3)
    F, Ten = forces(pos)
    x[model.slices["node_pos"]] = pos.ravel()
    if model.compliant:
        x[model.slices["tension"]] = Ten
    return x


def _guess_from_plan(problem, model, nlp, init, x0, xs, d, N, tension) -> np.ndarray:
    """Initial guess of the dynamic tether from a converged quasi-static plan ``init`` of the same
    intervals: the formation's centroid path and the thrust from it, the tether in its rest shape
    about the centroid (hub there, interior nodes on the straight chords) at the length where each
    element carries the interval's ``tension`` (the quasi-static arm tension: its equilibrium), the
    tension states at that tension, Radau stages on the cubic Hermite interpolant of the centroid's
    position and velocity between the nodes. A start at a near-feasible, near-optimal point."""
    R = model.robots
    rob = init.x[:, 0:3 * R].reshape(N + 1, R, 3)
    n3q = 3 * len(init.node_mass_kg)  # (the quasi-static plan's node slots)
    robv = init.x[:, n3q:n3q + 3 * R].reshape(N + 1, R, 3)
    c, cv = rob.mean(axis=1), robv.mean(axis=1)
    t = init.t
    n = problem.orbit.mean_motion_rad_s
    ten = np.concatenate([[tension[0] if N else 0.0], tension])

    def state(pos, vel, tg, T):
        xk = model.formation_state(pos, vel, d, tg[:3], tg[3:6], tg[6:10], tg[10:])
        return tether_at_tension(model, xk, T)

    # the formation's acceleration on each interval (the thrust over the total mass: the tether is internal)
    acc = init.thrust.sum(axis=1) / model.node_mass_kg.sum()
    tg = _target_track(problem, t, n)
    X = np.stack([state(c[k], cv[k], tg[k], ten[k]) for k in range(N + 1)])
    for k in range(1, N + 1):
        if ten[k] > 0:
            X[k] = tether_equilibrium(model, X[k], acc[k - 1], hold_tension=ten[k] if nlp.n_pair_rows else None)
    X[0] = x0
    parts = [nlp.ms.encode(X, xs).ravel(), init.thrust.reshape(N, -1).ravel()]
    if nlp.ns:
        parts.append(np.linalg.norm(init.thrust, axis=2).ravel() + 1e-6)
    if nlp.ms.nc:
        from ..symbolic.model import RADAU_IIA
        cc = RADAU_IIA[model.radau_stages][1][:-1]
        h = np.diff(t)
        st = np.zeros((N, len(cc), model.nx))
        for j, sj in enumerate(cc):
            h00, h10, h01, h11 = 2 * sj**3 - 3 * sj**2 + 1, sj**3 - 2 * sj**2 + sj, -2 * sj**3 + 3 * sj**2, sj**3 - sj**2
            d00, d10, d01, d11 = 6 * sj**2 - 6 * sj, 3 * sj**2 - 4 * sj + 1, -6 * sj**2 + 6 * sj, 3 * sj**2 - 2 * sj
            pj = h00 * c[:-1] + h10 * h[:, None] * cv[:-1] + h01 * c[1:] + h11 * h[:, None] * cv[1:]
            vj = (d00 * c[:-1] + d01 * c[1:]) / h[:, None] + d10 * cv[:-1] + d11 * cv[1:]
            tgj = _target_track(problem, t[:-1] + sj * h, n)
            for k in range(N):
                st[k, j] = state(pj[k], vj[k], tgj[k], tension[k])
                if tension[k] > 0:
                    st[k, j] = tether_equilibrium(model, st[k, j], acc[k],
                                                  hold_tension=tension[k] if nlp.n_pair_rows else None)
        parts.append(nlp.ms.encode(st, xs).ravel())
    parts.append([t[-1]])
    return np.concatenate(parts)


def _make_plan(problem, model, nlp, res, xs, P, build_s, d, integrator, st, n_taut=0) -> Plan:
    ms = nlp.ms
    N, nx, nu = ms.N, ms.nx, ms.nu
    w = res.w
    X = ms.decode(w[0:(N + 1) * nx].reshape(N + 1, nx), xs)
    o = ms.offsets
    U = w[o["U"]:o["U"] + N * nu].reshape(N, model.robots, 3)
    T = float(w[o["T"]])
    t = np.linspace(0.0, T, N + 1)
    settings = dict(model.settings)
    settings.update({"intervals": N, "integrator": integrator, "solver_file": st.source,
                     "ipopt": {k: v for k, v in st.ipopt.items()}})
    a = problem.approach
    meta = {"direction": d.tolist(), "standoff_m": a.standoff_m, "capture_speed_m_s": a.capture_speed_m_s,
            "keep_out_radius_m": a.keep_out_radius_m, "taut_tolerance": a.taut_tolerance,
            "max_thrust_n": problem.robots.max_thrust_n, "thrust_fraction": a.thrust_fraction,
            "plan_max_thrust_n": problem.robots.max_thrust_n * a.thrust_fraction, "mean_motion_rad_s": problem.orbit.mean_motion_rad_s,
            "start_position_m": list(a.start_position_m), "start_velocity_m_s": list(a.start_velocity_m_s),
            "free_final_time": isinstance(a.duration_s, tuple), "hub_node": model.hub,
            "node_count": model.nodes, "yaw_deg": problem.initial.yaw_deg,
            "taut_phase_s": a.taut_phase_s, "arm_tension_n": a.arm_tension_n, "taut_intervals": int(n_taut)}
    return Plan(t=t, x=X, thrust=U, settings=settings, objective_kind=a.objective, objective=res.f,
                status=res.status, success=res.success, iterations=res.iterations, build_s=build_s,
                solve_s=res.solve_s, warm=res.warm, kind="approach", problem_name=problem.name, meta=meta,
                state_names=_state_names(model), node_mass_kg=model.node_mass_kg.copy(), w=res.w,
                lam_g=res.lam_g, lam_x=res.lam_x, P=P, problem=problem.to_dict())


__all__ = ["ApproachNLP", "PlanFailed", "approach", "approach_direction", "get_nlp", "model_for", "taut_intervals"]
