"""Approach planner benchmark (issue 3): build, first solve and warm re-solve vs a plain casadi.Opti.

For N intervals and tether model (quasi-static arms; dynamic reduced tether with M nodes per arm),
times (medians of --repeat runs, wall s) of:
  tetheropt  build  = transcription build (map over intervals, expand to SX, nlpsol);
             first  = first solve (cold); warm = re-solve of a perturbed problem (capture speed +5 %,
             spin) from the previous Plan with its multipliers (IPOPT warm-start options);
             cached = build + first solve of a *new problem of the same structure* (the cache hit:
             what a study case pays)
  opti       the same NLP (same model step, path and terminal Functions, same bounds) written plainly
             with casadi.Opti: one subject_to per interval, no map, no expand; warm = opti.set_initial
             of the previous solution incl. lam_g, same IPOPT warm-start options.
Writes benchmarks/results/plan_approach.json.

  .venv/bin/python benchmarks/plan_approach.py [--repeat 3] [--sizes 50 100 200] [--dynamic 0 1 3]
"""

from __future__ import annotations

import argparse
import json
import statistics
import time
from pathlib import Path

import casadi as ca
import numpy as np

from tetheropt import load_problem
from tetheropt.plan import CACHE, approach
from tetheropt.plan.approach import get_nlp, model_for
from tetheropt.plan.solver import load_solver


def problem(N):
    return load_problem("problems/approach_leo.toml", {"approach.intervals": N})


def perturbed(p):
    return p.with_overrides({"approach.capture_speed_m_s": 15.75, "target.angular_velocity_deg_s": [1, 0.5, 0.2]})


def ours(N, solver):
    CACHE.clear()
    p = problem(N)
    t0 = time.perf_counter()
    plan = approach(p, solver, raise_on_fail=False)
    build_first = time.perf_counter() - t0
    warm = approach(perturbed(p), solver, warm_start=plan, raise_on_fail=False)
    warm2 = approach(perturbed(p), solver, warm_start=plan, raise_on_fail=False)  # warm solver exists now
    t0 = time.perf_counter()
    again = approach(p.with_overrides({"approach.capture_speed_m_s": 14.5}), solver, raise_on_fail=False)
    cached = time.perf_counter() - t0
    return {"build_s": plan.build_s, "first_solve_s": plan.solve_s, "build_first_s": build_first,
            "first_iter": plan.iterations, "status": plan.status, "warm_s": warm2.solve_s,
            "warm_first_call_s": warm.solve_s, "warm_iter": warm2.iterations, "warm_status": warm2.status,
            "cached_build_first_s": cached, "cached_iter": again.iterations}


