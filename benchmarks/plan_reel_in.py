"""Reel-in planner benchmark: build + first solve and warm re-solve against a plain casadi.Opti.

Problem: problems/paper_capture.toml (4 robots of 3 kg, the 1.15 m / 200 kg cube, reels 0.5 m/s,
5 m/s², T_max = 100 N, 1 N thrusters) from a wrapped start made by hand: each arm over a corner of
the cube's front (−y) face, its robot 1.15 m beyond the corner, moving at 0.26 m/s along +y with a
little inward drift; the target drifting at 5 cm/s. N intervals, objective "time" (free final time)
or "energy" (fixed, 1.5 × the minimum-time estimate); docking points chosen by the optimiser.

  tetheropt  build+first = wall time of the first reel_in() call (transcription build, start, guess,
             cold IPOPT solve; the transcription cache emptied); build = the NLP build alone;
             warm = re-solve from the nominal Plan (primal point, lam_g, lam_x) of the start
             perturbed (robot positions +1 cm along x, velocities +2 cm/s along y), with the
             reel-in's warm-start IPOPT options (plan.reel_in.REEL_IN_WARM; MUMPS ordering
             plan.reel_in.REEL_IN_IPOPT), timed on the second
             such call (the first builds the warm nlpsol: warm_first_call_s); warm_wall_s = the
             whole reel_in() call.
  opti       the SAME NLP written plainly with casadi.Opti: unscaled variables X (nx, N+1), the Radau
             stages C, U (nu, N), the docking points, t_f; per interval one subject_to per group of
             rows of the same interval Function (collocation equations of the same model f, path
             rows), the same terminal rows, the same bounds (as constraints, Opti's way), the same
             initial guess (ours, unscaled), the same IPOPT options; the start and the parameters
             through opti.parameter; warm = set_initial of the nominal solution and its lam_g with
             the same warm-start options, timed on the second call, like ours.
Timings are wall seconds, medians over --repeat runs, ours and Opti interleaved (same load).
Writes benchmarks/results/plan_reel_in.json.

  .venv/bin/python benchmarks/plan_reel_in.py [--repeat 3] [--sizes 40 80] [--objectives time energy]
"""

from __future__ import annotations

import argparse
import os
import time

import casadi as ca
import numpy as np
from timing import ROOT, interleaved, problem_file, record_calls, subject, write_results

from tetheropt import load_problem
from tetheropt.plan import CACHE, ReelInStart, reel_in
from tetheropt.plan.reel_in import REEL_IN_WARM, ReelInNLP
from tetheropt.plan.solver import DEFAULT_WARM

H = 0.575  # half the 1.15 m cube


def problem():
    return load_problem(problem_file("paper_capture"), {"capture.mode": "active"})


def wrapped_start(dx: float = 0.0, dv: float = 0.0) -> ReelInStart:
    pos, vel, anc = [], [], []
    for sx, sz in ((1, 1), (-1, 1), (-1, -1), (1, -1)):
        a = np.array([sx * H, -H, sz * H])
        d = np.array([sx * 0.45, 1.0, sz * 0.45])
        d /= np.linalg.norm(d)
        pos.append(a + 1.15 * d + [dx, 0, 0])
        vel.append(np.array([-sx * 0.05, 0.25 + dv, -sz * 0.05]))
        anc.append(a)
    return ReelInStart(robot_pos=pos, robot_vel=vel, arm_length=[1.15] * 4, anchor=anc, target_vel=[0, 0.05, 0])


