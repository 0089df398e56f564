"""The OSQP linear time-varying MPC tracker (issue 4, DESIGN.md "Tracking (mpc/)").

What the tracker controls and observes
--------------------------------------
The robots only. Its state is the robots' positions and velocities *relative to the target*
(``y = [r_i − c, v_i − ċ]``, 6R numbers, robot by robot, positions first), measured by the
observation's ``robot_pos/robot_vel`` and ``target_pos/target_vel``. Tether nodes are not
observable on a real formation, so they are not estimated: the linearisation keeps only the
robots' block of the plan model's Jacobian (for the planner's default quasi-static or 'none'
models that block *is* the model; with a dynamic reduced tether the tether-node couplings are
dropped, i.e. treated as following the plan). The target is uncontrolled; its plan trajectory is
part of the reference.

Reference and linearisation (once per plan)
-------------------------------------------
The MPC grid is ``t_k = k·dt``, ``dt = 1/mpc.rate_hz``. The reference ``x_ref[k]`` is the plan's
model flown from the plan node at or before ``t_k`` under the plan's piecewise-constant thrust
``u_ref[k]`` (the plan's own interval); past the plan's end the reference coasts (zero thrust,
the passive capture). The discrete step ``x⁺ = Φ(x, u)`` of the plan's ``FormationModel`` is
linearised with CasADi Jacobians at every plan node ``(x_j, u_j)`` (and at the arrival state
with zero thrust, for the coast): ``A_j = ∂Φ/∂x``, ``B_j = ∂Φ/∂u`` (robots' blocks). Stage ``k``
of the horizon uses the linearisation of the plan interval holding ``t_k``. The deviation dynamics
``δy_{k+1} = A δy_k + B δu_k + c_k`` carry the exact defect ``c_k = y(Φ(x_ref[k], u_ref[k])) −
y(x_ref[k+1])`` (zero inside an interval; it absorbs the restart at plan nodes).

The QP (built once; OSQP set up once)
-------------------------------------
Variables ``z = [δy_0 … δy_N, δu_0 … δu_{N−1}, s_1 … s_N]``::

    min  Σ_{k<N} δy_kᵀ Q δy_k + δu_kᵀ R δu_k  +  δy_Nᵀ S δy_N  +  ρ Σ s       (all × ½ in OSQP's form)
    s.t. δy_0 = y_obs − y_ref[k0]                                             initial state
         δy_{k+1} − A_k δy_k − B_k δu_k = c_k                                 dynamics
         G (u_ref,k + δu_k) <= (1 − margin)·h·F_max       each robot          thrust polytope
         n_kᵀ (p_ref,k + δp_k) + s_k >= keep_out_radius    robots (+ hub ≈ centroid), t_k < T
         s_k >= 0

``S`` and the fallback gain ``K`` come from the discrete algebraic Riccati equation
(``control.dlqr(A_j, B_j, Q, R)``) of the interval of the terminal stage. ``G, h``: the
polyhedral inner approximation of each robot's thrust ball (:mod:`.polytope`). The keep-out
sphere is linearised about the plan node at the window's start, for all its stages (``n`` the unit
vector from the target to the point there; a horizon of a second barely turns it, and one normal
per window changes the matrix once per plan node instead of at every step): the half-space ``n·(p − c) >= R`` lies outside the sphere, so the
linear constraint is conservative; the slack with the L1 penalty ``ρ`` is exact (``s = 0``
whenever the hard constraint is feasible and ``ρ`` exceeds its multiplier) and keeps the QP
feasible always.

Per call only ``l, u`` change (initial state, defect window, thrust bounds, keep-out bounds) and,
when the horizon slides over a new plan node, the values of ``A`` (and the terminal block of
``P``) in their fixed sparsity pattern, and only the entries whose values changed. OSQP is warm
started from the prediction (``mpc.warm_start = "predict"``: the solution with no thrust or
keep-out row active, an affine function of the deviation, used when it satisfies every row, as it
is then the optimum) or else from the previous solution shifted by one stage. The per-step work
around OSQP's calls (deviation, bounds, prediction and its checks; the solution's check and the
command) is compiled (:mod:`.kernels`); OSQP is called through its C API where that binding
checks out (:mod:`.qp`). A status other than "solved" falls back
to ``u_ref − K δy`` (limited to the thrust ball), counted in :attr:`Tracker.fallbacks`; the
tracker never returns NaN.
"""

from __future__ import annotations

import math
import time

import casadi as ca
import numpy as np
import scipy.sparse as sp

from ..errors import TetheroptError
from ..orbit import relative_rate
from . import kernels, qp
from .polytope import inner_polytope, paired_normals
from .settings import DEFAULT_FILE, SettingsError, load_settings


SAME_ATOL = 1e-11  # linearisations of two plan intervals closer than this (× largest entry) are merged
# lower bound of a keep-out row past the plan's end: no deviation reaches it (the row cannot bind),
# but it is finite, so the row stays an inequality for OSQP, whose rho vector (and KKT factorisation)
# would otherwise change at every step as the horizon slides past arrival (measured: ~0.9 ms a step)
KEEP_OUT_OFF_M = 1e9


class PlanMismatch(TetheroptError, ValueError):
    """The plan was solved for a different problem; the message names every mismatch."""


# ---------------------------------------------------------------------------------------------
# sections that may differ between the planned and the flown case: the simulator's settings and
# the disturbances are properties of the flight, not of the plan
_FLIGHT_ONLY = ("name", "description", "sim", "disturbances", "initial")


def _problem_differences(planned: dict, flown: dict, prefix: str = "") -> list[str]:
    """Dotted keys whose values differ between two problem dicts (flight-only sections skipped)."""
    out = []
    for key in sorted(set(planned) | set(flown)):
        if not prefix and key in _FLIGHT_ONLY:
            continue
        a, b = planned.get(key), flown.get(key)
        path = f"{prefix}{key}"
        if isinstance(a, dict) and isinstance(b, dict):
            out += _problem_differences(a, b, path + ".")
        elif a != b:
            out.append(f"{path}: plan {a!r} vs problem {b!r}")
    return out


def _with_defaults(stored: dict) -> dict:
    """A plan's stored problem with today's defaults filled in for keys it predates (a plan saved
    before ``approach.thrust_fraction`` existed was solved as that key's default says); as stored
    if it no longer validates (then every difference is named)."""
    from ..problem import load_problem

    try:
        return load_problem(stored).to_dict()
    except TetheroptError:
        return stored


