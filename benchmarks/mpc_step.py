"""Per-step time of the MPC tracker against the bare OSQP solve and a cvxpy version.

Cases: the 4-robot LEO approach (problems/approach_leo.toml: 24 tracked states, 12 inputs) at
horizons 10, 30 and 60, and 8 free robots (48 states, 24 inputs) at horizon 30. Each case flies
``--steps`` MPC steps of the approach's middle in closed loop, with the problem file's kind of
disturbances (initial dispersion 0.5 m / 0.01 m/s, thrust noise 1 %, bias 2 %, misalignment
0.5°, nav noise 0.05 m / 0.005 m/s) on a plant that is the tracker's own linear model (the plan
model is linear HCW: the exact discrete step), so that only the controller is timed. One more
case, "saturating", releases the 4 robots 20 m / 0.2 m/s off (sigma) at horizon 30: the thrust
rows bind for the first steps, the prediction is refused and OSQP iterates from the shifted
previous solution.

Case "reel-in": the tracker on a reel-in plan (tests/test_reel_in_tracking.py's start: robot 1
reeled over the cube's edge onto its docking point, robot 0 gripping; 12 tracked states, 8 inputs:
thrust and arm tension, the reel rows in the keep-out rows' place; settings [reel_in]: horizon 15),
flown in the simulator itself (the plan's reduced model is not the plant's, so the plant cannot
be the tracker's own model) from four starts: the plan's, robot 1 kicked 5 cm/s across its arm,
that with a 20 N pre-load, the pre-load alone; 80 MPC steps each, the twins replaying after each
flight; no cvxpy column (its baseline is written for thrust-only windows of one linearisation).

Columns, all measured in the same run, per step, ms:

- ``tracker``: the whole ``tracker(t, observation)`` call (deviation, vector updates, matrix
  updates when the window crosses a plan node, warm start, solve, extraction, checks);
- ``bare``: ``OSQP.solve()`` (OSQP's Python interface) on a twin of the step's QP, loaded
  untimed with the same data, check_termination and warm start, replayed in passes of its own
  after every 100 steps of the flight, so that both see the same machine (the floor: the same
  solve, the same iterations; checked); the first step of each block, cold after the other
  passes, is left out of every column;
- ``own``: the tracker's own work per step, the whole call minus its own solve call (µs, median
  and p99 of the per-step differences): the deviation, bounds, prediction and checks, OSQP's
  vector update and warm start, the bookkeeping;
- ``plain``: the same replay, but warm-started by OSQP itself from its previous solution: what a
  step costs without the tracker's predicted warm start; ``trk/plain`` is the tracker's whole
  step over it;
- ``cvxpy``: the same MPC written with cvxpy Parameters (x0, defect window, thrust bounds,
  keep-out bounds; A, B, S, G and the keep-out normals constant: its steps lie in one plan
  interval and one linearisation, checked), solved by OSQP with the same OSQP options and the
  same warm start (the tracker's warm-start point of each step, computed from cvxpy's own
  previous solution outside the timing and handed to cvxpy's cached solver), fed the same states
  as the tracker saw. The QP is checked to be the tracker's: same variables, same P and q, every
  cvxpy row one tracker row or one side of a two-sided one (cvxpy has no two-sided rows, so the
  thrust rows appear twice there); ``cvxpy_move_diff_max_n`` is the largest difference of the
  first moves after its warm-up. Skipped with a message when cvxpy is not installed
  (``pip install -e .[bench]``).

The timed loops run with the objects of the set-up frozen out of Python's cyclic garbage collector
(``gc.freeze()``, as a real-time control process would do): otherwise a full collection over the
process's CasADi and cvxpy objects stalls one step in ~15 by ~4 ms, for the tracker and cvxpy
alike, and the p99 measures that.

Writes ``benchmarks/results/mpc_step.json``. Run: ``python benchmarks/mpc_step.py [--steps N]``.
"""

from __future__ import annotations

import argparse
import gc
import json
import sys
import time
import warnings
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import scipy.sparse as sp

