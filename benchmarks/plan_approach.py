"""Approach planner benchmark: build, first solve and warm re-solve vs a plain casadi.Opti.

Problem: problems/approach_leo.toml (4 robots 'x', 1 km in 600 s to 15 m/s, taut arms) with N
intervals and the planner's tether model: quasi-static arms ("qs"), or the dynamic reduced tether
with M interior nodes per arm (Radau IIA collocation in formation coordinates).

  tetheropt  build+first = wall time of the first approach() call (model, transcription build,
             initial guess, cold IPOPT solve); build = the transcription build alone; first = the
             cold solve alone;
             warm = re-solve of the perturbed problem (capture speed 15 -> 15.75 m/s, target spin
             0 -> (1, 0.5, 0.2) deg/s) from the nominal Plan, primal point and both multiplier
             vectors (lam_x, lam_g), with the solver file's [warm_start] IPOPT options
             (warm_start_init_point = yes, mu_init, warm_start_*_push/frac); timed on the second
             such call (the first builds the warm-start nlpsol: reported as warm_first_call_s);
             cached = build+first of a new problem of the same structure (what a study case pays).
             The warm time includes our first-order predictor (transcription.warm_predictor: one
             sparse KKT solve, MultipleShooting.predict) besides IPOPT; warm_wall_s is the whole
             approach() call (bounds, guess, predictor, IPOPT, plan).
  opti       the SAME NLP written plainly with casadi.Opti: the same model step / collocation,
             path and terminal Functions, one subject_to per group and interval (no map, no
             expand, no scaling), the same bounds, the same per-interval arm tension, the same
             initial guess (ours, unscaled) and IPOPT options; the perturbation enters through
             opti.parameter (same numbers as ours); warm = set_initial of the nominal solution and
             its lam_g (Opti's bounds are constraints, so lam_g carries all multipliers) with the
             same [warm_start] options; timed on the second call, like ours.
Timings are wall seconds, medians over --repeat runs, ours and Opti interleaved (same load).
Writes benchmarks/results/plan_approach.json.

  .venv/bin/python benchmarks/plan_approach.py [--repeat 3] [--sizes 50 100 200] [--models qs 0 1 3]
"""

from __future__ import annotations

import argparse
import os
import time

import casadi as ca
import numpy as np
from timing import ROOT, interleaved, problem_file, record_calls, subject, write_results

from tetheropt import load_problem
from tetheropt.plan import CACHE, approach, load_solver
from tetheropt.plan.approach_nlp import clear_models
from tetheropt.plan.transcription import MultipleShooting

PERTURB = {"approach.capture_speed_m_s": 15.75, "target.angular_velocity_deg_s": [1, 0.5, 0.2]}


def problem(N):
    return load_problem(problem_file("approach_leo"), {"approach.intervals": N})


def solver_for(model: str, max_iter: int, wall: float):
    tr = {"tether_model": "quasi-static"} if model == "qs" else {"tether_model": "dynamic",
                                                                 "tether_nodes_per_arm": int(model)}
    return {"transcription": tr, "ipopt": {"max_iter": max_iter, "max_wall_time": wall}}


def ours(N, solver):
    CACHE.clear()
    clear_models()
    p = problem(N)
    # the numbers MultipleShooting.solve and .predict are called with (to give Opti the same NLP)
    with record_calls(MultipleShooting, "solve", "predict") as cap:
        t0 = time.perf_counter()
        plan = approach(p, solver, raise_on_fail=False)
        build_first = time.perf_counter() - t0
        pp = p.with_overrides(PERTURB)
        if plan.success:
            warm1 = approach(pp, solver, warm_start=plan, raise_on_fail=False)
            t0 = time.perf_counter()
            warm2 = approach(pp, solver, warm_start=plan, raise_on_fail=False)  # the warm nlpsol exists now
            warm_wall = time.perf_counter() - t0
        else:  # a warm start from a failed solve measures nothing; record the perturbed problem's numbers only
            warm1 = warm2 = None
            approach(pp, {**solver, "ipopt": {**solver["ipopt"], "max_iter": 0}}, raise_on_fail=False)
    # the dynamic tether's first solve starts from a quasi-static plan (its own solve, included in
    # build+first): the NLP compared is the one the perturbed re-solve uses
    calls = cap["solve"]
    ms = calls[-1][0]
    nominal, perturbed = next(kw for m_, kw in calls if m_ is ms), calls[-1][1]
    # a cold solve from the predictor (transcription.cold_predictor) starts from the predicted
    # point; Opti gets the initial guess that the predictor started from, as a plain version would
    guess = next((kw["w0"] for m_, kw in cap["predict"] if m_ is ms and not np.any(kw["lam_g0"])), None)
    if guess is not None:
        nominal = {**nominal, "w0": guess}
    row = {"build_s": plan.build_s, "first_solve_s": plan.solve_s, "build_first_s": build_first,
           "first_iter": plan.iterations, "status": plan.status, "variables": ms.nw, "constraints": ms.ng,
           "objective": plan.objective, "init_plan_s": plan.meta.get("init_plan_s", 0.0),
           "init_plan_iter": plan.meta.get("init_plan_iterations", 0),
           "cold_predictor_s": plan.meta.get("cold_predictor_s", 0.0)}
    if warm2 is None:
        row.update(warm_s=float("nan"), warm_first_call_s=float("nan"), warm_iter=-1,
                   warm_status="not run (cold solve failed)", cached_build_first_s=float("nan"), cached_iter=-1)
        return row, (ms, nominal, perturbed, plan)
    t0 = time.perf_counter()
    again = approach(p.with_overrides({"approach.capture_speed_m_s": 14.5}), solver, raise_on_fail=False)
    cached = time.perf_counter() - t0
    # warm = the IPOPT re-solve plus our first-order predictor (its KKT solve: part of our warm start)
    pred = warm2.meta.get("predictor_s", 0.0)
    row.update(warm_s=warm2.solve_s + pred, warm_predictor_s=pred, warm_ipopt_s=warm2.solve_s,
               warm_wall_s=warm_wall, warm_first_call_s=warm1.solve_s + warm1.meta.get("predictor_s", 0.0),
               warm_iter=warm2.iterations,
               warm_status=warm2.status, cached_build_first_s=cached, cached_iter=again.iterations,
               warm_objective=warm2.objective)
    return row, (ms, nominal, perturbed, plan)