def check_plan(plan, problem) -> None:
    """Refuse a plan solved for a different problem: compare what the Plan stores (meta, settings,
    masses, initial target state, parameters) with the problem. Raises :class:`PlanMismatch`."""
    from ..plan import approach_direction

    if problem.approach is None:
        raise PlanMismatch("the problem has no [approach] section: nothing to track")
    meta, a = plan.meta, problem.approach
    bad: list[str] = []

    def cmp(key, plan_value, problem_value, rtol=1e-9, atol=1e-12):
        pv, qv = np.asarray(plan_value, float), np.asarray(problem_value, float)
        if pv.shape != qv.shape or not np.allclose(pv, qv, rtol=rtol, atol=atol):
            bad.append(f"{key}: plan {np.round(pv, 12).tolist()} vs problem {np.round(qv, 12).tolist()}")

    if plan.kind != "approach":
        bad.append(f"plan kind: {plan.kind!r}, the tracker tracks 'approach' plans")
    if plan.robots != problem.robots.count:
        bad.append(f"robots.count: plan {plan.robots} vs problem {problem.robots.count}")
        raise PlanMismatch("plan does not match the problem: " + "; ".join(bad))
    topo = plan.settings.get("topology")
    if topo is not None and topo != problem.tether.topology:
        bad.append(f"tether.topology: plan {topo!r} vs problem {problem.tether.topology!r}")
    for key, prob_val in (("start_position_m", a.start_position_m), ("start_velocity_m_s", a.start_velocity_m_s),
                          ("standoff_m", a.standoff_m), ("capture_speed_m_s", a.capture_speed_m_s),
                          ("keep_out_radius_m", a.keep_out_radius_m)):
        if key in meta:
            cmp(f"approach.{key}", meta[key], prob_val)
    if "max_thrust_n" in meta:
        cmp("robots.max_thrust_n", meta["max_thrust_n"], problem.robots.max_thrust_n)
    if "mean_motion_rad_s" in meta:
        cmp("orbit (mean motion, rad/s)", meta["mean_motion_rad_s"], problem.orbit.mean_motion_rad_s)
    if "yaw_deg" in meta:
        cmp("initial.yaw_deg", meta["yaw_deg"], problem.initial.yaw_deg)
    if "direction" in meta and not isinstance(a.duration_s, tuple):
        cmp("approach.direction", meta["direction"], approach_direction(problem), rtol=1e-6, atol=1e-9)
    if not isinstance(a.duration_s, tuple):
        cmp("approach.duration_s", plan.duration_s, a.duration_s, rtol=1e-6)
    if len(plan.node_mass_kg):
        m = problem.robots.mass_kg
        if plan.settings.get("tether_model") == "quasi-static":
            t = problem.tether
            m = m + t.rho_kg_m3 * t.area_m2 * t.arm_length_m
        if plan.settings.get("tether_model") != "dynamic":  # dynamic: robots also carry half an element
            cmp("robots.mass_kg (model robot mass)", plan.node_mass_kg[: plan.robots], np.full(plan.robots, m))
    st = plan.states()
    cmp("target.position_m", st["target_pos"][0], problem.target.position_m)
    cmp("target.velocity_m_s", st["target_vel"][0], problem.target.velocity_m_s)
    q0 = np.asarray(problem.target.attitude_quat, float)
    cmp("target.attitude_quat", st["target_quat"][0], q0 / np.linalg.norm(q0))
    # the plan's state holds the inertial rate, the problem the rate relative to LVLH
    w_rel = relative_rate(st["target_quat"][0], st["target_omega"][0], problem.orbit.mean_motion_rad_s)
    cmp("target.angular_velocity_deg_s", np.rad2deg(w_rel), problem.target.angular_velocity_deg_s)
    if plan.problem:  # the plan carries its problem: every key that shapes the plan must agree
        bad += _problem_differences(_with_defaults(plan.problem), problem.to_dict())
    if bad:
        name = f" (plan solved for {plan.problem_name!r}, problem is {problem.name!r})" \
            if plan.problem_name != problem.name else ""
        raise PlanMismatch("plan does not match the problem" + name + ": " + "; ".join(bad))


def plan_model(problem, plan, dt: float):
    """The plan's :class:`~tetheropt.symbolic.FormationModel` (same tether model and nodes as the
    plan), with enough RK4 substeps for one MPC step ``dt``."""
    from ..symbolic import FormationModel

    s = plan.settings
    tm = s.get("tether_model", "quasi-static")
    M = int(s.get("tether_nodes_per_arm", 0)) if tm == "dynamic" else 0
    kw = dict(smoothing_m=float(s.get("smoothing_m", 1e-3)), norm_eps_m=float(s.get("norm_eps_m", 1e-6)),
              quasi_static=(tm == "quasi-static"))
    model = FormationModel(problem, M, substeps=1, **kw)
    rate = max(problem.orbit.mean_motion_rad_s, float(np.linalg.norm(problem.target.angular_velocity_rad_s)),
               model.stiff_rate_rad_s() / 5.0)  # RK4 is stable to |λ h| ≈ 2.8; keep the tether at 0.2·that
    sub = max(1, math.ceil(dt * rate / 0.2))
    if sub > 1:
        model = FormationModel(problem, M, substeps=sub, **kw)
    if model.nx != plan.x.shape[1]:
        raise PlanMismatch(f"plan state has {plan.x.shape[1]} entries, the problem's model {model.nx}"
                           f" (tether model {tm!r}, {M} nodes per arm)")
    return model


# ---------------------------------------------------------------------------------------------
class _Entries:
    """Sparse matrix entries with a source each: a constant, or a per-interval table value of a
    horizon stage (so that the matrix can be refilled for any window from the tables)."""

    def __init__(self):
        self.r, self.c, self.v, self.stage, self.local = [], [], [], [], []

    def const(self, rows, cols, vals):
        self.r.append(np.asarray(rows).ravel()), self.c.append(np.asarray(cols).ravel())
        vals = np.broadcast_to(np.asarray(vals, float), np.asarray(rows).shape).ravel()
        self.v.append(vals), self.stage.append(np.full(vals.size, -1)), self.local.append(np.full(vals.size, -1))

    def var(self, rows, cols, stage, local):
        n = np.asarray(rows).size
        self.r.append(np.asarray(rows).ravel()), self.c.append(np.asarray(cols).ravel())
        self.v.append(np.zeros(n)), self.stage.append(np.full(n, stage)), self.local.append(np.asarray(local).ravel())

    def build(self, shape, upper=False):
        r, c = np.concatenate(self.r).astype(np.int64), np.concatenate(self.c).astype(np.int64)
        v = np.concatenate(self.v)
        stage, local = np.concatenate(self.stage), np.concatenate(self.local)
        if upper and np.any(r > c):
            raise AssertionError("P entries must be upper triangular")
        order = sp.coo_matrix((np.arange(1, r.size + 1, dtype=float), (r, c)), shape=shape).tocsc()
        order.sort_indices()
        if order.nnz != r.size:
            raise AssertionError("duplicate QP matrix entries")
        perm = order.data.astype(np.int64) - 1
        mat = sp.csc_matrix((v[perm], order.indices.copy(), order.indptr.copy()), shape=shape)
        return mat, stage[perm], local[perm]