ROOT = Path(__file__).resolve().parents[1]
BLOCK = 100  # steps of the flight between the twins' replays
SATURATING = {"disturbances.initial_position_sigma_m": 20.0, "disturbances.initial_velocity_sigma_m_s": 0.2}
DISTURBANCES = {"initial_position_sigma_m": 0.5, "initial_velocity_sigma_m_s": 0.01, "thrust_noise_sigma": 0.01,
                "thrust_bias": 0.02, "thrust_misalignment_deg": 0.5, "nav_position_sigma_m": 0.05,
                "nav_velocity_sigma_m_s": 0.005, "seed": 7}


def make_case(robots: int):
    from tetheropt import load_problem
    from tetheropt.plan import approach

    over = {"disturbances": DISTURBANCES}
    if robots != 4:
        over.update({"tether.topology": "none", "tether.nodes": robots, "robots.count": robots})
    problem = load_problem(ROOT / "problems" / "approach_leo.toml", over)
    return problem, approach(problem)


class StepRecorder:
    """What the tracker's OSQP was given at each step (bounds, matrix values when they changed,
    check_termination, warm start), recorded untimed after each call, to replay to a twin."""

    def __init__(self, tr):
        self.tr, self.steps, self.updates = tr, [], tr.matrix_updates

    def step(self, du_tracker):
        tr = self.tr
        mats = None
        if tr.matrix_updates != self.updates:
            mats, self.updates = (tr.qp.P.data.copy(), tr.qp.A.data.copy()), tr.matrix_updates
        ws = tr.last_warm_start
        self.steps.append((tr.qp.l.copy(), tr.qp.u.copy(), mats, tr.solver.check_termination,
                           None if ws is None else (ws[0].copy(), ws[1].copy()), du_tracker.copy()))


class TwinOSQP:
    """The tracker's QPs of a recorded flight (:class:`StepRecorder`) solved again by a second
    OSQP through OSQP's Python interface, in a pass of its own (the tracker's pass is not slowed
    by the twin's memory traffic, nor the twin's by the tracker's): set up once with the same P,
    q, A, l, u and options; each step's bounds, matrix values, check_termination and
    (``same_warm_start``) warm start loaded untimed; then ``OSQP.solve()`` timed.

    ``same_warm_start=True`` is the floor ("bare"): the same QP from the same point, so the same
    iterations as the tracker's own solve (checked). ``False`` ("plain") lets OSQP warm-start
    itself from its previous solution, as OSQP used without the tracker's predictor would."""

    def __init__(self, tr, P0, A0, l0, u0, same_warm_start: bool):
        import osqp

        self.tr, self.same = tr, same_warm_start
        self.prob = osqp.OSQP()
        self.prob.setup(P0, tr.qp.q, A0, l0, u0, **tr.settings.osqp)
        self.ct = int(self.prob.settings.check_termination)
        self.solve_s, self.iters, self.move_diff = [], [], []

    def replay(self, steps):
        tr = self.tr
        for l, u, mats, ct, ws, du_tracker in steps:
            kw = {"l": l, "u": u}
            if mats is not None:
                kw.update(Px=mats[0], Ax=mats[1])
            self.prob.update(**kw)
            if self.same:
                if ct != self.ct:
                    self.prob.update_settings(check_termination=ct)
                    self.ct = ct
                if ws is not None:
                    self.prob.warm_start(x=ws[0], y=ws[1])
            t0 = time.perf_counter()
            res = self.prob.solve(raise_error=False)
            self.solve_s.append(time.perf_counter() - t0)
            self.iters.append(int(res.info.iter))
            if res.info.status_val == 1:
                self.move_diff.append(float(np.abs(res.x[tr.qp.du0] - du_tracker).max()))
        return self


