"""Per-step time of the MPC tracker against the bare OSQP solve and a cvxpy version (issue 4).

Cases: the 4-robot LEO approach (problems/approach_leo.toml: 24 tracked states, 12 inputs) at
horizons 10, 30 and 60, and 8 free robots (48 states, 24 inputs) at horizon 30. Each case flies
``--steps`` MPC steps of the approach's middle in closed loop, with the problem file's kind of
disturbances (initial dispersion 0.5 m / 0.01 m/s, thrust noise 1 %, bias 2 %, misalignment
0.5°, nav noise 0.05 m / 0.005 m/s) on a plant that is the tracker's own linear model (the plan
model is linear HCW: the exact discrete step), so that only the controller is timed.

Columns, all measured in the same run, per step, ms:

- ``tracker``: the whole ``tracker(t, observation)`` call (deviation, vector updates, matrix
  updates when the window crosses a plan node, warm start, solve, extraction, checks);
- ``bare``: the ``OSQP.solve()`` call inside it (the floor: the same QP, data and warm start);
- ``cvxpy``: the same MPC written with cvxpy Parameters (x0, defect window, thrust bounds,
  keep-out bounds; A, B, G constant as the plan is LTI), solved by OSQP with the same tolerances
  and warm start, fed the same states as the tracker saw (skipped with a message when cvxpy is
  not installed: ``pip install -e .[bench]``).

Writes ``benchmarks/results/mpc_step.json``. Run: ``python benchmarks/mpc_step.py [--steps N]``.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
import warnings
from pathlib import Path
from types import SimpleNamespace

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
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


def closed_loop(tracker, problem, steps: int, k_start: int, record_states: bool = False):
    """Fly ``steps`` MPC steps on the tracker's own linear model with thruster and nav errors."""
    from tetheropt.nav import DisturbedCase

    case = DisturbedCase(problem)
    R = tracker.robots
    tracker.reset()
    k = k_start
    y = tracker.y_ref[k].copy()
    y[:3 * R] += case.dpos.ravel()
    y[3 * R:] += case.dvel.ravel()
    zeros = np.zeros(3)
    seen, true_dev = [], []
    for i in range(steps):
        obs = SimpleNamespace(robot_pos=y[:3 * R].reshape(R, 3), robot_vel=y[3 * R:].reshape(R, 3),
                              target_pos=zeros, target_vel=zeros)
        obs = case.sensor(obs)
        if record_states:
            seen.append(tracker.deviation(obs, k + i))
        cmd = tracker((k + i) * tracker.dt + tracker.t0, obs)
        f = case.thrusters(cmd).ravel()
        j = tracker.jk[k + i]
        # exact linear plant: deviation dynamics around the reference
        dy = y - tracker.y_ref[k + i]
        true_dev.append(dy)
        dy = tracker.A[j] @ dy + tracker.B[j] @ (f - tracker.u_ref[k + i]) + tracker.defect[k + i]
        y = tracker.y_ref[k + i + 1] + dy
    return (seen, np.asarray(true_dev)) if record_states else np.asarray(true_dev)


