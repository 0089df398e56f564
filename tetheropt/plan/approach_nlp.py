"""The approach problem's NLP: the model, the transcription and the numbers of one solve.

:func:`model_for` builds (and caches) the :class:`~tetheropt.symbolic.FormationModel` of a
problem's structure; :class:`ApproachNLP` writes the path, terminal and objective rows of
:mod:`tetheropt.plan.approach` (its module docstring lists them by group) over a
:class:`~tetheropt.plan.transcription.MultipleShooting`, cached by structure (:func:`get_nlp`);
:func:`approach_numbers` gives one problem's numbers for it: the start state, the scaling, the
parameter vector and the bounds on the variables and the rows.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import casadi as ca
import numpy as np

from ..errors import ProblemError
from ..orbit import inertial_rate, is_isotropic
from ..symbolic import FormationModel, drag_constants, target_inertia
from ..topology import formation_basis
from .initial_guess import corner_factor, tether_at_tension
from .solver import SolverSettings
from .target import target_track
from .transcription import CACHE, MultipleShooting

_MODELS: dict = {}
TENSION_ROW_SCALE = 1.0  # compliance rows divided by this × (tension scale)/k
TENSION_FLOOR = 0.5  # compliance form, rigid 'x' at the corners where each element carries arm_tension_n: rows T >= this × it
ATTITUDE_STEP_RAD = 0.05  # anisotropic target: RK4 substeps of its rotation turn it by at most this


def clear_models() -> None:
    """Forget the models :func:`model_for` built (their next use builds them again)."""
    _MODELS.clear()


def duration_bounds(problem) -> tuple[float, float]:
    """The approach's duration range ``(T_lo, T_hi)`` (equal for a fixed duration)."""
    d = problem.approach.duration_s
    return (d[0], d[1]) if isinstance(d, tuple) else (d, d)


def model_for(problem, settings: SolverSettings, dt_max: float) -> FormationModel:
    """A cached :class:`FormationModel` for the problem's structure and the settings."""
    sub = settings.substeps
    qs = settings.tether_model == "quasi-static"
    if sub == "auto":
        # RK4 substeps: rate·dt <= 0.2. Without tether dynamics the step propagates the target's
        # attitude on its own (the model's attitude step): only the orbit rate counts, and the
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
           settings.norm_eps_m, settings.radau_stages, settings.tether_form, problem.robots.mass_kg, t.E_pa, t.rho_kg_m3, t.damping_law, t.diameter_m, t.arm_length_m,
           problem.initial.yaw_deg, t.nodes, tuple(np.round(J, 12).ravel()), att, _drag_key(problem))
    if key not in _MODELS:
        _MODELS[key] = FormationModel(problem, settings.tether_nodes_per_arm, substeps=sub,
                                      smoothing_m=settings.smoothing_m, norm_eps_m=settings.norm_eps_m,
                                      quasi_static=qs, radau_stages=settings.radau_stages,
                                      tether_form=settings.tether_form, attitude_substeps=att)
    return _MODELS[key]


def _drag_key(problem):
    """The model's drag constants as a cache key (``symbolic.drag_constants``)."""
    d = drag_constants(problem)
    return tuple(sorted(d.items())) if d else None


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


def state_names(model) -> list[str]:
    """Names of the model's state entries, in its layout (the plan file's ``state_names``)."""
    names = []
    for kind in ("node_pos", "node_vel"):
        names += [f"{kind}[{i}].{c}" for i in range(model.nodes) for c in "xyz"]
    names += [f"target_pos.{c}" for c in "xyz"] + [f"target_vel.{c}" for c in "xyz"]
    names += [f"target_quat.{c}" for c in "wxyz"] + [f"target_omega.{c}" for c in "xyz"]
    names += [f"tension[{e}]" for e in range(model.n_tension)]
    return names


@dataclass
class ApproachNumbers:
    """The numbers of one solve of an :class:`ApproachNLP`: all that changes between problems of one
    structure. ``x0`` the start state, ``xs`` the state scale (decision variables ``x/xs`` in the
    transcription's coordinates), ``P`` the parameter vector (model parameters, ``xs``, the defect
    rows' scale, the extra parameters ``[d, e1, e2, standoff, capture speed]``, the arm tension per
    interval), the bounds ``lbx, ubx`` on ``w`` and ``lbg, ubg`` on ``g``, ``tension (N,)`` the arm
    tension of each interval, ``f_max`` the plan's thrust bound, ``t_lo, t_hi`` the duration range."""
    x0: np.ndarray
    xs: np.ndarray
    P: np.ndarray
    lbx: np.ndarray
    ubx: np.ndarray
    lbg: np.ndarray
    ubg: np.ndarray
    tension: np.ndarray
    f_max: float
    t_lo: float
    t_hi: float