def closed_loop(tracker, problem, steps: int, k_start: int, record_states: bool = False, recorder=None,
                after_block=None, block: int = 50):
    """Fly ``steps`` MPC steps on the tracker's own linear model with thruster and nav errors
    (``recorder``: a :class:`StepRecorder` called after each step; ``after_block()`` after every
    ``block`` steps, so that the twins replay in alternation with the flight, under the same
    machine load)."""
    from tetheropt.nav import DisturbedCase

    case = DisturbedCase(problem)
    R = tracker.robots
    tracker.reset()
    k = k_start
    y = tracker.y_ref[k].copy()
    y[:3 * R] += case.dpos.ravel()
    y[3 * R:] += case.dvel.ravel()
    zeros = np.zeros(3)
    seen, true_dev, moves = [], [], []
    for i in range(steps):
        obs = SimpleNamespace(robot_pos=y[:3 * R].reshape(R, 3), robot_vel=y[3 * R:].reshape(R, 3),
                              target_pos=zeros, target_vel=zeros)
        obs = case.sensor(obs)
        if record_states:
            seen.append(tracker.deviation(obs, k + i))
        cmd = tracker((k + i) * tracker.dt + tracker.t0, obs)
        if record_states:
            moves.append(cmd.ravel() - tracker.u_ref[k + i])
        if recorder is not None:
            recorder.step(cmd.ravel() - tracker.u_ref[k + i])
        f = case.thrusters(cmd).ravel()
        j = tracker.jk[k + i]
        # exact linear plant: deviation dynamics around the reference
        dy = y - tracker.y_ref[k + i]
        true_dev.append(dy)
        dy = tracker.A[j] @ dy + tracker.B[j] @ (f - tracker.u_ref[k + i]) + tracker.defect[k + i]
        y = tracker.y_ref[k + i + 1] + dy
        if after_block is not None and (i + 1) % block == 0:
            after_block()
    return (seen, np.asarray(true_dev), moves) if record_states else np.asarray(true_dev)


