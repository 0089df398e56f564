"""The approach problem: from a deployment point to the capture plane.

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
  robots' plane (in the simulator: 1.2 m at 400 m / 60 s); held taut it trails by ``m_arm a L / 2T``.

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
  compliance form (the model's compliance rows: taut phase ``δ + (d/k) δ̇ − T/k = 0``, the
  simulator's Kelvin-Voigt law with the real EA; slack intervals the smoothed law), and the tether
  nodes (mg against 3 kg robots: a singular perturbation) sit on the slow manifold — force balance
  of their elements against their inertia in the formation's acceleration, moving with the robots
  (the model's slaved stage);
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
stages on the Hermite interpolant. The force form keeps rigid corners at
``CORNER_TENSION_FACTOR · arm_tension_n`` (:mod:`~tetheropt.plan.initial_guess`).

Topology ``'none'``: no hub node; the robots arrive at ``c − standoff·d + ρ_i`` (same window).

The pieces: :mod:`~tetheropt.plan.approach_nlp` (the model, the rows above as an NLP, one problem's
numbers), :mod:`~tetheropt.plan.initial_guess` (the cold and warm starting points),
:mod:`~tetheropt.plan.target` (the target's predicted motion, the approach direction); this module
solves, with its fallbacks, and makes the :class:`~tetheropt.plan.result.Plan`.
"""

from __future__ import annotations

import dataclasses
import time

import numpy as np

from ..errors import PlanFailed, ProblemError
from .approach_nlp import (ApproachNLP, ApproachNumbers, approach_numbers, duration_bounds, get_nlp, model_for,
                           state_names, taut_intervals)
from .initial_guess import StartingPoint, starting_point
from .result import Plan
from .solver import SolverSettings, load_solver
from .target import approach_direction, target_attitude
from .transcription import SolveResult, raise_failed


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
    model = model_for(problem, st, duration_bounds(problem)[1] / N)
    integrator = st.integrator if st.integrator != "auto" else ("radau" if model.tethered else "rk4")
    n_taut = taut_intervals(problem, N, model)
    t_build = time.perf_counter()
    nlp = get_nlp(model, N, a.objective, st, integrator, taut_all=n_taut == N,
                  known_target=not isinstance(a.duration_s, tuple))
    build_s = time.perf_counter() - t_build
    d = approach_direction(problem)
    num = approach_numbers(problem, model, nlp, n_taut, d)

    def quasi_static_plan() -> Plan:  # the dynamic tether's cold start: the quasi-static plan of the same intervals
        return approach(problem, settings=dataclasses.replace(st, tether_model="quasi-static", integrator="auto"),
                        raise_on_fail=False)

    start = starting_point(problem, st, model, nlp, num, d, warm_start, quasi_static_plan)
    res = solve_with_fallbacks(nlp, num, start, warm_start)
    plan = _make_plan(problem, model, nlp, res, num.xs, num.P, build_s, d, integrator, st, n_taut)
    plan.meta.update(start.info)
    if a.capture_in_pass:
        plan.meta["capture_pass"] = capture_pass(problem, plan.duration_s)
    if not res.success and raise_on_fail:
        raise_failed(nlp.ms, res, num.lbg, num.ubg, plan, _failure_hint(problem, model, d, num))
    return plan


CAPTURE_PASS_SEARCH_S = 2 * 86400.0  # how far ahead capture_pass looks for a pass