def opti(N, solver, ref):
    """The same NLP in casadi.Opti, plainly; ``ref`` = (ms, nominal solve args, perturbed args, plan)."""
    ms, nom, per, plan = ref
    model, st = ms.model, load_solver(solver)
    nx, nu, np_m, nz = model.nx, model.nu, model.np, ms.stage_params
    nlp = next(v for v in CACHE.values() if getattr(v, "ms", None) is ms)
    P = nom["P"]
    xs = P[np_m:np_m + nx]
    o_e = np_m + 2 * nx
    n_extra = nlp.n_extra
    t0 = time.perf_counter()
    o = ca.Opti()
    X = o.variable(nx, N + 1)
    U = o.variable(nu, N)
    nc = ms.nc
    Cst = o.variable(nc, N) if nc else None
    p_model = o.parameter(np_m)
    p_extra = o.parameter(n_extra)
    p_stage = o.parameter(nz, N)
    x_init = o.parameter(nx)
    T = float(nom["lbx"][ms.offsets["T"]])
    dt = T / N
    lbg, ubg = nom["lbg"], nom["ubg"]
    base, npath = ms.path_block
    o.subject_to(X[:, 0] == x_init)
    J = 0
    for k in range(N):
        pk = ca.vertcat(p_model[0:np_m - nz], p_stage[:, k])
        if ms.defect_kind == "radau":
            o.subject_to(model.collocation(X[:, k], Cst[:, k], X[:, k + 1], U[:, k], pk, dt) == 0)
        else:
            o.subject_to(X[:, k + 1] == model.step(X[:, k], U[:, k], pk, dt))
        g = nlp.path(X[:, k + 1], U[:, k], ca.MX(0, 1), p_extra)
        subject(o, g, lbg[base + k * npath:base + (k + 1) * npath], ubg[base + k * npath:base + (k + 1) * npath])
        J = J + ca.sumsqr(U[:, k]) * dt
    rt = base + N * npath
    subject(o, nlp.terminal(X[:, N], p_extra), lbg[rt:], ubg[rt:])
    Fmax = float(nom["ubx"][ms.offsets["U"]])
    o.subject_to(o.bounded(-Fmax, ca.vec(U), Fmax))
    if getattr(nlp, "taut_all", False) and not getattr(nlp, "n_dyn_shape", 0):
        # the rigid 'x' of the taut phase: ours fixes the robots' offsets from the centroid (formation
        # coordinates, lbx = ubx); written plainly, each robot 0..R-2 at its corner from the centroid
        R = model.robots
        corners = nom["lbx"][nx:nx + 3 * (R - 1)] * xs[0:3 * (R - 1)]
        for k in range(1, N):
            pos = ca.reshape(X[0:3 * R, k], 3, R)
            c = ca.sum2(pos) / R
            o.subject_to(ca.vec(pos[:, 0:R - 1] - ca.repmat(c, 1, R - 1)) == corners)
    o.minimize(J)

    def set_numbers(args):
        Pv = args["P"]
        o.set_value(p_model, Pv[0:np_m])
        o.set_value(p_extra, Pv[o_e:o_e + n_extra])
        o.set_value(p_stage, Pv[o_e + n_extra:].reshape(N, nz).T if nz else np.zeros((0, N)))
        x0 = ms.decode(args["lbx"][0:nx], xs)
        o.set_value(x_init, x0)

    # the same initial guess as ours (unscaled)
    w0 = nom["w0"]
    o.set_initial(X, ms.decode(w0[0:(N + 1) * nx].reshape(N + 1, nx), xs).T)
    o.set_initial(U, w0[ms.offsets["U"]:ms.offsets["U"] + N * nu].reshape(N, nu).T)
    if nc:
        Cw = w0[ms.offsets["C"]:ms.offsets["C"] + N * nc].reshape(N, nc // nx, nx)
        o.set_initial(Cst, ms.decode(Cw, xs).reshape(N, nc).T)
    set_numbers(nom)
    o.solver("ipopt", {"print_time": False, "error_on_fail": False}, dict(st.ipopt))
    build = time.perf_counter() - t0
    t0 = time.perf_counter()
    sol = o.solve_limited()
    first = time.perf_counter() - t0
    s1 = o.stats()
    row = {"build_s": build, "first_solve_s": first, "build_first_s": build + first, "first_iter": s1["iter_count"],
           "status": s1["return_status"], "objective": float(sol.value(J))}
    if not s1.get("success", False) or not plan.success:
        row.update(warm_s=float("nan"), warm_iter=-1, warm_status="not run (cold solve failed)")
        return row
    xopt, lam = sol.value_variables(), sol.value(o.lam_g)
    opts = dict(st.ipopt)
    opts.update(st.warm_start)
    opts["warm_start_init_point"] = "yes"
    o.solver("ipopt", {"print_time": False, "error_on_fail": False}, opts)
    set_numbers(per)
    times = []
    for _ in range(2):  # the first call builds the warm solver; time the second, as ours
        o.set_initial(xopt)
        o.set_initial(o.lam_g, lam)
        t0 = time.perf_counter()
        sw = o.solve_limited()
        times.append(time.perf_counter() - t0)
    s2 = o.stats()
    row.update(warm_s=times[1], warm_first_call_s=times[0], warm_iter=s2["iter_count"], warm_status=s2["return_status"],
               warm_objective=float(sw.value(J)))
    return row


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--sizes", type=int, nargs="*", default=[50, 100, 200])
    ap.add_argument("--models", nargs="*", default=["qs", "0", "1", "3"],
                    help="'qs' (quasi-static arms) and/or M values of the dynamic reduced tether")
    ap.add_argument("--dynamic-sizes", type=int, nargs="*", default=None,
                    help="sizes for the dynamic tether (default: --sizes)")
    ap.add_argument("--dynamic-repeat", type=int, default=1, help="repeats of the dynamic-tether rows")
    ap.add_argument("--max-iter", type=int, default=1000)
    ap.add_argument("--dynamic-max-iter", type=int, default=150)
    ap.add_argument("--wall", type=float, default=300.0, help="IPOPT max_wall_time per solve (s)")
    ap.add_argument("--out", default=str(ROOT / "benchmarks" / "results" / "plan_approach.json"))
    args = ap.parse_args()
    cases = []
    for m in args.models:
        for N in (args.sizes if m == "qs" or args.dynamic_sizes is None else args.dynamic_sizes):
            cases.append((N, m))
    load0 = os.getloadavg()
    rows = []
    out = args.out
    for N, m in cases:
        solver = solver_for(m, args.max_iter if m == "qs" else args.dynamic_max_iter, args.wall)
        rep = args.repeat if m == "qs" else args.dynamic_repeat
        o, b, wall = interleaved(rep, lambda: ours(N, solver), lambda ref: opti(N, solver, ref))
        row = {"N": N, "tether_model": "quasi-static" if m == "qs" else "dynamic", "M": None if m == "qs" else int(m),
               "repeat": rep, "ours": o, "opti": b, "case_wall_s": wall, "load_after": os.getloadavg()}
        row["ratio_build_first"] = o["build_first_s"] / b["build_first_s"]
        row["ratio_cached_build_first"] = o["cached_build_first_s"] / b["build_first_s"]
        row["ratio_warm"] = o["warm_s"] / b["warm_s"]
        rows.append(row)
        print(f"N={N:4d} {m:>3s} | ours build {o['build_s']:.3f} first {o['first_solve_s']:.3f} build+first"
              f" {o['build_first_s']:.3f} ({o['first_iter']} it, {o['status']}) warm {o['warm_s']:.3f}"
              f" ({o['warm_iter']} it, {o['warm_status']}) cached {o['cached_build_first_s']:.3f}"
              f" | opti build {b['build_s']:.3f} first {b['first_solve_s']:.3f} ({b['first_iter']} it, {b['status']})"
              f" warm {b['warm_s']:.3f} ({b['warm_iter']} it, {b['warm_status']}) | ratios build+first"
              f" {row['ratio_build_first']:.2f} cached {row['ratio_cached_build_first']:.2f} warm {row['ratio_warm']:.2f}"
              f" | {row['case_wall_s']:.0f} s, load {row['load_after'][0]:.2f}", flush=True)
        out = write_results(args.out, rows, args.repeat, load0)
    print(f"wrote {out}")


if __name__ == "__main__":
    main()