def start_state(problem, model, d, n_taut: int, N: int) -> np.ndarray:
    """The formation at ``approach.start_*`` (relative to the target), its rest shape with plane
    normal ``d``, the target at t = 0; the reduced tether at its rest length in the smoothed law (the
    taut-over-the-whole-approach 'x' at the corner tension)."""
    a = problem.approach
    target0 = target_track(problem, np.zeros(1), problem.orbit.mean_motion_rad_s)[0]  # (the attitude normalised, the inertial rate)
    hub0 = np.asarray(problem.target.position_m, float) + np.asarray(a.start_position_m, float)
    vel0 = np.asarray(problem.target.velocity_m_s, float) + np.asarray(a.start_velocity_m_s, float)
    x0 = model.formation_state(hub0, vel0, d, target0[:3], target0[3:6], target0[6:10], target0[10:])
    if model.tethered:  # the reduced tether at rest in its smoothed law's equilibrium length
        x0 = tether_at_tension(model, x0, corner_factor(model) * a.arm_tension_n if n_taut == N else 0.0)
    return x0


def scales(problem, model, ms) -> tuple[np.ndarray, np.ndarray]:
    """``(xs, ds)``: the state scale of the decision variables and the row scale of the continuity
    defects (absolute states mass-weighted; in formation coordinates offsets in metres and m/s, the
    tether nodes' momentum rows as force balances; tension states in units of the arm tension)."""
    a = problem.approach
    R = model.robots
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
    return xs, ds


def approach_numbers(problem, model, nlp: ApproachNLP, n_taut: int, d) -> ApproachNumbers:
    """The numbers of ``problem`` for ``nlp`` (approach direction ``d``, ``n_taut`` taut intervals)."""
    a = problem.approach
    ms = nlp.ms
    N = ms.N
    pm = model.params(problem.orbit.mean_motion_rad_s)  # this problem's numbers, not the cached model's
    basis = formation_basis(d)
    e1, e2 = basis[0], basis[1]
    x0 = start_state(problem, model, d, n_taut, N)
    xs, ds = scales(problem, model, ms)
    Pe = np.concatenate([d, e1, e2, [a.standoff_m, a.capture_speed_m_s]])
    tension = np.zeros(N)
    tension[N - n_taut:] = a.arm_tension_n
    P = np.concatenate([pm, xs, ds, Pe, tension])
    Fmax = problem.robots.max_thrust_n * a.thrust_fraction  # the plan's bound (approach.thrust_fraction)
    Tlo, Thi = duration_bounds(problem)
    lbx, ubx = _variable_bounds(problem, model, nlp, x0, xs, pm, basis, d, Fmax, Tlo, Thi)
    lbg, ubg = _constraint_bounds(problem, model, nlp, n_taut, Fmax)
    return ApproachNumbers(x0=x0, xs=xs, P=P, lbx=lbx, ubx=ubx, lbg=lbg, ubg=ubg, tension=tension, f_max=Fmax,
                           t_lo=Tlo, t_hi=Thi)


def _variable_bounds(problem, model, nlp, x0, xs, pm, basis, d, Fmax, Tlo, Thi):
    """Bounds on ``w``: the start state fixed, the thrust box, the fuel slacks, the duration; the
    known target's trajectory fixed; the rigid 'x' of a taut phase over the whole approach."""
    a = problem.approach
    ms = nlp.ms
    N, R = ms.N, model.robots
    nx, nu, ns = model.nx, model.nu, nlp.ns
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
    return lbx, ubx


def _constraint_bounds(problem, model, nlp, n_taut, Fmax):
    """Bounds on ``g``: the path groups on each interval (the taut phase on its last ``n_taut``), the
    terminal window of the radial shape rows; the rest are equalities at 0."""
    a = problem.approach
    ms = nlp.ms
    N, R, ns = ms.N, model.robots, nlp.ns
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
    return lbg, ubg


__all__ = ["ATTITUDE_STEP_RAD", "TENSION_FLOOR", "TENSION_ROW_SCALE", "ApproachNLP", "ApproachNumbers",
           "approach_numbers", "arm_pairs", "clear_models", "duration_bounds", "get_nlp", "model_for", "scales",
           "start_state", "state_names", "taut_intervals"]