class CvxpyMPC:
    """The tracker's QP written in cvxpy with Parameters (same variables, costs, constraints)."""

    def __init__(self, tracker):
        import cvxpy as cp

        tr, N = tracker, tracker.N
        self.tr = tr
        j = tr.jk[len(tr.jk) // 2]
        A, B, S = tr.A[j], tr.B[j], tr.S[j]
        nx, nu, nk, R = tr.nxr, tr.nu, tr.nk, tr.robots
        nf = tr.G.shape[0]
        self.y0 = cp.Parameter(nx)
        self.c = cp.Parameter((N, nx))
        self.h = cp.Parameter((N, R * nf))
        self.lb = cp.Parameter((N, nk))
        self.nrm = tr.ko_normal[j]
        Y = cp.Variable((N + 1, nx))
        U = cp.Variable((N, nu))
        s = cp.Variable((N, nk))
        Gb = np.kron(np.eye(R), tr.G)
        C = np.zeros((nk, nx))  # keep-out rows on the position part
        for i in range(R):
            C[i, 3 * i:3 * i + 3] = self.nrm[i]
        if tr.centroid:
            C[R, :3 * R] = np.tile(self.nrm[R] / R, R)
        cost = 0
        cons = [Y[0] == self.y0, s >= 0]
        for k in range(N):
            cost += cp.quad_form(Y[k], tr.Q) + cp.quad_form(U[k], tr.R)
            cons += [Y[k + 1] == A @ Y[k] + B @ U[k] + self.c[k], Gb @ U[k] <= self.h[k],
                     C @ Y[k + 1] + s[k] >= self.lb[k]]
        cost += cp.quad_form(Y[N], S) + 2 * tr.settings.keep_out_penalty * cp.sum(s)
        self.prob = cp.Problem(cp.Minimize(0.5 * cost), cons)
        self.U = U
        o = tr.settings.osqp
        self.opts = {k: o[k] for k in ("eps_abs", "eps_rel", "max_iter", "polishing", "adaptive_rho",
                                       "check_termination") if k in o}
        if "polishing" in self.opts:
            self.opts["polish"] = self.opts.pop("polishing")

    def step(self, k, dy):
        tr, N = self.tr, self.tr.N
        self.y0.value = dy
        self.c.value = tr.defect[k:k + N]
        self.h.value = tr.h_int[tr.jk[k:k + N]]
        lb = tr.keep_out_lower(k).reshape(N, tr.nk)
        self.lb.value = np.where(np.isfinite(lb), lb, -1e9)
        self.prob.solve(solver="OSQP", warm_start=True, **self.opts)
        return self.U.value[0]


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
    cases = [(4, h) for h in horizons] + [(8, 30)]
    plans = {}
    for robots, N in cases:
        if robots not in plans:
            plans[robots] = make_case(robots)
        problem, plan = plans[robots]
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            tr = Tracker(problem, plan, base.with_values(horizon=N))
        k_start = tr.K // 2 - steps // 2
        closed_loop(tr, problem, 20, k_start)  # warm-up (first factorisation, caches)
        seen, _ = closed_loop(tr, problem, steps, k_start, record_states=True)
        st = tr.stats()
        row = {"robots": robots, "states": tr.nxr, "inputs": tr.nu, "horizon": N, "steps": steps,
               "variables": tr.nz, "constraints": tr.m, "tracker_median_ms": pct(tr._step_s, 50),
               "tracker_p99_ms": pct(tr._step_s, 99), "bare_median_ms": pct(tr._solve_s, 50),
               "bare_p99_ms": pct(tr._solve_s, 99), "iterations_median": st["iterations_median"],
               "iterations_p99": float(np.percentile(tr._iters, 99)), "failures": st["failures"],
               "matrix_updates": st["matrix_updates"]}
        row["ratio_median"] = row["tracker_median_ms"] / row["bare_median_ms"]
        row["ratio_p99"] = row["tracker_p99_ms"] / row["bare_p99_ms"]
        if have_cvxpy:
            cm = CvxpyMPC(tr)
            times = []
            for i, dy in enumerate(seen[: max(50, steps // 4)]):
                t0 = time.perf_counter()
                cm.step(k_start + i, dy)
                times.append(time.perf_counter() - t0)
            row["cvxpy_median_ms"] = pct(times[5:], 50)
            row["cvxpy_p99_ms"] = pct(times[5:], 99)
            row["cvxpy_over_tracker"] = row["cvxpy_median_ms"] / row["tracker_median_ms"]
        rows.append(row)
        print_row(row, header=len(rows) == 1)
    return rows


def print_row(r, header=False):
    if header:
        print(f"{'robots':>6} {'states':>6} {'N':>4} {'tracker med/p99 ms':>19} {'bare med/p99 ms':>17}"
              f" {'ratio med/p99':>14} {'iters med/p99':>14} {'cvxpy med ms':>12} {'cvxpy/trk':>9} {'fail':>4}")
    cv = f"{r['cvxpy_median_ms']:12.2f} {r['cvxpy_over_tracker']:9.1f}" if "cvxpy_median_ms" in r \
        else f"{'skipped':>12} {'-':>9}"
    print(f"{r['robots']:>6} {r['states']:>6} {r['horizon']:>4} {r['tracker_median_ms']:9.3f}/{r['tracker_p99_ms']:<9.3f}"
          f" {r['bare_median_ms']:8.3f}/{r['bare_p99_ms']:<8.3f} {r['ratio_median']:6.2f}/{r['ratio_p99']:<7.2f}"
          f" {r['iterations_median']:6.0f}/{r['iterations_p99']:<7.0f} {cv} {r['failures']:>4}")


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--steps", type=int, default=500, help="MPC steps per case (default 500)")
    ap.add_argument("--no-cvxpy", action="store_true", help="skip the cvxpy baseline")
    ap.add_argument("--settings", default=None, help="MPC settings file (default solvers/osqp_mpc.toml)")
    args = ap.parse_args(argv)
    rows = run(args.steps, cvx=not args.no_cvxpy, settings=args.settings)
    out = ROOT / "benchmarks" / "results" / "mpc_step.json"
    out.parent.mkdir(parents=True, exist_ok=True)
    import platform

    out.write_text(json.dumps({"benchmark": "mpc_step", "machine": platform.platform(), "python": sys.version.split()[0],
                               "rows": rows}, indent=2))
    print(f"wrote {out}")


if __name__ == "__main__":
    main()
