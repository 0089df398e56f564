"""The OSQP linear time-varying MPC tracker.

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

Reel-in plans
-------------
A reel-in plan (:func:`tetheropt.plan.reel_in`) is tracked by the same QP on its own reduced model
(:mod:`.reel_model`: point robots on straight, taut, inextensible arms from anchors fixed on the
target). The state is the same (robots relative to the target); the inputs are the thrusts and
the arms' tensions, ``δu = [δF (3R), δT (R)]`` (the model's controls: its arm length is
eliminated, ``l = |x − a|``, and the reel rate is the robot's speed towards its anchor, a function
of the state). Its Jacobians are those of the relative state, ``∂(y_r − y_c)⁺``: an arm pulls the
target too. The tension bounds ``T_min <= T_ref + δT <= T_max`` are one two-sided row per robot
after its thrust rows (exact: the tension is an input); the reel rate ``|w| <= reels.max_rate_m_s``
(two rows) and the arm length ``l >= reels.min_length_m`` are soft rows in the keep-out rows'
place (:class:`.reel_model.ReelRows`: linearised at the window's plan node about the
reference's exact values, slack with the exact L1 penalty ``mpc.reel_penalty``, none past the
plan's end). The reference coasts past the plan's end as for an approach. The settings are the
file's with its ``[reel_in]`` keys (:meth:`.settings.MPCSettings.for_plan`). The command is a
:class:`~tetheropt.sim.Command`: the thrust ``F_ref + δF_0``; the reel rate of the predicted
state (a reel motor is a rate source and the taut cord carries the tension that keeps the robot
moving with it), ``w(δy_0) → w(δy_1)`` interpolated over the step, linearised as the rows are;
the grippers armed within ``mpc.grip_arm_distance_m`` of the docking point and slower over the
surface than ``robots.grip_max_speed_m_s``; a robot that grips holds (no thrust, reel held).
The predicted warm start is not used there (its thrust check knows thrust rows only): "predict"
shifts; the ``[reel_in]`` default is "previous", OSQP's own warm start (fewer iterations there).

Where each part lives: the plan check in :mod:`.plan_check`, the reference, linearisation and
LQR in :mod:`.linearise`, the QP's layout, matrices, bounds and keep-out rows in
:mod:`.qp_assembly`, the predicted warm start in :mod:`.predictor`, the compiled per-step work
in :mod:`.kernels`, OSQP's binding in :mod:`.qp`; this module: the :class:`Tracker` and its step.
"""

from __future__ import annotations

import math
import time

import numpy as np

from . import kernels, qp
from .linearise import interval_params, linearise, lqr, plan_model, reference, relative_state, state_indices, weights
from .plan_check import PlanMismatch, check_plan
from .predictor import Predictor
from .qp_assembly import KEEP_OUT_OFF_M, KeepOut, TrackingQP
from .reel_model import ReelRows
from .settings import DEFAULT_FILE, SettingsError, load_settings

__all__ = ["KEEP_OUT_OFF_M", "PlanMismatch", "Tracker", "check_plan", "plan_model"]