def capture_pass(problem, duration_s: float) -> dict:
    """The earliest start of an approach of ``duration_s`` whose capture (arrival, then the capture
    window ``sim.duration_s``) falls inside a pass of a station that tracks the target, at least
    ``approach.pass_margin_s`` inside it: ``{"wait_s", "start_utc", "station", "rise_utc", "set_utc",
    "max_elevation_deg", "orbit_overrides"}`` (``orbit_overrides``: the problem keys that start the
    flight then, :meth:`tetheropt.nav.orbits.ReferenceOrbit.later`)."""
    from ..nav.orbits import ReferenceOrbit
    from ..nav.stations import passes

    a = problem.approach
    tracking = {s.name for s in problem.stations if "target" in s.tracks}
    if not tracking:
        raise ProblemError("approach.capture_in_pass", "needs a station that tracks the target"
                                                       " ([[stations]] with \"target\" in tracks)")
    window = problem.sim.duration_s
    orbit = ReferenceOrbit.from_problem(problem)
    for p in passes(problem, CAPTURE_PASS_SEARCH_S + duration_s + window, orbit=orbit):
        if p.station not in tracking:
            continue
        wait = max(0.0, p.rise_s + a.pass_margin_s - duration_s)
        if wait + duration_s + window <= p.set_s - a.pass_margin_s:
            over = orbit.later(wait)
            return {"wait_s": wait, "start_utc": over["orbit.start_utc"], "station": p.station,
                    "rise_utc": p.rise_utc, "set_utc": p.set_utc, "max_elevation_deg": p.max_elevation_deg,
                    "orbit_overrides": over}
    raise ProblemError("approach.capture_in_pass", f"no pass of {', '.join(sorted(tracking))} within"
                                                   f" {CAPTURE_PASS_SEARCH_S / 86400:g} days holds the capture window"
                                                   f" ({window:g} s) with {a.pass_margin_s:g} s margins")


def solve_with_fallbacks(nlp: ApproachNLP, num: ApproachNumbers, start: StartingPoint,
                         warm_start: Plan | None = None) -> SolveResult:
    """IPOPT from ``start``; when it fails from a predictor's point, once more without the
    predictor: the cold guess the cold predictor started from, or the plain warm start (the
    previous plan's point and multipliers). The fallback's solve time includes the failed one's;
    ``start.info["predictor_fallback"]`` records it."""
    ms = nlp.ms
    bounds = dict(P=num.P, lbx=num.lbx, ubx=num.ubx, lbg=num.lbg, ubg=num.ubg)
    info = start.info
    res = ms.solve(w0=start.w0, lam_g0=start.lam_g0, lam_x0=start.lam_x0, **bounds)
    if "cold_predictor_s" in info and not res.success:  # IPOPT failed from it: the plain cold solve
        t_pred = res.solve_s
        res = ms.solve(w0=start.w_guess, lam_g0=None, lam_x0=None, **bounds)
        res.solve_s += t_pred
        info["predictor_fallback"] = True
    if warm_start is not None and "predictor_s" in info and not res.success:  # the predictor misled IPOPT: plain warm start
        t_pred = res.solve_s
        w0 = warm_start.w.copy()
        w0[0:ms.nx] = ms.encode(num.x0, num.xs)
        res = ms.solve(w0=w0, lam_g0=warm_start.lam_g, lam_x0=warm_start.lam_x, **bounds)
        res.solve_s += t_pred
        info["predictor_fallback"] = True
    return res


def _failure_hint(problem, model, d, num: ApproachNumbers) -> str:
    """Why a failed plan may be infeasible: the arrival's Δv beyond what the thrust bound gives."""
    a = problem.approach
    T = num.t_hi
    vel0 = np.asarray(problem.target.velocity_m_s, float) + np.asarray(a.start_velocity_m_s, float)
    dv_need = float(np.linalg.norm(a.capture_speed_m_s * d + problem.target.velocity_m_s - vel0))
    dv_cap = num.f_max / model.node_mass_kg[0] * T
    if dv_need <= dv_cap:
        return ""
    bound = f"robots.max_thrust_n = {problem.robots.max_thrust_n:g} N" + (
        f" × approach.thrust_fraction = {a.thrust_fraction:g}" if a.thrust_fraction < 1 else "")
    return (f"the arrival needs Δv ≥ {dv_need:.3g} m/s per robot but {bound}"
            f" gives at most {dv_cap:.3g} m/s in {T:g} s")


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
                state_names=state_names(model), node_mass_kg=model.node_mass_kg.copy(), w=res.w,
                lam_g=res.lam_g, lam_x=res.lam_x, P=P, problem=problem.to_dict())



__all__ = ["ApproachNLP", "PlanFailed", "approach", "approach_direction", "get_nlp", "model_for",
           "solve_with_fallbacks", "target_attitude", "taut_intervals"]