def ours(N, objective):
    CACHE.clear()
    p = problem()
    # the numbers ReelInNLP.solve is called with (to give Opti the same NLP)
    with record_calls(ReelInNLP, "solve") as cap:
        t0 = time.perf_counter()
        plan = reel_in(p, wrapped_start(), objective=objective, intervals=N, raise_on_fail=False)
        build_first = time.perf_counter() - t0
        pert = wrapped_start(0.01, 0.02)
        warm1 = reel_in(p, pert, objective=objective, intervals=N, warm_start=plan, raise_on_fail=False)
        t0 = time.perf_counter()
        warm2 = reel_in(p, pert, objective=objective, intervals=N, warm_start=plan, raise_on_fail=False)
        warm_wall = time.perf_counter() - t0
    calls = cap["solve"]
    nlp = calls[0][0]
    row = {"build_s": plan.build_s, "first_solve_s": plan.solve_s, "build_first_s": build_first,
           "first_iter": plan.iterations, "status": plan.status, "variables": nlp.nw, "constraints": nlp.ng,
           "objective": plan.objective, "duration_s": plan.duration_s,
           "warm_s": warm2.solve_s, "warm_first_call_s": warm1.solve_s, "warm_wall_s": warm_wall,
           "warm_iter": warm2.iterations, "warm_status": warm2.status, "warm_objective": warm2.objective,
           "warm_fallback": bool(warm2.meta.get("warm_fallback", False))}
    return row, (nlp, calls[0][1], calls[-1][1], plan)


def opti(N, objective, ref):
    """The same NLP in casadi.Opti, plainly; ``ref`` = (nlp, nominal solve args, perturbed args, plan)."""
    nlp, nom, per, plan = ref
    nx, nu, nc, ngl, s = nlp.nx, nlp.nu, nlp.nc, nlp.ng_glob, nlp.stages
    R = nlp.model.R
    P = nom["P"]
    xs, gs = P[7 * R:7 * R + nx], P[7 * R + nx:]
    off = nlp.offsets
    ipopt = dict(plan.settings["ipopt"])  # (the options ours solved with)
    t0 = time.perf_counter()
    o = ca.Opti()
    X = o.variable(nx, N + 1)
    C = o.variable(nc, N) if nc else None
    U = o.variable(nu, N)
    G = o.variable(ngl)
    free_T = nom["lbx"][off["T"]] != nom["ubx"][off["T"]]
    T = o.variable() if free_T else float(nom["lbx"][off["T"]])
    Pp = o.parameter(nlp.n_par)
    x_init = o.parameter(nx)
    xsd, gsd = ca.DM(xs), ca.DM(gs)
    o.subject_to(X[:, 0] == x_init)
    J = 0
    nrow = nlp.nrow
    lbg, ubg = nom["lbg"], nom["ubg"]
    for k in range(N):
        cs = [C[j * nx:(j + 1) * nx, k] / xsd for j in range(s - 1)] if nc else []
        z = ca.vertcat(X[:, k] / xsd, *cs, U[:, k], X[:, k + 1] / xsd, G / gsd, T)
        gk, lk = nlp.interval(z, Pp)
        subject(o, gk, lbg[k * nrow:(k + 1) * nrow], ubg[k * nrow:(k + 1) * nrow])
        J = J + lk
    if free_T:
        J = J + T
    subject(o, nlp.terminal(ca.vertcat(X[:, N] / xsd, G / gsd), Pp), lbg[N * nrow:], ubg[N * nrow:])
    lbU = nom["lbx"][off["U"]:off["U"] + nu]
    ubU = nom["ubx"][off["U"]:off["U"] + nu]
    for k in range(N):
        o.subject_to(o.bounded(lbU, U[:, k], ubU))
    if free_T:
        o.subject_to(o.bounded(nom["lbx"][off["T"]], T, nom["ubx"][off["T"]]))
    o.minimize(J)

    def set_numbers(args):
        o.set_value(Pp, args["P"])
        o.set_value(x_init, args["lbx"][0:nx] * xs)

    w0 = nom["w0"]
    o.set_initial(X, (w0[0:(N + 1) * nx].reshape(N + 1, nx) * xs).T)
    if nc:
        Cw = w0[off["C"]:off["C"] + N * nc].reshape(N, s - 1, nx) * xs
        o.set_initial(C, Cw.reshape(N, nc).T)
    o.set_initial(U, w0[off["U"]:off["U"] + N * nu].reshape(N, nu).T)
    o.set_initial(G, w0[off["G"]:off["G"] + ngl] * gs)
    if free_T:
        o.set_initial(T, w0[off["T"]])
    set_numbers(nom)
    o.solver("ipopt", {"print_time": False, "error_on_fail": False}, dict(ipopt))
    build = time.perf_counter() - t0
    t0 = time.perf_counter()
    sol = _solve(o)
    first = time.perf_counter() - t0
    s1 = o.stats()
    row = {"build_s": build, "first_solve_s": first, "build_first_s": build + first, "first_iter": s1["iter_count"],
           "status": s1["return_status"], "objective": float(sol.value(J)) if sol is not None else float("nan")}
    if sol is None or not s1.get("success", False):
        row.update(objective=float("nan"), warm_s=float("nan"), warm_iter=-1, warm_status="not run (cold solve failed)")
        return row
    xopt, lam = sol.value_variables(), sol.value(o.lam_g)
    opts = dict(ipopt)
    opts.update({**DEFAULT_WARM, **REEL_IN_WARM})
    opts["warm_start_init_point"] = "yes"
    o.solver("ipopt", {"print_time": False, "error_on_fail": False}, opts)
    set_numbers(per)
    times = []
    for _ in range(2):  # the first call builds the warm solver; time the second, as ours
        o.set_initial(xopt)
        o.set_initial(o.lam_g, lam)
        t0 = time.perf_counter()
        sw = _solve(o)
        times.append(time.perf_counter() - t0)
    s2 = o.stats()
    row.update(warm_s=times[1], warm_first_call_s=times[0], warm_iter=s2["iter_count"],
               warm_status=s2["return_status"], warm_objective=float(sw.value(J)) if sw is not None else float("nan"))
    return row


