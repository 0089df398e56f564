"""Refuse a plan solved for another problem: :func:`check_plan` compares what a
:class:`~tetheropt.plan.Plan` stores (its meta, settings, masses, initial target state and the
problem it was solved for) with the problem it is to be flown in, and names every mismatch."""

from __future__ import annotations

import numpy as np

from ..errors import TetheroptError
from ..orbit import relative_rate
from ..problem import load_problem


class PlanMismatch(TetheroptError, ValueError):
    """The plan was solved for a different problem; the message names every mismatch."""


# sections that may differ between the planned and the flown case: the simulator's settings and
# the disturbances and the navigation (stations, source) are properties of the flight, not of the plan
_FLIGHT_ONLY = ("name", "description", "sim", "disturbances", "initial", "stations", "navigation")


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
    try:
        return load_problem(stored).to_dict()
    except TetheroptError:
        return stored


def check_plan(plan, problem) -> None:
    """Refuse a plan solved for a different problem: compare what the Plan stores (meta, settings,
    masses, initial target state, parameters) with the problem. Raises :class:`PlanMismatch`."""
    from ..plan import approach_direction

    if plan.kind == "reel-in":
        return _check_reel_in(plan, problem)
    if plan.kind != "approach":
        raise PlanMismatch(f"plan kind: {plan.kind!r}, the tracker tracks 'approach' and 'reel-in' plans")
    if problem.approach is None:
        raise PlanMismatch("the problem has no [approach] section: nothing to track")
    meta, a = plan.meta, problem.approach
    bad: list[str] = []

    def cmp(key, plan_value, problem_value, rtol=1e-9, atol=1e-12):
        pv, qv = np.asarray(plan_value, float), np.asarray(problem_value, float)
        if pv.shape != qv.shape or not np.allclose(pv, qv, rtol=rtol, atol=atol):
            bad.append(f"{key}: plan {np.round(pv, 12).tolist()} vs problem {np.round(qv, 12).tolist()}")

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


def _check_reel_in(plan, problem) -> None:
    """A reel-in plan against the problem: robots, the reel-in's bounds and masses it was solved
    with, and every key of the problem it carries."""
    bad: list[str] = []
    if plan.robots != problem.robots.count:
        raise PlanMismatch(f"plan does not match the problem: robots.count: plan {plan.robots} vs problem"
                           f" {problem.robots.count}")
    if plan.tension is None or plan.arm_length is None:
        raise PlanMismatch("a reel-in plan without its tension and arm_length datasets: nothing to track")
    meta = plan.meta
    for key, prob_val in (("max_reel_rate_m_s", problem.reels.max_rate_m_s),
                          ("min_length_m", problem.reels.min_length_m)):
        if key in meta and not np.isclose(float(meta[key]), prob_val, rtol=1e-9, atol=1e-12):
            bad.append(f"reels.{key.replace('max_reel_rate_m_s', 'max_rate_m_s')}: plan {meta[key]!r} vs problem"
                       f" {prob_val!r}")
    if len(plan.node_mass_kg) and not np.allclose(plan.node_mass_kg, problem.robots.mass_kg, rtol=1e-9):
        bad.append(f"robots.mass_kg: plan {np.round(plan.node_mass_kg, 12).tolist()} vs problem"
                   f" {problem.robots.mass_kg!r}")
    if plan.problem:
        bad += _problem_differences(_with_defaults(plan.problem), problem.to_dict())
    if bad:
        name = f" (plan solved for {plan.problem_name!r}, problem is {problem.name!r})" \
            if plan.problem_name != problem.name else ""
        raise PlanMismatch("plan does not match the problem" + name + ": " + "; ".join(bad))