class CvxpyMPC:
    """The tracker's QP written in cvxpy with Parameters: the same variables (δy_0..N, δu, keep-out
    slacks), costs, constraints (thrust rows two-sided as ``lo <= g·u <= hi``: cvxpy writes each
    side as its own row), OSQP options and warm start (the tracker's warm-start point of each step,
    mapped into cvxpy's variable and row order and handed to cvxpy's cached OSQP solver, which
    warm-starts from its cached result).

    A, B, S and the keep-out normals are constants: the windows it is run on use one linearisation
    and one keep-out node (checked), as the plan is LTI there."""

    def __init__(self, tracker, k_first: int, k_last: int):
        import cvxpy as cp

        tr, N = tracker, tracker.N
        self.tr, self.cp = tr, cp
        ko_nodes = set(int(tr.jk[k]) for k in range(k_first, k_last))
        if len(ko_nodes) != 1 or not all(tr.qp.uniform[k_first:k_last]) or \
                len(set(tr.qp.lin_grid[k_first:k_last + N + 1])) != 1:
            raise ValueError("the cvxpy baseline needs steps of one plan node and one linearisation")
        j = tr.jk[k_first]
        A, B, S = tr.A[j], tr.B[j], tr.S[j]
        nx, nu, nk, R = tr.nxr, tr.nu, tr.nk, tr.robots
        nf = tr.G_rows.shape[0]
        self.y0 = cp.Parameter(nx)
        self.c = cp.Parameter((N, nx))
        self.hu = cp.Parameter((N, R * nf))
        self.hl = cp.Parameter((N, R * nf))
        self.lb = cp.Parameter((N, nk))
        nrm = tr.ko_normal[j]
        # one Variable per stage, so that quad_form needs no auxiliary variables (cvxpy adds one
        # per entry for a quad_form of a slice): exactly the tracker's variables
        Y = [cp.Variable(nx) for _ in range(N + 1)]
        U = [cp.Variable(nu) for _ in range(N)]
        s = [cp.Variable(nk) for _ in range(N)]
        Gb = np.kron(np.eye(R), tr.G_rows)
        C = np.zeros((nk, nx))  # keep-out rows on the position part
        for i in range(R):
            C[i, 3 * i:3 * i + 3] = nrm[i]
        if tr.centroid:
            C[R, :3 * R] = np.tile(nrm[R] / R, R)
        cost = 0
        cons = [Y[0] == self.y0]
        for k in range(N):
            cons += [Y[k + 1] == A @ Y[k] + B @ U[k] + self.c[k], Gb @ U[k] <= self.hu[k]]
            if tr.two_sided:
                cons += [Gb @ U[k] >= self.hl[k]]
            cons += [C @ Y[k + 1] + s[k] >= self.lb[k]]
            cost += 0.5 * cp.quad_form(Y[k], tr.Q) + 0.5 * cp.quad_form(U[k], tr.R)
        cons += [sk >= 0 for sk in s]
        cost += 0.5 * cp.quad_form(Y[N], S) + tr.settings.keep_out_penalty * cp.sum(cp.hstack(s))
        self.prob = cp.Problem(cp.Minimize(cost), cons)
        self.Y, self.U, self.s = Y, U, s
        self.opts = {k: v for k, v in tr.settings.osqp.items() if k not in ("verbose", "warm_starting")}
        self.prev = None  # the previous solution in the tracker's variable and row order
        self._map = self._ws = None
        self.iters = []

    def _set(self, k, dy):
        tr, N = self.tr, self.tr.N
        self.y0.value = dy
        self.c.value = tr.defect[k:k + N]
        self.hu.value = tr.h_int[tr.jk[k:k + N]]
        self.hl.value = tr.hl_int[tr.jk[k:k + N]]
        lb = tr.keep_out_lower(k).reshape(N, tr.nk)
        if not np.all(np.isfinite(lb)):
            raise ValueError("the cvxpy baseline runs before arrival (finite keep-out bounds)")
        self.lb.value = lb

    def _build_map(self):
        """cvxpy's OSQP columns and rows <- the tracker's (matched entry by entry, checked)."""
        cp, tr = self.cp, self.tr
        data, _, _ = self.prob.get_problem_data(cp.OSQP)
        pp = data[cp.settings.PARAM_PROB]
        col = np.empty(tr.nz, dtype=np.int64)  # tracker column -> cvxpy column
        nx, nu, nk = tr.nxr, tr.nu, tr.nk
        for vars_, sl, size in ((self.Y, tr.cols["dy"], nx), (self.U, tr.cols["du"], nu), (self.s, tr.cols["s"], nk)):
            for i, var in enumerate(vars_):
                col[sl.start + i * size:sl.start + (i + 1) * size] = pp.var_id_to_col[var.id] + np.arange(size)
        n = data["n_var"]
        if n != tr.nz:
            raise AssertionError(f"cvxpy has {n} variables, the tracker {tr.nz}")
        inv = np.empty(n, dtype=np.int64)
        inv[col] = np.arange(tr.nz)
        # the same cost: P and q
        Pt = sp.csc_matrix(tr.qp.P)
        Pfull_t = Pt + Pt.T - sp.diags(Pt.diagonal())
        Pfull_c = sp.csc_matrix(data["P"])[col][:, col]
        Pfull_c = Pfull_c + sp.triu(Pfull_c, 1).T if sp.tril(Pfull_c, -1).nnz == 0 else Pfull_c  # upper only
        if abs(Pfull_t - Pfull_c).max() > 1e-9 * abs(Pfull_t).max():
            raise AssertionError("cvxpy's P is not the tracker's")
        if np.abs(np.asarray(data["q"])[col] - tr.qp.q).max() > 1e-12:
            raise AssertionError("cvxpy's q is not the tracker's")
        # rows: match each cvxpy row to a tracker row by its entries (sign: which side)
        At = sp.csr_matrix(tr.qp.A)
        keys = {}
        for r in range(At.shape[0]):
            a, b = At.indptr[r], At.indptr[r + 1]
            nzm = At.data[a:b] != 0  # explicit zeros (the box facets' rows) are no entries
            cc, vv = col[At.indices[a:b][nzm]], At.data[a:b][nzm]
            o = np.argsort(cc)
            keys[(tuple(cc[o]), tuple(np.round(vv[o], 12)))] = r
        Ac = sp.csr_matrix(sp.vstack([data["A"], data["F"]]))
        n_eq = data["A"].shape[0]
        rows, sign = np.empty(Ac.shape[0], dtype=np.int64), np.empty(Ac.shape[0])
        for r in range(Ac.shape[0]):
            a, b = Ac.indptr[r], Ac.indptr[r + 1]
            nzm = Ac.data[a:b] != 0
            cc, vv = Ac.indices[a:b][nzm], Ac.data[a:b][nzm]
            o = np.argsort(cc)
            for sg in (1.0, -1.0):
                key = (tuple(cc[o]), tuple(np.round(sg * vv[o], 12)))
                if key in keys:
                    rows[r], sign[r] = keys[key], sg
                    break
            else:
                raise AssertionError(f"cvxpy row {r} matches no tracker row")
        counts = np.bincount(rows, minlength=tr.m)
        if np.any(counts == 0):
            raise AssertionError("some tracker rows have no cvxpy row")
        self._map = (col, inv, rows, sign, n_eq)

    def _to_cvxpy(self, x, y):
        col, inv, rows, sign, n_eq = self._map
        xc = x[inv]
        yc = sign * y[rows]
        yc[n_eq:] = np.maximum(yc[n_eq:], 0.0)  # an inequality row is one side of a tracker row
        return xc, yc

    def _from_cvxpy(self, xc, yc):
        col, inv, rows, sign, n_eq = self._map
        y = np.zeros(self.tr.m)
        np.add.at(y, rows, sign * yc)
        return xc[col], y

    def prepare(self, k, dy):
        """The tracker's warm-start point for step ``k`` from cvxpy's own previous solution, in
        cvxpy's order (not timed: the baseline gets it for free)."""
        tr = self.tr
        self._ws = None
        predicted = False
        if self._map is not None:
            tr.set_step(k, dy)  # the tracker's bounds, for its predictor's check
            prev = self.prev or (None, None)
            ws = tr.warm_point(k, dy, prev[0], prev[1])
            if ws is not None:
                self._ws = self._to_cvxpy(ws[0], ws[1])
                predicted = ws[2]
        self.opts["check_termination"] = tr.check_termination(predicted)  # as the tracker would

    def step(self, k, dy):
        """One MPC step (timed): parameters, the warm start from :meth:`prepare` handed to cvxpy's
        cached OSQP solver, cvxpy's solve. Returns the first move."""
        self._set(k, dy)
        cache = self.prob._solver_cache
        if self._ws is not None:
            solver, old_data, res = cache["OSQP"]
            cache["OSQP"] = (solver, old_data, SimpleNamespace(x=self._ws[0], y=self._ws[1], info=res.info))
        self.prob.solve(solver="OSQP", warm_start=True, **self.opts)
        if self._map is None:
            self.tr.set_step(k, dy)  # the tracker's matrices of this window
            self._build_map()
        res = self.prob._solver_cache["OSQP"][2]
        self.iters.append(int(res.info.iter))
        self.prev = self._from_cvxpy(np.asarray(res.x), np.asarray(res.y)) if res.info.status_val == 1 else None
        return self.U[0].value