def _solve(o):
    """Opti's solve; its failures (IPOPT's status is in o.stats()) as None."""
    try:
        return o.solve_limited()
    except RuntimeError:
        return None


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--sizes", type=int, nargs="*", default=[40, 80])
    ap.add_argument("--objectives", nargs="*", default=["time", "energy"])
    ap.add_argument("--out", default=str(ROOT / "benchmarks" / "results" / "plan_reel_in.json"))
    args = ap.parse_args()
    load0 = os.getloadavg()
    rows = []
    out = args.out
    for objective in args.objectives:
        for N in args.sizes:
            o, b, wall = interleaved(args.repeat, lambda: ours(N, objective), lambda ref: opti(N, objective, ref))
            row = {"N": N, "objective": objective, "repeat": args.repeat, "ours": o, "opti": b,
                   "case_wall_s": wall, "load_after": os.getloadavg()}
            row["ratio_build_first"] = o["build_first_s"] / b["build_first_s"]
            row["ratio_warm"] = o["warm_s"] / b["warm_s"]
            rows.append(row)
            print(f"N={N:4d} {objective:>6s} | ours build {o['build_s']:.3f} first {o['first_solve_s']:.3f} build+first"
                  f" {o['build_first_s']:.3f} ({o['first_iter']} it, {o['status']}) warm {o['warm_s']:.3f}"
                  f" ({o['warm_iter']} it, {o['warm_status']})"
                  f" | opti build {b['build_s']:.3f} first {b['first_solve_s']:.3f} ({b['first_iter']} it,"
                  f" {b['status']}) warm {b['warm_s']:.3f} ({b['warm_iter']} it, {b['warm_status']})"
                  f" | ratios build+first {row['ratio_build_first']:.2f} warm {row['ratio_warm']:.2f}"
                  f" | objective ours {o['objective']:.6g} opti {b['objective']:.6g}"
                  f" | {row['case_wall_s']:.0f} s, load {row['load_after'][0]:.2f}", flush=True)
            out = write_results(args.out, rows, args.repeat, load0)
    print(f"wrote {out}")


if __name__ == "__main__":
    main()