class _Prediction:
    """The predicted warm start of one linearisation laid out for :func:`.kernels.predict`:
    ``x = x0 + Wx δy`` and ``y = y0 + Wy δy`` on the rows that depend on ``δy`` (written into the
    persistent buffer ``xy``; the other rows are constants: the slacks, their rows' duals, the
    inactive rows' zero duals), as one small matrix per distinct decoupled block of ``W`` (free
    robots, identical blocks) or one dense block, packed flat; the keep-out rows
    ``A_ko (x0 + W δy)`` with their row norms; the thrust rows' view on ``δu``."""

    def __init__(self, tr, rep, w0, W):
        nz, nE, r_in, r_sb, m = tr.nz, tr._nE, tr._r_in, tr._r_sb, tr.m
        self.rep = rep

        # x and y in one buffer (views), y in the QP's row order: the equality rows' duals from
        # the KKT solution, 0 on the inactive rows
        xy0, Wxy = np.zeros(nz + m), np.zeros((nz + m, W.shape[1]))
        xy0[:nz], Wxy[:nz] = w0[:nz], W[:nz]
        xy0[nz:nz + r_in], Wxy[nz:nz + r_in] = w0[nz:nz + r_in], W[nz:nz + r_in]
        xy0[nz + r_sb:], Wxy[nz + r_sb:] = w0[nz + r_in:nz + nE], W[nz + r_in:nz + nE]
        self.xy = xy0
        self.x, self.y = xy0[:nz], xy0[nz:]
        rows = np.nonzero(np.any(Wxy != 0, axis=1))[0]  # the rows that depend on δy
        stages, ric_flat, rest = self._stage_form(tr, xy0, Wxy, rows)
        blocks = self._blocks(Wxy, rows)
        # the stage recursion multiplies dense matrices (N (2 nx² + nx nu) products) but reads
        # no large W; decoupled blocks of W (free robots) need far fewer products: they are used
        # when they cost less than half (8 free robots, N = 30: 7 against 15 µs)
        N, nx, nu = tr.N, tr.nxr, tr.nu
        if stages[0] and blocks is not None and \
                N * (2 * nx * nx + nx * nu) > 2 * sum(W_t.size * c.shape[1] for W_t, c in blocks[0]):
            stages, ric_flat, rest = np.zeros(5, dtype=np.int64), np.zeros(0), rows
        self.stages, self.ric_flat, rows = stages, ric_flat, rest
        self.blocks = blocks if rest is rows else self._blocks(Wxy, rest)
        if self.blocks is not None:
            types, dst = self.blocks
        elif rows.size:  # one dense block: every dependent row on the whole δy
            types, dst = [(Wxy[rows], np.arange(W.shape[1])[:, None])], rows
        else:  # the stage recursion covers every row
            types, dst = [], rows
        meta, o_w, o_c, o_d = [], 0, 0, 0
        for W_t, cols in types:
            meta.append((W_t.shape[0], W_t.shape[1], cols.shape[1], o_w, o_c, o_d))
            o_w, o_c, o_d = o_w + W_t.size, o_c + cols.size, o_d + W_t.shape[0] * cols.shape[1]
        self.meta = np.array(meta, dtype=np.int64).reshape(-1, 6)
        self.W_flat = np.concatenate([np.ascontiguousarray(W_t).ravel() for W_t, _ in types] + [np.zeros(0)])
        self.cols_flat = np.concatenate([np.ascontiguousarray(c).ravel() for _, c in types]
                                        + [np.zeros(0)]).astype(np.int64)
        self.dst_flat = np.ascontiguousarray(dst, dtype=np.int64)
        self.w0_flat = xy0[self.dst_flat].copy()
        self.gathered = np.empty(max([W_t.shape[1] * c.shape[1] for W_t, c in types], default=0))
        self.acc = np.empty(max([W_t.shape[0] * c.shape[1] for W_t, c in types], default=0))
        du = tr.cols["du"]
        self.du_lo, self.du_hi = du.start, du.stop
        self.du = self.x[du].reshape(-1, 3)  # (N·R, 3) view: robot by robot, stage by stage
        self.warm_point = (self.x, self.y, True)
        self.load_warm_start = tr._qp.warm_starter(self.x, self.y)  # OSQP's warm start from its buffers
        self.set_keep_out(tr, w0, W)

    @property
    def kernel_args(self) -> tuple:
        """The arrays of :func:`.kernels.predict` after its step's bounds, in its order."""
        return (self.Wko, self.w0ko, self.stages, self.ric_flat, self.meta, self.W_flat, self.cols_flat,
                self.dst_flat, self.w0_flat, self.gathered, self.acc, self.xy, self.du_lo, self.du_hi)

    def set_keep_out(self, tr, w0, W):
        """The keep-out rows' part (``A_ko`` holds the window's normals: redone when they change;
        the rest depends on the linearisation only)."""
        nz = tr.nz
        Ako = tr._A.tocsr()[tr._r_ko:tr._r_sb]
        self.Wko = np.ascontiguousarray(Ako @ W[:nz])
        self.w0ko = Ako @ w0[:nz]
        self.ko_norm = np.linalg.norm(self.Wko, axis=1)
        self.tau2, self.tau2_key = None, None

    @staticmethod
    def _stage_form(tr, xy0, Wxy, rows, rtol=1e-12):
        """When the window is stationary (one linearisation, terminal cost at the DARE's fixed
        point), the unconstrained optimum is the LQR: stage ``k``'s ``δy_k = A_clᵏ δy``,
        ``δu_k = M_u δy_k`` and the dynamics duals ``ν_k = M_ν δy_k``, with ``A_cl, M_u, M_ν``
        read off stage 0 and 1 of ``W`` and the recursion checked against every stage of ``W``
        (to ``rtol`` of each part's largest entry; the KKT solution is refined to ~1e-14).
        Returns ``(stages, matrices flat, the rows it does not cover)`` for
        :func:`.kernels.predict`; ``stages[0] = 0`` when the recursion does not hold."""
        N, nx, nu, nz = tr.N, tr.nxr, tr.nu, tr.nz
        cy, cu, ri, rd = tr.cols["dy"], tr.cols["du"], tr.rows["init"], tr.rows["dyn"]
        ry = np.arange(cy.start, cy.start + (N + 1) * nx)
        rdu = np.arange(cu.start, cu.start + N * nu)
        rI = nz + np.arange(ri.start, ri.stop)
        rV = nz + np.arange(rd.start, rd.start + N * nx)
        covered = np.r_[ry, rdu, rI, rV]
        off = (np.zeros(5, dtype=np.int64), np.zeros(0))
        if cu.stop - cu.start != N * nu or rd.stop - rd.start != N * nx or np.any(xy0[covered] != 0):
            return (*off, rows)
        Y, U = Wxy[ry].reshape(N + 1, nx, nx), Wxy[rdu].reshape(N, nu, nx)
        V, M_0 = Wxy[rV].reshape(N, nx, nx), Wxy[rI]
        A_cl, M_u, M_nu = Y[1], U[0], V[0]
        P = np.eye(nx)
        for k in range(N + 1):
            if np.abs(Y[k] - P).max() > rtol * np.abs(Y).max():
                return (*off, rows)
            if k < N and (np.abs(U[k] - M_u @ P).max() > rtol * np.abs(U).max()
                          or np.abs(V[k] - M_nu @ P).max() > rtol * np.abs(V).max()):
                return (*off, rows)
            P = A_cl @ P
        stages = np.array([1, N, ry[0], rI[0], rV[0]], dtype=np.int64)
        flat = np.concatenate([A_cl.ravel(), M_u.T.ravel(), M_nu.T.ravel(), M_0.ravel()])
        return stages, flat, np.setdiff1d(rows, covered)

    @staticmethod
    def _blocks(Wxy, rows, max_types=4):
        """When no row mixes the deviation's entries of different groups (free robots: each
        robot's in-plane and out-of-plane deviations drive only their own solution), and the
        groups' blocks of ``W`` come in at most ``max_types`` distinct values (identical robots:
        one in-plane and one out-of-plane block), the product as one small matrix product per
        distinct block, all its groups' deviations as columns: ``(types, dst)`` with
        ``types = [(W_t (rows, cols), column indices (cols, groups))]`` and ``dst`` the positions
        in ``xy`` of each type's ``(rows, groups)`` products, row-major, type after type; None
        when the deviation is coupled or the blocks differ."""
        from scipy.sparse.csgraph import connected_components

        if not rows.size:
            return None
        Wr = Wxy[rows]
        nzm = Wr != 0
        M = sp.csr_matrix(nzm.astype(float))
        nb, lab = connected_components(M.T @ M, directed=False)
        if nb < 2:
            return None
        rowlab = lab[np.argmax(nzm, axis=1)]
        groups = []  # (rows, cols, W block) of each group of deviation entries
        for g in range(nb):
            c, r = np.nonzero(lab == g)[0], np.nonzero(rowlab == g)[0]
            if r.size:
                groups.append((r, c, Wr[np.ix_(r, c)]))
        kinds: list[list] = []  # [W, [groups]] of each distinct block
        for grp in groups:
            for kind in kinds:
                if kind[0].shape == grp[2].shape and np.array_equal(kind[0], grp[2]):
                    kind[1].append(grp)
                    break
            else:
                if len(kinds) == max_types:
                    return None
                kinds.append([grp[2], [grp]])
        types = [(np.ascontiguousarray(W), np.stack([g[1] for g in grps], axis=1)) for W, grps in kinds]
        dst = np.concatenate([rows[np.stack([g[0] for g in grps], axis=1)].ravel() for _, grps in kinds])
        return types, dst