REEL_IN_STARTS = ({}, {"kick_m_s": (0.0, 0.0, 0.05)}, {"kick_m_s": (0.0, 0.0, 0.05), "preload_n": 20.0},
                  {"preload_n": 20.0})


def run_reel_in(settings=None, flights: int = 4) -> dict:
    """The "reel-in" case (module docstring): one row."""
    sys.path.insert(0, str(ROOT / "tests"))
    from test_reel_in_tracking import hanging, line_problem

    from tetheropt.mpc import Tracker, load_settings
    from tetheropt.plan import reel_in, verify

    base = load_settings(settings or ROOT / "solvers" / "osqp_mpc.toml")
    problem = line_problem()
    sim, dock = hanging(problem)
    plan = reel_in(problem, sim, docking_points=[[0.0, 0.0, 0.0], dock], objective="energy")
    tr = Tracker(problem, plan, base, t0=sim.state.t)
    P0, A0, l0, u0 = tr.qp.P.copy(), tr.qp.A.copy(), tr.qp.l.copy(), tr.qp.u.copy()
    rec = StepRecorder(tr)
    bare, plain = TwinOSQP(tr, P0, A0, l0, u0, True), TwinOSQP(tr, P0, A0, l0, u0, False)
    step_s, solve_s, iters, misses, first = [], [], [], [], []

    def recording(t, obs):
        k0 = tr._last_k
        cmd = tr(t, obs)
        if tr._last_k != k0 and tr._last_k is not None and len(tr.step_times_s) > len(rec.steps):
            rec.step(tr._cmd - tr.u_ref[tr._last_k])
        return cmd

    for i in range(flights):
        start, _ = hanging(problem, **REEL_IN_STARTS[i % len(REEL_IN_STARTS)])
        tr.reset()
        rec.steps = []
        gc.collect()
        gc.freeze()
        rep = verify(plan, problem, recording, start=start)
        gc.unfreeze()
        n0 = len(bare.solve_s)
        bare.replay(rec.steps)
        plain.replay(rec.steps)
        first.append(len(step_s))  # each flight's first step follows the other passes (caches cold): left out
        step_s += tr.step_times_s
        solve_s += tr.solve_times_s
        iters += tr.iterations
        misses.append(rep["docking_miss_m"][1])
        assert len(bare.solve_s) - n0 == len(tr.step_times_s) == len(tr.solve_times_s)
    keep = np.ones(len(step_s), bool)
    keep[first] = False
    step_a, solve_a = np.asarray(step_s)[keep], np.asarray(solve_s)[keep]
    bare_a, plain_a = np.asarray(bare.solve_s)[keep], np.asarray(plain.solve_s)[keep]
    row = {"scenario": "reel-in", "robots": tr.robots, "states": tr.nxr, "inputs": tr.nu, "horizon": tr.N,
           "steps": int(keep.sum()), "block": len(step_s) // flights, "variables": tr.nz, "constraints": tr.m,
           "tracker_median_ms": pct(step_a, 50), "tracker_p99_ms": pct(step_a, 99), "bare_median_ms": pct(bare_a, 50),
           "bare_p99_ms": pct(bare_a, 99), "own_solve_median_ms": pct(solve_a, 50),
           "bare_iterations_equal": bare.iters == iters, "bare_move_diff_max_n": float(max(bare.move_diff, default=float("nan"))),
           "osqp_binding": type(tr.solver).__name__, "iterations_median": float(np.median(iters)),
           "iterations_p99": float(np.percentile(iters, 99)), "failures": tr.fallbacks,
           "warm_start": tr._ws_mode, "check_termination": tr.settings.osqp.get("check_termination"),
           "docking_miss_m": misses}
    return _against_bare_and_plain(row, step_a, solve_a, plain_a, plain.iters, plain.move_diff)