class Tracker:
    """LTV-MPC tracker of an approach or reel-in :class:`~tetheropt.plan.Plan` (module docstring).

    ``tracker(t, observation) -> thrust (robots, 3)`` N, LVLH (a reel-in: a
    :class:`~tetheropt.sim.Command`, :meth:`_reel_call`); ``t`` counts from the plan's start
    plus ``t0``. Before the start and after the plan's end it commands zero (the passive capture).
    Between its own sample instants (``sim.control_rate_hz`` a multiple of ``mpc.rate_hz``) it
    holds the last command.

    Attributes after construction: ``A, B`` (J+1, 6R, 6R)/(J+1, 6R, 3R) linearisations per plan
    interval (the last: the coast; ``lin_index``: the interval whose matrices each shares), ``Q, R``
    weights, ``S, Kgain`` (J+1, …) DARE solution and LQR gain, the reference along the grid
    ``t_grid`` (``jk``, ``u_ref``, ``x_ref``, ``y_ref``, ``defect``; ``K``: the first grid index at or
    after the plan's end), ``G, h_unit`` thrust polytope and its QP rows ``G_rows`` (``two_sided``),
    ``h_int, hl_int`` their bounds per interval; the parts: :attr:`qp` (the QP's layout, matrices
    and bounds, :class:`~.qp_assembly.TrackingQP`), :attr:`keep_out`
    (:class:`~.qp_assembly.KeepOut`), :attr:`predictor` (:class:`~.predictor.Predictor`),
    :attr:`solver` (OSQP); after flying: :meth:`stats`, :attr:`fallbacks`, :attr:`iterations`,
    :attr:`step_times_s`, :attr:`solve_times_s`.
    """

    def __init__(self, problem, plan, settings=DEFAULT_FILE, *, t0: float = 0.0):
        s = load_settings(settings).for_plan(plan.kind)
        self.settings, self.problem, self.plan, self.t0 = s, problem, plan, float(t0)
        check_plan(plan, problem)
        dt = self.dt = s.dt_s
        N = self.N = s.horizon
        T = plan.duration_s
        if N * dt > T + 1e-9:
            raise SettingsError("mpc.horizon", f"{N} stages × {dt:g} s = {N * dt:g} s is longer than the plan"
                                f" ({T:g} s); use at most {int(T / dt + 1e-9)} stages")
        rate = problem.sim.control_rate_hz
        if plan.kind == "reel-in":  # (flown at the reel-in's command rate: plan.verification)
            from ..plan.verification import REEL_IN_CONTROL_RATE_HZ

            rate = max(rate, REEL_IN_CONTROL_RATE_HZ)
        ratio = rate / s.rate_hz
        if ratio < 1 - 1e-9 or abs(ratio - round(ratio)) > 1e-6:
            raise SettingsError("mpc.rate_hz", f"the control rate {rate:g} Hz (sim.control_rate_hz) must be an"
                                f" integer multiple of mpc.rate_hz = {s.rate_hz:g}")
        t_build = time.perf_counter()
        model = self.model = plan_model(problem, plan, dt)
        R = self.robots = plan.robots
        self.reel = plan.kind == "reel-in"
        self.fmax = float(problem.robots.max_thrust_n)
        self.nxr, self.nu = 6 * R, (4 if self.reel else 3) * R
        self._ridx, self._tidx = state_indices(model, R)
        self.J = plan.intervals
        self.p, self.p_int = interval_params(model, plan)
        self.K = int(math.ceil(T / dt - 1e-9))  # first grid index at or after the plan's end
        ref = reference(plan, model, self.p_int, dt, self.K, N, self.relative)
        self.jk, self.u_int, self.u_ref, self.t_grid = ref.jk, ref.u_int, ref.u_ref, ref.t_grid
        self.x_ref, self.y_ref, self.defect = ref.x_ref, ref.y_ref, ref.defect
        self.A, self.B, self.lin_index = linearise(plan, model, dt, self.u_int, self.p_int, self._ridx,
                                                   self._tidx if self.reel else None, s.merge_rtol)
        self.Q, self.R = weights(s, R, R if self.reel else 0)
        self.S, self.Kgain = lqr(self.A, self.B, self.Q, self.R)
        if self.reel:  # the reel rows (rate, length) in the keep-out rows' place; tension bounds on the inputs
            ko = self.keep_out = ReelRows(plan, model, self.x_ref, self.jk, N, s.merge_rtol)
            fixed = ~ko.live
            tension = (float(plan.meta["min_tension_n"]), float(plan.meta["max_tension_n"]), fixed)
            penalty = s.reel_penalty
        else:
            ko = self.keep_out = KeepOut(plan, problem, self.relative, self.y_ref, self.t_grid, self.jk, N)
            tension = penalty = None
        self.centroid, self.nk, self.ko_normal = ko.centroid, ko.nk, ko.normal
        q = self.qp = TrackingQP(s, N, R, self.fmax, self.A, self.B, self.S, self.Q, self.R, self.u_int, self.jk,
                                 self.lin_index, self.defect, ko, tension, penalty)
        self.G, self.h_unit, self.G_rows, self.two_sided = q.G, q.h_unit, q.G_rows, q.two_sided
        self.h_int, self.hl_int = q.h_int, q.hl_int
        self.nz, self.m, self.rows, self.cols = q.nz, q.m, q.rows, q.cols
        q.clip_bounds(qp.osqp_infinity())
        self._qp = qp.make_solver(q.P, q.q, q.A, q.l, q.u, s.osqp, s.osqp_binding)
        self.predictor = Predictor(q, ko, self._qp)
        # per-step data, bound here for the step's lookups
        self._l, self._u, self._l_in, self._u_in = q.l, q.u, q.l_in, q.u_in
        self._hu_grid, self._hl_grid, self._defect_flat = q.hu_grid, q.hl_grid, q.defect_flat
        self._r_in, self._r_ko, self._n_ko = q.r_in, q.r_ko, q.n_ko
        self._G_rows_T, self._thrust_room = q.G_rows_T, q.thrust_room
        self._uniform_list, self._thr_keys, self._fast_keys = q.uniform_list, q.thr_keys, q.fast_keys
        self._xshift, self._yshift, self._s_cols, self._du0 = q.xshift, q.yshift, q.s_cols, q.du0
        self._ko_table, self._window, self._ko_bound = ko.table, self.predictor.window, self.predictor.ko_bound
        self._thr_loaded = -2  # the key of the thrust bounds in l, u (−2: set up for window 0)
        self._update_bounds = self._qp.bounds_updater(self._l, self._u)
        self._warm_start = self._qp.warm_start
        self._x_buf, self._y_buf = np.empty(self.nz), np.empty(self.m)  # the last accepted solution
        self._cmd, self._cmd_f2 = np.empty(self.nu), np.inf  # its command u_ref + δu_0, largest norm²
        self._dy = np.empty(self.nxr)  # the step's deviation (the compiled step writes it)
        self._ct = self._ct_iterating = self._qp.check_termination
        self._ct_predicted = int(s.predicted_check_termination)
        # a reel-in's window rides its plan's tension and rate bounds: the prediction with no row
        # active is not built for it (its thrust check knows thrust rows only); it shifts instead
        self._ws_mode = "shift" if self.reel and s.warm_start == "predict" else s.warm_start
        self._accept_status = (1, 2) if s.accept_inaccurate else (1,)  # OSQP's solved (, inaccurate)
        self._fmax2 = self.fmax * self.fmax * (1 - 1e-12)  # below: no robot's command can be clipped
        self._T_end = plan.duration_s - 1e-9
        if self.reel:
            m = plan.meta
            self.dock_body = np.asarray(m["docking_points_body_m"], float).reshape(R, 3)
            self.v_max = float(m["max_reel_rate_m_s"])
            self.grip_speed = float(problem.robots.grip_max_speed_m_s)
            self.grip_distance = float(s.grip_arm_distance_m)
            self._iy1 = slice(self.nxr, 2 * self.nxr)  # δy_1 in the QP's variables
            self._rate_coef = np.ascontiguousarray(ko.coef[:, R:2 * R])  # (J+1, R, 6R): w's slopes per node
        if self._ws_mode == "predict" and q.uniform[0]:
            self.predictor.kkt(int(q.lin_grid[0]))  # the first window's, at build time
        self._compile_step()
        self.build_s = time.perf_counter() - t_build
        self.reset()

    def relative(self, x_full: np.ndarray) -> np.ndarray:
        """Robots' state relative to the target, ``(…, 6R)``, from model states ``(…, nx)``."""
        return relative_state(x_full, self._ridx, self._tidx, self.robots)

    def keep_out_lower(self, k: int) -> np.ndarray:
        """Lower bounds of the keep-out rows of stages k+1..k+N (:meth:`.KeepOut.lower`)."""
        return self.keep_out.lower(k)

    @property
    def solver(self):
        """The OSQP solver (:class:`.qp.CSolver` on OSQP's C API, or :class:`.qp.PySolver`)."""
        return self._qp

    @property
    def iterations(self) -> list[int]:
        """OSQP's iterations of every solve since :meth:`reset`."""
        return self._iters

    @property
    def step_times_s(self) -> list[float]:
        """Wall time of every control step (:meth:`__call__` that solved) since :meth:`reset`, s."""
        return self._step_s

    @property
    def solve_times_s(self) -> list[float]:
        """Wall time of every OSQP solve since :meth:`reset`, s."""
        return self._solve_s

    def _fill_window(self, k0: int) -> None:
        """Put the window of ``k0``'s matrix values into the QP and OSQP (changed entries only)."""
        kw = self.qp.fill_window(k0)
        if kw:
            self._qp.update_matrices(**kw)
            self.matrix_updates += 1
            self.predictor.invalidate()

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
        predicted = self._ws_mode == "predict" and self._uniform_list[k] and self.predictor.predict(k, dy) is not None
        if self._solve_loaded(k, dy, predicted):
            return self._x_buf[self._du0].copy(), True
        return self._fallback(k, dy), False

    def _solve_loaded(self, k: int, dy: np.ndarray, predicted: bool) -> bool:
        """OSQP's warm start, solve and the accept checks for step ``k``, loaded with ``dy``
        (``predicted``: the predictor's current prediction passed its checks): True when the
        solution is accepted (then in ``self._x_buf``, and the command ``u_ref + δu_0`` in
        ``self._cmd``, its largest robot norm² in ``self._cmd_f2``)."""
        if predicted:
            pp = self.predictor.current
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
        if fast < 0 or fast != self.qp.window_fast:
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
        accepted previous solution to shift). ``predicted``: the outcome of :meth:`.Predictor.predict` for
        this step when already known (None: found here)."""
        ws = self._ws_mode
        if ws == "predict" and self._uniform_list[k]:
            if predicted is None:
                predicted = self.predictor.predict(k, dy) is not None
            if predicted:
                pp = self.predictor.current
                return pp.x, pp.y, True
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
                                                       self.u_ref[k], self._cmd, 3 * self.robots)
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
            pp = self._window(k)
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
                              self.u_ref[0], np.empty(self.nu), 3 * R)
        if self._ws_mode == "predict":  # the path of windows that are not predicted
            kernels.deviation(*obs, y, self._dy)
            kernels.load_bounds(self._dy, self._l, self._u, self._defect_flat, 0, self.N, *self._ko_table(0),
                                self._r_ko, self._n_ko)

    def __call__(self, t: float, obs) -> np.ndarray:
        if self.reel:
            return self._reel_call(t, obs)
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
            self._clip_to_ball(cmd)
        self._last_k, self._last_cmd = k, cmd
        self._step_s.append(time.perf_counter() - t_start)
        return cmd.copy()

    # ---- reel-in -----------------------------------------------------------------------------
    def _reel_move(self, k: int, obs) -> None:
        """The MPC move at grid index ``k`` of a reel-in: the thrust ``u_ref + δF_0`` (clipped to
        the ball) and the reel rates at the step's start and end, ``w(δy_0)`` and ``w(δy_1)`` of the
        QP's prediction (linearised as its rows), into ``self._reel``."""
        R, nt = self.robots, 3 * self.robots
        dy = self._dy
        code = self._prepare(k, obs.robot_pos, obs.robot_vel, obs.target_pos, obs.target_vel)
        C = self._rate_coef[self.jk[k]]  # the window's reel-rate slopes (its rows')
        w_ref = self.keep_out.w_ref
        if code == kernels.NOT_FINITE:
            self.fallbacks += 1
            F, w0, w1, f2 = self.u_ref[k, :nt].copy(), w_ref[k].copy(), w_ref[k + 1].copy(), np.inf
        else:
            self._update_bounds()
            w0 = w_ref[k] + C @ dy
            if self._solve_loaded(k, dy, False):
                F, f2 = self._cmd[:nt].copy(), self._cmd_f2
                w1 = w_ref[k + 1] + C @ self._x_buf[self._iy1]
            else:
                j = self.jk[k]
                du = self._fallback(k, dy)
                F, f2 = self.u_ref[k, :nt] + du[:nt], np.inf
                w1 = w_ref[k + 1] + C @ (self.A[j] @ dy + self.B[j] @ du + self.defect[k])
        F = F.reshape(R, 3)
        if f2 > self._fmax2:  # else no robot's norm can exceed max_thrust_n
            self._clip_to_ball(F)
        self._reel = (k, F, w0, w1)

    def _clip_to_ball(self, thrust: np.ndarray) -> None:
        """Scale, in place, each robot's row of ``thrust`` (R, 3) N longer than ``max_thrust_n``
        back onto the ball; only the fallback or OSQP's tolerance gets there, so each is counted."""
        norm = np.sqrt(np.einsum("ra,ra->r", thrust, thrust))
        over = norm > self.fmax
        if over.any():
            self.clipped += int(over.sum())
            thrust[over] *= (self.fmax / norm[over])[:, None]

    def grip_armed(self, obs) -> np.ndarray:
        """(R,) 1 where a robot's gripper is armed: it grips already, or its centre is within
        ``mpc.grip_arm_distance_m`` of its docking point (the plan's body point carried by the
        observed target) and slower over the surface there than ``robots.grip_max_speed_m_s``."""
        from ..orbit import quat_matrix

        q = np.asarray(obs.target_quat, float)
        Rm = quat_matrix(q / np.linalg.norm(q))
        Om = Rm @ np.asarray(obs.target_omega, float)  # relative to LVLH, LVLH axes
        rel = np.asarray(obs.robot_pos) - obs.target_pos
        miss = rel - self.dock_body @ Rm.T
        v_rel = np.asarray(obs.robot_vel) - (obs.target_vel + np.cross(Om, rel))
        near = (np.linalg.norm(miss, axis=1) <= self.grip_distance) & \
            (np.linalg.norm(v_rel, axis=1) < self.grip_speed)
        return (near | (np.asarray(obs.grip) != 0)).astype(np.int64)

    def _reel_call(self, t: float, obs):
        """A reel-in's :class:`~tetheropt.sim.Command`: thrust, reel rate (interpolated between the
        MPC move's start and end rates, within ``reels.max_rate_m_s``) and the grippers
        (:meth:`grip_armed`); a robot that grips holds (no thrust, reel held); before the start and
        after the plan's end no thrust and the reels held, grippers armed."""
        from ..sim.simulator import Command

        R = self.robots
        tau = float(t) - self.t0
        k = int(math.floor(tau / self.dt + 1e-6))
        if tau < -1e-9 or tau >= self._T_end or k >= self.K:
            return Command(thrust=np.zeros((R, 3)), reel_rate=np.zeros(R), grip=np.ones(R, np.int64))
        if k != self._last_k:
            t_start = time.perf_counter()
            self._reel_move(k, obs)
            self._last_k = k
            self._step_s.append(time.perf_counter() - t_start)
        _, F, w0, w1 = self._reel
        a = min(max(tau / self.dt - k, 0.0), 1.0)
        w = np.clip(w0 + a * (w1 - w0), -self.v_max, self.v_max)
        F = F.copy()
        grip = self.grip_armed(obs)
        held = np.asarray(obs.grip) != 0
        F[held], w[held] = 0.0, 0.0
        return Command(thrust=F, reel_rate=w, grip=grip)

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