class Tracker:
    """LTV-MPC tracker of an approach :class:`~tetheropt.plan.Plan` (module docstring).

    ``tracker(t, observation) -> thrust (robots, 3)`` N, LVLH; ``t`` counts from the plan's start
    plus ``t0``. Before the start and after the plan's end it commands zero (the passive capture).
    Between its own sample instants (``sim.control_rate_hz`` a multiple of ``mpc.rate_hz``) it
    holds the last command.

    Attributes after construction: ``A, B`` (J+1, 6R, 6R)/(J+1, 6R, 3R) linearisations per plan
    interval (the last: the coast), ``Q, R`` weights, ``S, K`` (J+1, …) DARE solution and LQR gain,
    ``G, h`` thrust polytope; after flying: :meth:`stats`, :attr:`fallbacks`.
    """

    def __init__(self, problem, plan, settings=DEFAULT_FILE, *, t0: float = 0.0):
        s = load_settings(settings)
        self.settings, self.problem, self.plan, self.t0 = s, problem, plan, float(t0)
        check_plan(plan, problem)
        dt = self.dt = s.dt_s
        N = self.N = s.horizon
        T = plan.duration_s
        if N * dt > T + 1e-9:
            raise SettingsError("mpc.horizon", f"{N} stages × {dt:g} s = {N * dt:g} s is longer than the plan"
                                f" ({T:g} s); use at most {int(T / dt + 1e-9)} stages")
        ratio = problem.sim.control_rate_hz / s.rate_hz
        if ratio < 1 - 1e-9 or abs(ratio - round(ratio)) > 1e-6:
            raise SettingsError("mpc.rate_hz", f"sim.control_rate_hz = {problem.sim.control_rate_hz:g} must be an"
                                f" integer multiple of mpc.rate_hz = {s.rate_hz:g}")
        t_build = time.perf_counter()
        model = self.model = plan_model(problem, plan, dt)
        R = self.robots = plan.robots
        self.fmax = float(problem.robots.max_thrust_n)
        self.nxr, self.nu = 6 * R, 3 * R
        n3 = 3 * model.nodes
        self._ridx = np.r_[0:3 * R, n3:n3 + 3 * R]
        self._tidx = np.r_[2 * n3:2 * n3 + 3, 2 * n3 + 3:2 * n3 + 6]
        self.J = plan.intervals
        # model parameters per plan interval (+ the coast): the arms' tension of the plan's taut
        # phase acts on the robots as in the planner's model, so reference and linearisation agree
        self.p = model.params()
        self.p_int = np.tile(self.p, (self.J + 1, 1))
        tension, n_taut = float(plan.meta.get("arm_tension_n", 0.0)), int(plan.meta.get("taut_intervals", 0))
        if tension > 0.0 and n_taut > 0:
            from ..symbolic import P_TENSION

            self.p_int[self.J - n_taut:, P_TENSION] = tension
        self.K = int(math.ceil(T / dt - 1e-9))  # first grid index at or after the plan's end
        self._reference(plan, model, dt, N)
        self._linearise(plan, model, dt)
        self._weights_and_lqr()
        self._keep_out(plan, problem)
        self._build_qp()
        # the bounds are kept within ±OSQP_INFTY (OSQP's Python update() clips into new arrays at
        # every call), so that each step loads them as they are
        big = qp.osqp_infinity()
        for v in (self._l, self._u, self._hl_grid, self._hu_grid):
            np.clip(v, -big, big, out=v)
        self._qp = qp.make_solver(self._P, self._q, self._A, self._l, self._u, s.osqp, s.osqp_binding)
        self._update_bounds = self._qp.bounds_updater(self._l, self._u)
        self._warm_start = self._qp.warm_start
        self._x_buf, self._y_buf = np.empty(self.nz), np.empty(self.m)  # the last accepted solution
        self._cmd, self._cmd_f2 = np.empty(self.nu), np.inf  # its command u_ref + δu_0, largest norm²
        self._dy = np.empty(self.nxr)  # the step's deviation (the compiled step writes it)
        self._n_ko = self._r_sb - self._r_ko
        self._ct = self._ct_iterating = self._qp.check_termination
        self._ct_predicted = int(s.predicted_check_termination)
        self._ws_mode = s.warm_start
        self._accept_status = (1, 2) if s.accept_inaccurate else (1,)  # OSQP's solved (, inaccurate)
        self._fmax2 = self.fmax * self.fmax * (1 - 1e-12)  # below: no robot's command can be clipped
        self._T_end = plan.duration_s - 1e-9
        if s.warm_start == "predict" and self._uniform[0]:
            self._predictor(int(self._lin_grid[0]))  # the first window's, at build time
        self._compile_step()
        self.build_s = time.perf_counter() - t_build
        self.reset()

    # ---- reference ---------------------------------------------------------------------------
    def _reference(self, plan, model, dt, N):
        K, J = self.K, plan.intervals
        n = K + N + 1
        tk = np.arange(n) * dt
        T = plan.duration_s
        jk = np.searchsorted(plan.t, tk + 1e-9 * dt, side="right") - 1
        jk = np.clip(jk, 0, J - 1)
        jk[tk >= T - 1e-9 * dt] = J  # the coast after arrival
        self.jk = jk
        u_int = np.concatenate([plan.thrust.reshape(J, -1), np.zeros((1, 3 * plan.robots))])  # (J+1, 3R)
        self.u_int = u_int
        self.u_ref = u_int[jk]  # (n, 3R)
        node_x = np.concatenate([plan.x[:J], plan.x[-1:]])
        node_t = np.concatenate([plan.t[:J], plan.t[-1:]])
        step = model.step
        xr = np.zeros((n, model.nx))
        for k in range(n):
            j = jk[k]
            if k == 0 or j != jk[k - 1]:
                tau = tk[k] - node_t[j]
                xr[k] = node_x[j] if tau < 1e-12 else np.asarray(step(node_x[j], u_int[j], self.p_int[j], tau)).ravel()
            else:
                xr[k] = np.asarray(step(xr[k - 1], u_int[j], self.p_int[j], dt)).ravel()
        self.x_ref = xr
        self.y_ref = self.relative(xr)
        xn = np.asarray(step.map(n)(xr.T, self.u_ref.T, self.p_int[jk].T, dt)).T
        self.defect = self.relative(xn)[:-1] - self.y_ref[1:]  # (n−1, 6R)
        self.t_grid = tk

    def relative(self, x_full: np.ndarray) -> np.ndarray:
        """Robots' state relative to the target, ``(…, 6R)``, from model states ``(…, nx)``."""
        x = np.asarray(x_full, float)
        tp, tv = x[..., self._tidx[:3]], x[..., self._tidx[3:]]
        R = self.robots
        r = x[..., self._ridx]
        pos = r[..., :3 * R] - np.tile(tp, R)
        vel = r[..., 3 * R:] - np.tile(tv, R)
        return np.concatenate([pos, vel], axis=-1)

    def _linearise(self, plan, model, dt):
        x = ca.SX.sym("x", model.nx)
        u = ca.SX.sym("u", model.nu)
        p = ca.SX.sym("p", model.np)
        h = ca.SX.sym("h")
        xn = model.step(x, u, p, h)
        ridx = [int(i) for i in self._ridx]
        jac = ca.Function("mpc_jac", [x, u, p, h], [ca.jacobian(xn, x)[ridx, ridx], ca.jacobian(xn, u)[ridx, :]])
        J = plan.intervals
        X = np.concatenate([plan.x[:J], plan.x[-1:]])  # linearisation points: plan nodes (+ arrival, coast)
        U = self.u_int
        A = np.zeros((J + 1, self.nxr, self.nxr))
        B = np.zeros((J + 1, self.nxr, self.nu))
        jm = jac.map(J + 1)
        Am, Bm = jm(X.T, U.T, self.p_int.T, dt)
        Am, Bm = np.asarray(Am), np.asarray(Bm)
        for j in range(J + 1):
            A[j] = Am[:, j * self.nxr:(j + 1) * self.nxr]
            B[j] = Bm[:, j * self.nu:(j + 1) * self.nu]
        # intervals whose linearisations agree with the last distinct one to SAME_ATOL of the
        # largest entry share its matrices (the plan model's Jacobians along a straight approach
        # differ between plan nodes only by the roundoff of their evaluation, ~1e-16): the QP's
        # matrices then change only where the model really changes, not at every plan node
        self.lin_index = np.zeros(J + 1, dtype=np.int64)
        rep = 0
        for j in range(1, J + 1):
            if np.abs(A[j] - A[rep]).max() <= SAME_ATOL * np.abs(A[rep]).max() and \
                    np.abs(B[j] - B[rep]).max() <= SAME_ATOL * np.abs(B[rep]).max():
                A[j], B[j] = A[rep], B[rep]
            else:
                rep = j
            self.lin_index[j] = rep
        self.A, self.B = A, B

    def _weights_and_lqr(self):
        import control

        s, R = self.settings, self.robots
        self.Q = np.diag(np.r_[np.full(3 * R, s.position_weight), np.full(3 * R, s.velocity_weight)])
        self.R = s.thrust_weight * np.eye(self.nu)
        Jn = self.A.shape[0]
        self.S = np.zeros((Jn, self.nxr, self.nxr))
        self.Kgain = np.zeros((Jn, self.nu, self.nxr))
        for j in range(Jn):
            if j and np.array_equal(self.A[j], self.A[j - 1]) and np.array_equal(self.B[j], self.B[j - 1]):
                self.S[j], self.Kgain[j] = self.S[j - 1], self.Kgain[j - 1]
                continue
            K, S, _ = control.dlqr(self.A[j], self.B[j], self.Q, self.R)
            self.S[j], self.Kgain[j] = 0.5 * (S + S.T), K

    def _keep_out(self, plan, problem):
        """Keep-out points (robots, + the hub ≈ robots' centroid for tethered formations), their
        unit normals at each plan node, and the lower bounds along the grid."""
        R = self.robots
        self.centroid = problem.tether.topology != "none"
        self.nk = R + (1 if self.centroid else 0)
        radius = float(problem.approach.keep_out_radius_m)
        Y = self.relative(np.concatenate([plan.x[:self.J], plan.x[-1:]]))  # (J+1, 6R)
        pos = Y[:, :3 * R].reshape(-1, R, 3)
        pts = np.concatenate([pos, pos.mean(axis=1, keepdims=True)], axis=1) if self.centroid else pos
        nrm = pts / np.maximum(np.linalg.norm(pts, axis=2, keepdims=True), 1e-12)  # (J+1, nk, 3)
        self.ko_normal = nrm
        yr = self.y_ref[:, :3 * R].reshape(-1, R, 3)
        pr = np.concatenate([yr, yr.mean(axis=1, keepdims=True)], axis=1) if self.centroid else yr
        self._ko_pts = pr  # (n, nk, 3) reference points relative to the target
        self._ko_active = (self.t_grid < plan.duration_s - 1e-9) & (radius > 0)  # before arrival only
        self._ko_radius = radius

    def _ko_table(self, k: int) -> tuple[np.ndarray, int]:
        """The keep-out lower bounds of the windows starting at the plan node of ``k`` (the
        normal is the window start's), as one flat table, and the offset of ``k``'s window."""
        j = self.jk[k]
        if self._ko_cache[0] != j:
            k_first = int(np.searchsorted(self.jk, j))
            k_last = int(np.searchsorted(self.jk, j, side="right"))  # windows starting in [k_first, k_last)
            sl = slice(k_first + 1, min(k_last + self.N, len(self.jk)))
            lb = self._ko_radius - np.einsum("kia,ia->ki", self._ko_pts[sl], self.ko_normal[j])
            lb[~self._ko_active[sl]] = -KEEP_OUT_OFF_M
            self._ko_cache = (j, k_first, lb.ravel())
        _, k_first, lb = self._ko_cache
        return lb, (k - k_first) * self.nk

    def _keep_out_lower_cached(self, k: int) -> np.ndarray:
        """:meth:`keep_out_lower` from the per-plan-node table."""
        lb, o = self._ko_table(k)
        return lb[o:o + self.N * self.nk]

    def keep_out_lower(self, k: int) -> np.ndarray:
        """Lower bounds of the keep-out rows of stages k+1..k+N, ``R − n·p_ref`` (−KEEP_OUT_OFF_M
        when inactive: past the plan's end)."""
        sl = slice(k + 1, k + self.N + 1)
        lb = self._ko_radius - np.einsum("kia,ia->ki", self._ko_pts[sl], self.ko_normal[self.jk[k]])
        lb[~self._ko_active[sl]] = -KEEP_OUT_OFF_M
        return lb.ravel()

    # ---- the QP ------------------------------------------------------------------------------
    def _build_qp(self):
        s, N, R = self.settings, self.N, self.robots
        nxr, nu, nk = self.nxr, self.nu, self.nk
        G, hunit = inner_polytope(s.thrust_facets)
        self.G, self.h_unit = G, hunit
        # one two-sided row  −cap <= g·F <= cap  per pair of opposite facets (the symmetric
        # families: 14 facets -> 7 rows, the same polytope), else one row per facet
        Grow, self.two_sided = paired_normals(G)
        self.G_rows = Grow
        nf = Grow.shape[0]
        cap = (1.0 - s.thrust_margin) * hunit * self.fmax
        # per-interval thrust-bound rhs: cap − g u_ref and −cap − g u_ref (J+1, R·nf)
        gu = np.einsum("fa,jra->jrf", Grow, self.u_int.reshape(-1, R, 3)).reshape(len(self.u_int), -1)
        self.h_int = cap - gu
        self.hl_int = -cap - gu if self.two_sided else np.full_like(gu, -np.inf)

        iy = lambda k: k * nxr  # noqa: E731
        iu = lambda k: (N + 1) * nxr + k * nu  # noqa: E731
        is_ = lambda k: (N + 1) * nxr + N * nu + (k - 1) * nk  # noqa: E731
        nz = (N + 1) * nxr + N * nu + N * nk
        r_dyn = nxr
        r_in = r_dyn + N * nxr
        r_ko = r_in + N * R * nf
        r_sb = r_ko + N * nk
        m = r_sb + N * nk
        self.nz, self.m = nz, m
        self.rows = {"init": slice(0, nxr), "dyn": slice(r_dyn, r_in), "thrust": slice(r_in, r_ko),
                     "keep_out": slice(r_ko, r_sb), "slack": slice(r_sb, m)}
        self.cols = {"dy": slice(0, (N + 1) * nxr), "du": slice((N + 1) * nxr, (N + 1) * nxr + N * nu),
                     "s": slice((N + 1) * nxr + N * nu, nz)}

        # per-interval tables of the variable entries: −A (pattern), −B (pattern), keep-out normals
        maskA = np.any(self.A != 0, axis=0)
        maskB = np.any(self.B != 0, axis=0)
        aI, aJ = np.nonzero(maskA)
        bI, bJ = np.nonzero(maskB)
        nA, nB = aI.size, bI.size
        Jn = self.A.shape[0]
        ko_coef = self.ko_normal[:, :R, :].reshape(Jn, -1)  # (the keep-out bound below uses the same n)  # robot rows: n on the robot's position
        parts = [-self.A[:, aI, aJ], -self.B[:, bI, bJ], ko_coef]
        if self.centroid:
            parts.append(np.tile(self.ko_normal[:, R, :] / R, (1, R)))  # centroid row: n/R on every robot
        self.Atab = np.concatenate(parts, axis=1)
        oA, oB, oN, oC = 0, nA, nA + nB, nA + nB + 3 * R

        E = _Entries()
        E.const(np.arange(nxr), iy(0) + np.arange(nxr), 1.0)
        for k in range(N):
            rb = r_dyn + k * nxr
            E.var(rb + aI, iy(k) + aJ, k, oA + np.arange(nA))
            E.var(rb + bI, iu(k) + bJ, k, oB + np.arange(nB))
            E.const(rb + np.arange(nxr), iy(k + 1) + np.arange(nxr), 1.0)
            for r in range(R):  # thrust polytope of robot r at stage k
                rr = r_in + k * R * nf + r * nf + np.repeat(np.arange(nf), 3)
                cc = iu(k) + 3 * r + np.tile(np.arange(3), nf)
                E.const(rr, cc, Grow.ravel())
        for k in range(1, N + 1):
            rb = r_ko + (k - 1) * nk
            for i in range(R):
                E.var(np.full(3, rb + i), iy(k) + 3 * i + np.arange(3), k, oN + 3 * i + np.arange(3))
            if self.centroid:
                E.var(np.full(3 * R, rb + R), iy(k) + np.arange(3 * R), k, oC + np.arange(3 * R))
            E.const(rb + np.arange(nk), is_(k) + np.arange(nk), 1.0)
            E.const(r_sb + (k - 1) * nk + np.arange(nk), is_(k) + np.arange(nk), 1.0)
        A, self._a_stage, self._a_local = E.build((m, nz))
        self._a_var = np.nonzero(self._a_stage >= 0)[0]
        self._a_ko = self._a_local[self._a_var] >= oN  # keep-out entries (normals) among the variable ones

        # P: Q on δy_0..δy_{N−1}, S (upper triangle, union pattern) on δy_N, R on δu, nothing on s
        Smask = np.triu(np.any(np.abs(self.S) > 1e-14 * np.abs(self.S).max(), axis=0))
        sI, sJ = np.nonzero(Smask)
        self.Ptab = self.S[:, sI, sJ]
        Pe = _Entries()
        qd = np.diag(self.Q)
        for k in range(N):
            Pe.const(iy(k) + np.arange(nxr), iy(k) + np.arange(nxr), qd)
            Pe.const(iu(k) + np.arange(nu), iu(k) + np.arange(nu), np.diag(self.R))
        Pe.var(iy(N) + sI, iy(N) + sJ, N, np.arange(sI.size))
        P, self._p_stage, self._p_local = Pe.build((nz, nz), upper=True)
        self._p_var = np.nonzero(self._p_stage >= 0)[0]

        self._q = np.zeros(nz)
        self._q[self.cols["s"]] = s.keep_out_penalty
        self._l = np.full(m, -np.inf)
        self._u = np.full(m, np.inf)
        self._l[self.rows["slack"]] = 0.0
        self._A, self._P = A, P
        self._window = self._window_fast = None
        self._lin_grid = self.lin_index[self.jk]
        self._fill_window(0, setup=True)
        self._l[self.rows["init"]] = self._u[self.rows["init"]] = 0.0
        self._l[self.rows["dyn"]] = self._u[self.rows["dyn"]] = self.defect[0:N].ravel()
        self._u[self.rows["thrust"]] = self.h_int[self.jk[0:N]].ravel()
        self._l[self.rows["thrust"]] = self.hl_int[self.jk[0:N]].ravel()
        self._l[self.rows["keep_out"]] = self.keep_out_lower(0)
        self._pred_cache: dict = {}
        self._pp_cache: dict = {}  # _Prediction per linearisation (keep-out part redone per node)
        self._A_ineq = None  # the predictor's step data (_Prediction), rebuilt when A changes
        # per-step data laid out along the grid, so that a window is a contiguous slice
        self._r_in, self._r_ko, self._r_sb = r_in, r_ko, r_sb
        self._defect_flat = np.ascontiguousarray(self.defect).ravel()
        self._hu_grid = np.ascontiguousarray(self.h_int[self.jk])
        self._hl_grid = np.ascontiguousarray(self.hl_int[self.jk])
        self._lin_grid = self.lin_index[self.jk]
        changes = np.r_[0, np.cumsum(self._lin_grid[1:] != self._lin_grid[:-1])]
        n = len(self.jk)
        self._uniform = np.zeros(n, bool)  # window k..k+N uses one linearisation
        self._uniform[:n - N] = changes[N:] == changes[:n - N]
        # per-step lookups done in Python (a list index costs a fraction of a numpy scalar's):
        # the window's key when all its stages use one linearisation (its values then depend
        # only on that one and the keep-out node), else −1; the thrust bounds' key when all its
        # stages lie in one plan interval (bounds h_int[j] at every stage), else −1
        jk, Jn = self.jk, len(self.u_int)
        self._fast_keys = np.where(self._uniform, self._lin_grid * Jn + jk, -1).tolist()
        one = np.zeros(n, bool)
        one[:n - N + 1] = jk[:n - N + 1] == jk[N - 1:]
        self._thr_keys = np.where(one, jk, -1).tolist()
        self._thr_loaded = -2  # the key of the thrust bounds in l, u (−2: set up for window 0)
        self._uniform_list = self._uniform.tolist()
        self._lin_list = self._lin_grid.tolist()
        nx = nxr
        self._l_init, self._u_init = self._l[:nx], self._u[:nx]
        self._l_dyn, self._u_dyn = self._l[nx:r_in], self._u[nx:r_in]
        self._l_in, self._u_in = self._l[r_in:r_ko], self._u[r_in:r_ko]
        self._l_ko = self._l[r_ko:r_sb]
        # the predictor's thrust check: the polytope's rows (transposed), and per window the
        # room max |δu| may use without reaching any row: min over its rows of
        # min(hu, −hl)/‖g‖₁ (1e-6 relative margin for the exact check's roundoff)
        self._G_rows_T = np.ascontiguousarray(Grow.T)
        g1 = np.tile(np.abs(Grow).sum(axis=1), R)
        room = (np.minimum(self._hu_grid, -self._hl_grid) / g1).min(axis=1)  # per grid point
        room_k = np.lib.stride_tricks.sliding_window_view(room, N).min(axis=1) * (1 - 1e-6)
        self._thrust_room = np.full(n, -1.0)
        self._thrust_room[:room_k.size] = np.where(room_k > 0, room_k, -1.0)
        self._thrust_room = self._thrust_room.tolist()
        self._nE = r_in + (m - r_sb)  # equality rows of the predictor: init, dynamics, pinned slacks
        self._s_cols = self.cols["s"]
        self._du0 = slice(self.cols["du"].start, self.cols["du"].start + nu)
        self._ko_cache = (None, None)

        # warm-start shift maps (new = old[map])
        def shift(blocks):
            idx = []
            for start, size, count in blocks:
                b = np.arange(count)
                src = np.minimum(b + 1, count - 1)
                idx.append((start + src[:, None] * size + np.arange(size)).ravel())
            return np.concatenate(idx)

        self._xshift = shift([(0, nxr, N + 1), (iu(0), nu, N), (is_(1), nk, N)])
        # duals: init ← dyn[0] (the costate moves down one stage), dyn[k] ← dyn[k+1], …
        yinit = r_dyn + np.arange(nxr)
        self._yshift = np.concatenate([yinit, shift([(r_dyn, nxr, N), (r_in, R * nf, N), (r_ko, nk, N),
                                                     (r_sb, nk, N)])])

    def _fill_window(self, k0: int, setup: bool = False) -> None:
        """Put the linearisations of stages k0..k0+N into A's and P's values (changed entries only)."""
        win_ko = self.jk[k0]  # keep-out normals: the plan node at the window's start, for every stage
        # a window of one linearisation: its values depend only on that one and the keep-out node
        fast = self._fast_keys[k0] if not setup else -1
        if fast >= 0 and fast == self._window_fast:
            return
        win = self.jk[k0:k0 + self.N + 1].copy()
        key = (win, win_ko)
        self._window_fast = fast
        if self._window is not None and np.array_equal(win, self._window[0]) and win_ko == self._window[1]:
            return
        self._window = key
        rows = np.where(self._a_ko, win_ko, win[self._a_stage[self._a_var]])
        av = self.Atab[rows, self._a_local[self._a_var]]
        pv = self.Ptab[win[self._p_stage[self._p_var]], self._p_local[self._p_var]]
        if setup:
            self._A.data[self._a_var] = av
            self._P.data[self._p_var] = pv
            return
        kw = {}
        ch = np.nonzero(self._A.data[self._a_var] != av)[0]
        if ch.size:
            self._A.data[self._a_var[ch]] = av[ch]
            kw.update(Ax=av[ch], Ax_idx=self._a_var[ch])
        ch = np.nonzero(self._P.data[self._p_var] != pv)[0]
        if ch.size:
            self._P.data[self._p_var[ch]] = pv[ch]
            kw.update(Px=pv[ch], Px_idx=self._p_var[ch])
        if kw:
            self._qp.update_matrices(**kw)
            self.matrix_updates += 1
            self._A_ineq = None

    # ---- the predicted warm start ------------------------------------------------------------
    def _predictor(self, rep: int):
        """The QP's solution with no thrust or keep-out row active, as an affine function of the
        initial deviation: ``(x, y) = (x0, y0) + Z δy``, from the KKT system of the equality rows
        (initial state, dynamics, slack pinned at 0) of a window whose stages all use the
        linearisation ``rep``. Defects are left out (they are ~1e-8 m; OSQP takes them up)."""
        from scipy.sparse.linalg import splu

        if rep in self._pred_cache:
            return self._pred_cache[rep]
        nz, rows = self.nz, self.rows
        E = np.r_[np.arange(rows["init"].start, rows["dyn"].stop), np.arange(rows["slack"].start, rows["slack"].stop)]
        AE = self._A.tocsr()[E]
        P = self._P
        Pf = (P + P.T - sp.diags(P.diagonal())).tocsc()
        K = sp.bmat([[Pf, AE.T], [AE, None]], format="csc")
        lu = splu(K)
        rhs = np.zeros((nz + E.size, self.nxr + 1))
        rhs[:nz, 0] = -self._q
        rhs[nz + np.arange(self.nxr), 1 + np.arange(self.nxr)] = 1.0  # init rows come first in E
        sol = lu.solve(rhs)
        for _ in range(2):  # iterative refinement: the LU's error grows along the horizon (2e-12 at N = 30)
            sol += lu.solve(rhs - K @ sol)
        # [x; y of the E rows] = sol[:, 0] + sol[:, 1:] δy  (the y of a pinned slack: −penalty)
        out = (np.ascontiguousarray(sol[:, 0]), np.ascontiguousarray(sol[:, 1:]))
        self._pred_cache[rep] = out
        return out

    def _predictor_rows(self, rep: int) -> "_Prediction":
        """The predictor of :meth:`_predictor` laid out for the per-step product (one per
        linearisation, its keep-out part redone when the keep-out normals, i.e. the QP's matrix
        values, change): only the rows of
        ``x`` and ``y`` that depend on ``δy`` are multiplied (the slacks' and their rows' values
        are constants), the thrust rows are checked on ``δu`` through the polytope, and the
        keep-out rows (``A_ko x``) carry their row norms for the step's no-product bound."""
        pp = self._A_ineq
        if pp is None or pp.rep != rep:
            w0, W = self._predictor(rep)
            pp = self._pp_cache.get(rep)
            if pp is None:
                pp = self._pp_cache[rep] = _Prediction(self, rep, w0, W)
            else:
                pp.set_keep_out(self, w0, W)
            self._A_ineq = pp
        return pp

    def _ko_bound(self, pp: "_Prediction", k: int) -> float:
        """Squared bound on ‖δy‖ below which no keep-out row of the window of ``k`` can be
        violated by the prediction (``|a_i·x| <= ‖a_i W‖ ‖δy‖``, a 1e-6 relative margin for
        the exact check's roundoff); −1 when none is known. One table per plan node."""
        if self._ko_cache[0] != self.jk[k]:
            self._ko_table(k)  # (set_step has loaded the window's plan node)
        j, k_first, table = self._ko_cache
        if pp.tau2_key != (j, k_first):
            n = self.N * self.nk
            win = np.lib.stride_tricks.sliding_window_view(table, n)[::self.nk]  # (windows, N·nk)
            s = pp.w0ko - win  # rows' room above their lower bound at dy = 0
            with np.errstate(divide="ignore", invalid="ignore"):
                r = np.where(pp.ko_norm > 0, s / pp.ko_norm, np.where(s >= 0, np.inf, -np.inf))
            tau = r.min(axis=1, initial=np.inf) * (1 - 1e-6)
            pp.tau2 = np.where(tau > 0, tau * tau, -1.0)
            pp.tau2_key = (j, k_first)
        i = k - k_first
        return float(pp.tau2[i]) if i < pp.tau2.size else -1.0

    def _predict(self, k: int, dy: np.ndarray):
        """Warm start ``(x, y)``: the solution with no thrust or keep-out row active when it
        satisfies every thrust and keep-out row (then it is the QP's optimum, up to the defects),
        else None (the caller shifts the previous solution). Only for windows of one
        linearisation (``self._uniform[k]``), after :meth:`set_step`. The returned arrays are the
        predictor's buffers (overwritten by the next call)."""
        pp = self._prediction(k)
        code = kernels.predict(dy, self._l, self._u, self._r_in, self._r_ko, self._ko_bound(pp, k), self._G_rows_T,
                               self._thrust_room[k], *pp.kernel_args)
        return (pp.x, pp.y) if code == kernels.PREDICTED else None

    def _prediction(self, k: int) -> "_Prediction":
        """The predictor of the window of ``k`` (one linearisation), its keep-out table loaded."""
        pp = self._A_ineq
        if pp is None or pp.rep != self._lin_list[k]:
            pp = self._predictor_rows(self._lin_list[k])
        return pp

    # ---- running -----------------------------------------------------------------------------
    def reset(self) -> None:
        """Forget the last command and the statistics (a new flight)."""
        self._last_k = None
        self._last_cmd = np.zeros((self.robots, 3))
        self.fallbacks = 0
        self.clipped = 0
        self.matrix_updates = 0
        self.predicted = 0  # solves warm-started from the predicted (no active row) solution
        self.slack_max_m = 0.0  # largest keep-out slack in an accepted solution (0: never intruded)
        self._status_counts: dict[int, int] = {}  # by OSQP's status_val (−100: an injected failure)
        self._status_names: dict[int, str] = {}
        self.last_warm_start = None
        self._step_s: list[float] = []
        self._solve_s: list[float] = []
        self._iters: list[int] = []
        self._x_prev = None
        self._y_prev = None
        self.fail_next = 0  # tests: make the next n solves report a failure (an injected QP failure)

    def deviation(self, obs, k: int) -> np.ndarray:
        """``δy = y_obs − y_ref[k]`` (6R,) from an observation."""
        y = np.empty(self.nxr)
        kernels.deviation(obs.robot_pos, obs.robot_vel, obs.target_pos, obs.target_vel, self.y_ref[k], y)
        return y

    def solve(self, k: int, dy: np.ndarray) -> tuple[np.ndarray, bool]:
        """The MPC move at grid index ``k`` for deviation ``dy``: ``(δu_0 (3R,), solved)``.

        Falls back to ``−K δy`` when OSQP does not report "solved" (counted)."""
        self.set_step(k, dy)
        predicted = self._ws_mode == "predict" and self._uniform_list[k] and self._predict(k, dy) is not None
        if self._solve_loaded(k, dy, predicted):
            return self._x_buf[self._du0].copy(), True
        return self._fallback(k, dy), False

    def _solve_loaded(self, k: int, dy: np.ndarray, predicted: bool) -> bool:
        """OSQP's warm start, solve and the accept checks for step ``k``, loaded with ``dy``
        (``predicted``: the prediction in ``self._A_ineq`` passed its checks): True when the
        solution is accepted (then in ``self._x_buf``, and the command ``u_ref + δu_0`` in
        ``self._cmd``, its largest robot norm² in ``self._cmd_f2``)."""
        if predicted:
            pp = self._A_ineq
            pp.load_warm_start()
            ws = pp.warm_point
            self.predicted += 1
        else:
            ws = self.warm_point(k, dy, self._x_prev, self._y_prev, False)
            if ws is not None:
                self._warm_start(ws[0], ws[1])
        ct = self._ct_predicted if predicted else self._ct_iterating
        if ct != self._ct:
            self._qp.set_check_termination(ct)
            self._ct = ct
        self.last_warm_start = ws  # (x, y, predicted) or None: what this solve started from
        t0 = time.perf_counter()
        status, iters = self._qp.solve()
        self._solve_s.append(time.perf_counter() - t0)
        return self._accept(k, dy, status, iters)

    def _load_window(self, k: int) -> None:
        """What changes only across plan nodes or linearisations: the thrust bounds of the
        window of ``k`` and, where the window changed, the matrix values."""
        key = self._thr_keys[k]
        if key < 0 or key != self._thr_loaded:  # the thrust bounds change only across plan nodes
            self._u_in[:] = self._hu_grid[k:k + self.N].ravel()
            self._l_in[:] = self._hl_grid[k:k + self.N].ravel()
            self._thr_loaded = key
        fast = self._fast_keys[k]
        if fast < 0 or fast != self._window_fast:
            self._fill_window(k)

    def set_step(self, k: int, dy: np.ndarray) -> None:
        """Load step ``k``'s data into the QP: bounds (initial state, defects, thrust, keep-out)
        and, where the window changed, matrix values."""
        self._load_window(k)
        table, offset = self._ko_table(k)
        kernels.load_bounds(dy, self._l, self._u, self._defect_flat, k, self.N, table, offset, self._r_ko,
                            self._n_ko)
        self._update_bounds()

    def check_termination(self, predicted: bool) -> int:
        """OSQP's check_termination for a solve: ``mpc.predicted_check_termination`` when warm
        started from the prediction (an optimum, accepted after one iteration), else
        ``osqp.check_termination`` (iterating: checking residuals costs)."""
        return self._ct_predicted if predicted else self._ct_iterating

    def warm_point(self, k: int, dy: np.ndarray, x_prev, y_prev, predicted: bool | None = None):
        """The warm start of step ``k`` (after :meth:`set_step`) under ``mpc.warm_start``:
        ``(x, y, predicted)``, or None to let OSQP start from its last iterate ("previous", or no
        accepted previous solution to shift). ``predicted``: the outcome of :meth:`_predict` for
        this step when already known (None: found here)."""
        ws = self._ws_mode
        if ws == "predict" and self._uniform_list[k]:
            if predicted is None:
                predicted = self._predict(k, dy) is not None
            if predicted:
                return self._A_ineq.x, self._A_ineq.y, True
        if x_prev is not None and ws in ("shift", "predict"):
            return x_prev[self._xshift], y_prev[self._yshift], False
        if ws == "none":
            return np.zeros(self.nz), np.zeros(self.m), False
        return None

    def _accept(self, k: int, dy: np.ndarray, status: int, iters: int):
        self._iters.append(iters)
        ok = status in self._accept_status
        if self.fail_next > 0:
            self.fail_next -= 1
            ok, status = False, -100
        n = self._status_counts.get(status)
        if n is None:  # a status seen for the first time: OSQP's own name for it
            self._status_names[status] = "injected failure" if status == -100 else self._qp.status
        self._status_counts[status] = (n or 0) + 1
        if ok:
            smax, self._cmd_f2 = kernels.take_solution(self._qp.x, self._qp.y, self._x_buf, self._y_buf,
                                                       self._s_cols.start, self._s_cols.stop, self._du0.start,
                                                       self.u_ref[k], self._cmd)
            ok = smax == smax  # not NaN: every entry finite
        if ok:
            self._x_prev, self._y_prev = self._x_buf, self._y_buf
            if smax > self.slack_max_m:
                self.slack_max_m = smax
            return True
        self.fallbacks += 1
        self._x_prev = self._y_prev = None
        return False

    def _fallback(self, k: int, dy: np.ndarray) -> np.ndarray:
        """The move when OSQP's solution is refused: the LQR feedback ``−K δy`` (0 if not finite)."""
        du = -self.Kgain[self.jk[k]] @ dy
        return du if np.all(np.isfinite(du)) else np.zeros(self.nu)

    def _prepare(self, k: int, pos, vel, tpos, tvel) -> int:
        """Step ``k``'s deviation (into ``self._dy``), bounds and, where the window allows, the
        predicted warm start with its checks, in one compiled call: a :mod:`.kernels` code."""
        self._load_window(k)
        table, offset = self._ko_table(k)
        if self._ws_mode == "predict" and self._uniform_list[k]:
            pp = self._prediction(k)
            return kernels.prepare_step(
                pos, vel, tpos, tvel, self.y_ref[k], self._dy, self._l, self._u, self._defect_flat, k, self.N,
                table, offset, self._r_ko, self._n_ko, self._r_in, self._ko_bound(pp, k), self._G_rows_T,
                self._thrust_room[k], *pp.kernel_args)
        if not kernels.deviation(pos, vel, tpos, tvel, self.y_ref[k], self._dy):
            return kernels.NOT_FINITE
        kernels.load_bounds(self._dy, self._l, self._u, self._defect_flat, k, self.N, table, offset, self._r_ko,
                            self._n_ko)
        return kernels.NOT_PREDICTED

    def _compile_step(self) -> None:
        """Compile the step's kernels (or load them from numba's cache) at build time, not in the
        first control step: step 0 prepared at the reference (its bounds are reloaded per step)."""
        R, y = self.robots, self.y_ref[0]
        obs = (y[:3 * R].reshape(R, 3).copy(), y[3 * R:].reshape(R, 3).copy(), np.zeros(3), np.zeros(3))
        self._prepare(0, *obs)
        kernels.take_solution(np.zeros(self.nz), np.zeros(self.m), self._x_buf, self._y_buf, 0, 0, self._du0.start,
                              self.u_ref[0], np.empty(self.nu))
        if self._ws_mode == "predict":  # the path of windows that are not predicted
            kernels.deviation(*obs, y, self._dy)
            kernels.load_bounds(self._dy, self._l, self._u, self._defect_flat, 0, self.N, *self._ko_table(0),
                                self._r_ko, self._n_ko)

    def __call__(self, t: float, obs) -> np.ndarray:
        tau = float(t) - self.t0
        if tau < -1e-9 or tau >= self._T_end:
            return np.zeros((self.robots, 3))
        k = int(math.floor(tau / self.dt + 1e-6))
        if k >= self.K:
            return np.zeros((self.robots, 3))
        if k == self._last_k:
            return self._last_cmd.copy()
        t_start = time.perf_counter()
        dy = self._dy
        code = self._prepare(k, obs.robot_pos, obs.robot_vel, obs.target_pos, obs.target_vel)
        if code == kernels.NOT_FINITE:
            self.fallbacks += 1
            cmd = self.u_ref[k].reshape(self.robots, 3).copy()
            f2 = np.inf
        else:
            self._update_bounds()
            if self._solve_loaded(k, dy, code == kernels.PREDICTED):
                cmd, f2 = self._cmd.reshape(self.robots, 3).copy(), self._cmd_f2
            else:
                cmd, f2 = (self.u_ref[k] + self._fallback(k, dy)).reshape(self.robots, 3), np.inf
        if f2 > self._fmax2:  # else no robot's norm can exceed max_thrust_n
            norm = np.sqrt(np.einsum("ra,ra->r", cmd, cmd))
            over = norm > self.fmax
            if over.any():  # only the fallback or OSQP's tolerance can get here; counted
                self.clipped += int(over.sum())
                cmd[over] *= (self.fmax / norm[over])[:, None]
        self._last_k, self._last_cmd = k, cmd
        self._step_s.append(time.perf_counter() - t_start)
        return cmd.copy()

    # ---- reporting ---------------------------------------------------------------------------
    @property
    def status_counts(self) -> dict[str, int]:
        """Solves by OSQP's status ("solved", "maximum iterations reached", …; "injected failure")."""
        return {self._status_names[v]: n for v, n in self._status_counts.items()}

    def stats(self) -> dict:
        """Solve-time statistics (ms), OSQP iterations, status counts, fallbacks."""
        def q(v, p):
            return float(np.percentile(v, p) * 1e3) if len(v) else float("nan")

        st, so = np.asarray(self._step_s), np.asarray(self._solve_s)
        return {"steps": len(st), "step_median_ms": q(st, 50), "step_p99_ms": q(st, 99),
                "step_max_ms": float(st.max() * 1e3) if len(st) else float("nan"),
                "solve_median_ms": q(so, 50), "solve_p99_ms": q(so, 99),
                "solve_max_ms": float(so.max() * 1e3) if len(so) else float("nan"),
                "iterations_median": float(np.median(self._iters)) if self._iters else float("nan"),
                "failures": int(self.fallbacks), "clipped": int(self.clipped),
                "matrix_updates": int(self.matrix_updates), "predicted_warm_starts": int(self.predicted),
                "keep_out_slack_max_m": float(self.slack_max_m),
                "status_counts": self.status_counts,
                "build_s": float(self.build_s), "horizon": self.N, "rate_hz": self.settings.rate_hz,
                "variables": int(self.nz), "constraints": int(self.m), "thrust_facets": int(self.G.shape[0]),
                "thrust_rows_per_robot": int(self.G_rows.shape[0]),
                "thrust_inradius": float(self.h_unit)}