def _against_bare_and_plain(row, step_s, solve_s, plain_s, plain_iters, plain_move_diff):
    """``row`` with the tracker's own work per step (the whole call minus its solve), its ratios
    to the bare solve, and OSQP used plainly on the same QPs (times, iterations, largest move
    difference) and the tracker's ratio to it."""
    row["overhead_median_ms"] = pct(step_s - solve_s, 50)
    row["overhead_p99_ms"] = pct(step_s - solve_s, 99)
    row["ratio_median"] = row["tracker_median_ms"] / row["bare_median_ms"]
    row["ratio_p99"] = row["tracker_p99_ms"] / row["bare_p99_ms"]
    row["plain_median_ms"] = pct(plain_s, 50)
    row["plain_p99_ms"] = pct(plain_s, 99)
    row["plain_iterations_median"] = float(np.median(plain_iters))
    row["tracker_over_plain_median"] = row["tracker_median_ms"] / row["plain_median_ms"]
    row["tracker_over_plain_p99"] = row["tracker_p99_ms"] / row["plain_p99_ms"]
    row["plain_move_diff_max_n"] = float(max(plain_move_diff, default=float("nan")))
    return row


def pct(v, p):
    return float(np.percentile(np.asarray(v) * 1e3, p))


def run(steps: int, horizons=(10, 30, 60), cvx: bool = True, settings=None):
    from tetheropt.mpc import Tracker, load_settings

    base = load_settings(settings or ROOT / "solvers" / "osqp_mpc.toml")
    try:
        import cvxpy  # noqa: F401
        have_cvxpy = cvx
    except ModuleNotFoundError:
        have_cvxpy = False
        if cvx:
            print("cvxpy not installed: skipping the cvxpy baseline (pip install -e .[bench])")
    rows = []
    cases = [(4, h, "nominal") for h in horizons] + [(8, 30, "nominal"), (4, 30, "saturating")]
    plans = {}
    for robots, N, scenario in cases:
        if robots not in plans:
            plans[robots] = make_case(robots)
        problem, plan = plans[robots]
        if scenario == "saturating":  # released 20 m / 0.2 m/s off: the thrust rows bind, OSQP iterates
            problem = problem.with_overrides(SATURATING)
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            tr = Tracker(problem, plan, base.with_values(horizon=N))
        k_start = tr.K // 2 - steps // 2
        # the twins are set up with the tracker and replay its warm-up too: OSQP's adaptive rho
        # carries from solve to solve, so the same history gives the same iterations
        P0, A0, l0, u0 = tr.qp.P.copy(), tr.qp.A.copy(), tr.qp.l.copy(), tr.qp.u.copy()
        rec = StepRecorder(tr)
        bare, plain = TwinOSQP(tr, P0, A0, l0, u0, True), TwinOSQP(tr, P0, A0, l0, u0, False)
        done = [0]

        def replay():  # the steps flown since the last replay, by both twins
            bare.replay(rec.steps[done[0]:])
            plain.replay(rec.steps[done[0]:])
            done[0] = len(rec.steps)

        closed_loop(tr, problem, 20, k_start, recorder=rec)  # warm-up (first factorisation, caches)
        replay()
        for twin in (bare, plain):
            twin.solve_s, twin.iters, twin.move_diff = [], [], []
        rec.steps, done[0] = [], 0
        gc.collect()
        gc.freeze()  # as a real-time control process would: no full collections of the set-up objects
        seen, _, du_seen = closed_loop(tr, problem, steps, k_start, record_states=True, recorder=rec,
                                       after_block=replay, block=BLOCK)
        replay()
        st = tr.stats()
        # the first step of each block follows the other passes (caches cold): left out of every
        # column (1 in BLOCK steps, the tracker's and the twins' alike)
        keep = np.arange(steps) % BLOCK != 0
        step_s, solve_s = np.asarray(tr.step_times_s)[keep], np.asarray(tr.solve_times_s)[keep]
        bare_s, plain_s = np.asarray(bare.solve_s)[keep], np.asarray(plain.solve_s)[keep & (np.arange(steps) >= 20)]
        row = {"scenario": scenario, "robots": robots, "states": tr.nxr, "inputs": tr.nu, "horizon": N, "steps": steps,
               "block": BLOCK, "variables": tr.nz, "constraints": tr.m, "tracker_median_ms": pct(step_s, 50),
               "tracker_p99_ms": pct(step_s, 99), "bare_median_ms": pct(bare_s, 50),
               "bare_p99_ms": pct(bare_s, 99), "own_solve_median_ms": pct(solve_s, 50),
               "bare_iterations_equal": bare.iters == tr.iterations[-len(bare.iters):],
               "bare_move_diff_max_n": float(max(bare.move_diff, default=float("nan"))),
               "osqp_binding": type(tr.solver).__name__, "iterations_median": st["iterations_median"],
               "iterations_p99": float(np.percentile(tr.iterations, 99)), "failures": st["failures"],
               "matrix_updates": st["matrix_updates"], "predicted_warm_starts": st["predicted_warm_starts"],
               "warm_start": tr.settings.warm_start, "check_termination": tr.settings.osqp.get("check_termination")}
        # OSQP used plainly on the same QPs (its own warm start); the first 20 solves warm it up
        _against_bare_and_plain(row, step_s, solve_s, plain_s, plain.iters[20:], plain.move_diff[20:])
        if have_cvxpy:
            n_cvx = min(len(seen), max(50, steps // 4))
            cm = CvxpyMPC(tr, k_start, k_start + n_cvx)
            times, moves = [], []
            for i, dy in enumerate(seen[:n_cvx]):
                cm.prepare(k_start + i, dy)
                t0 = time.perf_counter()
                moves.append(cm.step(k_start + i, dy))
                times.append(time.perf_counter() - t0)
            row["cvxpy_median_ms"] = pct(times[5:], 50)
            row["cvxpy_p99_ms"] = pct(times[5:], 99)
            row["cvxpy_iterations_median"] = float(np.median(cm.iters[5:]))
            row["cvxpy_over_tracker"] = row["cvxpy_median_ms"] / row["tracker_median_ms"]
            # the same QP: cvxpy's first moves against the tracker's on the same states
            row["cvxpy_move_diff_max_n"] = float(np.max(np.abs(np.asarray(moves[5:]) - np.asarray(du_seen[5:n_cvx]))))
            row["cvxpy_rows"] = int(cm._map[2].size)
        gc.unfreeze()
        rows.append(row)
        print_row(row, header=len(rows) == 1)
    return rows


def print_row(r, header=False):
    if header:
        print(f"{'case':>10} {'robots':>6} {'states':>6} {'N':>4} {'tracker med/p99 ms':>19} {'bare med/p99 ms':>17}"
              f" {'ratio med/p99':>14} {'own us med/p99':>15} {'iters med/p99':>14} {'cvxpy med ms':>12}"
              f" {'cvxpy/trk':>9} {'cvx it':>6} {'plain med/p99 ms':>17} {'trk/plain':>10} {'pl it':>5}"
              f" {'fail':>4}")
    cv = f"{r['cvxpy_median_ms']:12.2f} {r['cvxpy_over_tracker']:9.1f} {r['cvxpy_iterations_median']:6.0f}" \
        if "cvxpy_median_ms" in r else f"{'skipped':>12} {'-':>9} {'-':>6}"
    print(f"{r['scenario']:>10} {r['robots']:>6} {r['states']:>6} {r['horizon']:>4} {r['tracker_median_ms']:9.3f}/{r['tracker_p99_ms']:<9.3f}"
          f" {r['bare_median_ms']:8.3f}/{r['bare_p99_ms']:<8.3f} {r['ratio_median']:6.2f}/{r['ratio_p99']:<7.2f}"
          f" {r['overhead_median_ms'] * 1e3:7.0f}/{r['overhead_p99_ms'] * 1e3:<7.0f}"
          f" {r['iterations_median']:6.0f}/{r['iterations_p99']:<7.0f} {cv}"
          f" {r['plain_median_ms']:8.3f}/{r['plain_p99_ms']:<8.3f}"
          f" {r['tracker_over_plain_median']:4.2f}/{r['tracker_over_plain_p99']:<5.2f} {r['plain_iterations_median']:5.0f}"
          f" {r['failures']:>4}")


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--steps", type=int, default=500, help="MPC steps per case (default 500)")
    ap.add_argument("--no-cvxpy", action="store_true", help="skip the cvxpy baseline")
    ap.add_argument("--settings", default=None, help="MPC settings file (default solvers/osqp_mpc.toml)")
    ap.add_argument("--reel-in-only", action="store_true", help="only the reel-in case")
    ap.add_argument("--reel-in-flights", type=int, default=4, help="simulated flights of the reel-in case (default 4)")
    args = ap.parse_args(argv)
    rows = [] if args.reel_in_only else run(args.steps, cvx=not args.no_cvxpy, settings=args.settings)
    rows.append(run_reel_in(args.settings, args.reel_in_flights))
    print_row(rows[-1], header=len(rows) == 1)
    print(f"reel-in docking misses (m): {np.round(rows[-1]['docking_miss_m'], 4).tolist()}, bare iterations equal:"
          f" {rows[-1]['bare_iterations_equal']}")
    out = ROOT / "benchmarks" / "results" / ("mpc_step_reel_in.json" if args.reel_in_only else "mpc_step.json")
    out.parent.mkdir(parents=True, exist_ok=True)
    import platform

    out.write_text(json.dumps({"benchmark": "mpc_step", "machine": platform.platform(), "python": sys.version.split()[0],
                               "rows": rows}, indent=2))
    print(f"wrote {out}")


if __name__ == "__main__":
    main()