def opti(N, solver):
    """The same NLP in casadi.Opti, plainly (built from the same symbolic pieces)."""
    st = load_solver(solver)
    p = problem(N)
    a = p.approach
    T = float(a.duration_s)
    model = model_for(p, st, T / N)
    integrator = "imex" if model.tethered else "rk4"
    nlp = get_nlp(model, N, a.objective, st, integrator)  # only its path/terminal Functions are used
    # numbers: take them from a tetheropt solve's setup (same P, bounds)
    ref = approach(p, solver, raise_on_fail=False)
    ms = nlp.ms
    nx, nu = model.nx, model.nu
    P = ref.P
    pm = P[:model.np]
    Pe = P[model.np + 2 * nx:]
    x0 = ref.x[0]
    Fmax = p.robots.max_thrust_n

    def build(prob):
        t0 = time.perf_counter()
        o = ca.Opti()
        X = o.variable(nx, N + 1)
        U = o.variable(nu, N)
        par = o.parameter(len(Pe))
        o.subject_to(X[:, 0] == x0)
        dt = T / N
        J = 0
        for k in range(N):
            if integrator == "rk4":
                o.subject_to(X[:, k + 1] == model.step(X[:, k], U[:, k], pm, dt))
            else:
                o.subject_to(X[:, k + 1] == model.step_imex(X[:, k], U[:, k], pm, dt, X[:, k + 1]))
            g = nlp.path(X[:, k + 1], U[:, k], ca.MX(0, 1), par)
            R = model.robots
            o.subject_to(g[0:R] <= Fmax ** 2)
            K = nlp.n_keepout
            if k < N - 1:
                o.subject_to(g[R:R + K] >= a.keep_out_radius_m ** 2)
            o.subject_to(g[R + K:R + K + nlp.E] <= model.breaking_strain)
            o.subject_to(o.bounded(-Fmax, U[:, k], Fmax))
            J = J + ca.sumsqr(U[:, k]) * dt
        gt = nlp.terminal(X[:, N], par)
        R = model.robots
        rad0 = (3 if model.tethered else 0) + 2 * R
        o.subject_to(gt[:rad0] == 0)
        o.subject_to(o.bounded(1 - a.taut_tolerance, gt[rad0:rad0 + R], 1.0))
        o.subject_to(gt[rad0 + R:] == 0)
        o.minimize(J)
        o.set_value(par, Pe)
        o.set_initial(X, ref.x.T)  # same initial guess quality is not available plainly: use a straight line
        lin = np.linspace(0, 1, N + 1)
        guess = np.outer(x0, 1 - lin) + np.outer(ref.x[-1], lin)
        o.set_initial(X, guess)
        opts = dict(st.ipopt)
        o.solver("ipopt", {"print_time": False, "error_on_fail": False}, opts)
        return o, X, U, par, time.perf_counter() - t0

    o, X, U, par, tb = build(p)
    t0 = time.perf_counter()
    sol = o.solve()
    t_first = time.perf_counter() - t0
    it_first = o.stats()["iter_count"]
    status = o.stats()["return_status"]
    # warm: perturbed capture speed through the parameter, previous solution + multipliers
    Pe2 = Pe.copy()
    Pe2[10] = 15.75
    o2 = o.copy() if hasattr(o, "copy") else o
    o.set_value(par, Pe2)
    o.set_initial(sol.value_variables())
    o.set_initial(o.lam_g, sol.value(o.lam_g))
    opts = dict(st.ipopt)
    opts.update(st.warm_start)
    opts["warm_start_init_point"] = "yes"
    o.solver("ipopt", {"print_time": False, "error_on_fail": False}, opts)
    t0 = time.perf_counter()
    o.solve()
    t_warm = time.perf_counter() - t0
    return {"build_s": tb, "first_solve_s": t_first, "build_first_s": tb + t_first, "first_iter": it_first,
            "status": status, "warm_s": t_warm, "warm_iter": o.stats()["iter_count"],
            "warm_status": o.stats()["return_status"]}


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--sizes", type=int, nargs="*", default=[50, 100, 200])
    ap.add_argument("--dynamic", type=int, nargs="*", default=[0, 1, 3],
                    help="M values for the dynamic reduced tether (run at the smallest size only)")
    args = ap.parse_args()
    cases = [(N, "quasi-static", None) for N in args.sizes]
    cases += [(min(args.sizes), "dynamic", M) for M in args.dynamic]
    rows = []
    for N, tm, M in cases:
        solver = {"transcription": {"tether_model": tm, **({"tether_nodes_per_arm": M} if M is not None else {})},
                  "ipopt": {"max_iter": 300 if tm == "dynamic" else 1000}}
        rep = args.repeat if tm == "quasi-static" else 1
        ours_runs = [ours(N, solver) for _ in range(rep)]
        opti_runs = [opti(N, solver) for _ in range(rep)]
        med = lambda runs, k: statistics.median(r[k] for r in runs)  # noqa: E731
        row = {"N": N, "tether_model": tm, "M": M,
               "ours": {k: med(ours_runs, k) if isinstance(ours_runs[0][k], (int, float)) else ours_runs[0][k]
                        for k in ours_runs[0]},
               "opti": {k: med(opti_runs, k) if isinstance(opti_runs[0][k], (int, float)) else opti_runs[0][k]
                        for k in opti_runs[0]}}
        o, b = row["ours"], row["opti"]
        row["ratio_build_first"] = o["build_first_s"] / b["build_first_s"]
        row["ratio_cached_build_first"] = o["cached_build_first_s"] / b["build_first_s"]
        row["ratio_warm"] = o["warm_s"] / b["warm_s"]
        rows.append(row)
        print(f"N={N:4d} {tm:12s} M={M!s:4s} | ours build {o['build_s']:.3f} first {o['first_solve_s']:.3f}"
              f" ({o['first_iter']} it, {o['status']}) warm {o['warm_s']:.3f} ({o['warm_iter']} it)"
              f" cached {o['cached_build_first_s']:.3f} | opti build {b['build_s']:.3f} first {b['first_solve_s']:.3f}"
              f" ({b['first_iter']} it, {b['status']}) warm {b['warm_s']:.3f} ({b['warm_iter']} it) |"
              f" ratios build+first {row['ratio_build_first']:.2f} cached {row['ratio_cached_build_first']:.2f}"
              f" warm {row['ratio_warm']:.2f}", flush=True)
    out = Path("benchmarks/results/plan_approach.json")
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps({"rows": rows, "repeat": args.repeat}, indent=2, default=str))
    print(f"wrote {out}")


if __name__ == "__main__":
    main()
