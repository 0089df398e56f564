"""What one study case runs: a pipeline from a resolved problem to a flat dict of metrics.

- ``"simulate"``: :func:`tetheropt.simulate` of the problem as given, then :func:`tetheropt.assess`.
- ``"plan+simulate"``: :func:`tetheropt.plan.approach` plans the approach of ``[approach]``, then
  :func:`tetheropt.plan.verify` flies the plan open loop in the simulator (approach + capture
  window): the miss at the capture plane and the capture metrics.
- ``"plan+track"``: as ``plan+simulate``, flown by the MPC tracker: :func:`tetheropt.mpc.fly`
  (``Tracker(problem, plan)`` in the loop, with the problem's ``[disturbances]`` applied), or,
  without ``fly``, ``verify`` with ``tetheropt.mpc.Tracker(problem, plan)`` as the controller.
  A study naming it fails to load where ``tetheropt.mpc`` is not available.

Metrics are those of the functions above; the simulator's own status is renamed ``sim_status``
(a row's ``status`` is the case's: ``ok`` or ``failed``).
"""

from __future__ import annotations

import time

SIMULATE_METRICS = (
    "sim_status", "captured", "capture_time_s", "held_share", "held_by", "closure", "max_closure", "centre_enclosed",
    "enclosure", "max_enclosure", "robots_docked", "robots_gripping", "grip_events", "grip_releases",
    "tether_breaks", "first_break_s", "robots_detached", "tangle_wraps", "tangle_wraps_max", "tangle_links",
    "tangle_links_max",
    "relative_speed_m_s", "relative_kinetic_energy_j", "robot_relative_speed_m_s", "robot_reach_m",
    "max_tension_n", "breaking_load_n", "tension_margin", "max_penetration_m", "peak_contact_force_n",
    "peak_robot_contact_force_n", "peak_tether_contact_force_n",
    "target_final_speed_m_s", "target_final_spin_deg_s", "energy_balance_error",
    "energy_balance_error_switching_credited", "energy_switching_j", "energy_dissipated_j", "duration_s",
    "wall_time_s", "realtime_factor",
)
VERIFY_METRICS = (
    "crossed_capture_plane", "plan_arrival_time_s", "sim_crossing_time_s", "arrival_time_error_s",
    "miss_position_m", "miss_velocity_m_s", "miss_shape_m", "plan_speed_m_s", "sim_speed_m_s",
    "plan_arm_chord_m", "sim_arm_chord_m", "sim_wall_s", "robots", "plan_delta_v_m_s", "plan_delta_v_max_m_s",
    "plan_solve_s",
)
# columns whose values are timings (differ between runs of the same case)
TIMING_COLUMNS = ("wall_s", "wall_time_s", "realtime_factor", "sim_wall_s", "plan_solve_s")
TIMING_PREFIXES = ("mpc_step_", "mpc_solve_", "mpc_build_s")


def is_timing(column: str) -> bool:
    """A column of wall-clock times (differs between runs of the same case)."""
    return column in TIMING_COLUMNS or column.startswith(TIMING_PREFIXES)


def known_metrics(pipeline: str) -> set[str] | None:
    """Metric names a pipeline reports (``None``: not known in advance)."""
    if pipeline == "simulate":
        return set(SIMULATE_METRICS)
    if pipeline == "plan+simulate":
        return set(SIMULATE_METRICS) | set(VERIFY_METRICS)
    if pipeline == "plan+track":
        from .. import mpc

        extra = getattr(mpc, "METRICS", None)
        return None if extra is None else set(SIMULATE_METRICS) | set(VERIFY_METRICS) | set(extra)
    raise ValueError(pipeline)


def _rename_status(m: dict) -> dict:
    m = dict(m)
    if "status" in m:
        m.setdefault("sim_status", m.pop("status"))
    return m


def run_pipeline(pipeline: str, problem_data: dict, solver: dict | None = None):
    """Run ``pipeline`` on the resolved problem mapping -> ``(metrics, trajectory)``."""
    from .. import assess, load_problem, simulate

    problem = load_problem(problem_data)
    if pipeline == "simulate":
        traj = simulate(problem, progress=False)
        return _rename_status(assess(traj)), traj
    from ..plan import approach, verify

    if pipeline not in ("plan+simulate", "plan+track"):
        raise ValueError(f"unknown pipeline {pipeline!r}")
    t0 = time.perf_counter()
    plan = approach(problem, solver)
    solve_s = time.perf_counter() - t0
    if pipeline == "plan+simulate":
        out, traj = verify(plan, problem, None, return_trajectory=True)
    else:
        from .. import mpc

        if hasattr(mpc, "fly"):  # the tracker's own flight: applies the problem's [disturbances]
            flight = mpc.fly(plan, problem, "mpc")
            out, traj = dict(flight.metrics), flight.trajectory
        else:
            out, traj = verify(plan, problem, mpc.Tracker(problem, plan), return_trajectory=True)
    out = _rename_status(out)
    out["plan_solve_s"] = solve_s
    try:
        dv = [float(x) for x in plan.delta_v_m_s()]
        out["plan_delta_v_max_m_s"] = max(dv)
        out.setdefault("plan_delta_v_m_s", dv)
    except Exception:  # noqa: BLE001 - a plan without the per-robot Δv still gives its other metrics
        pass
    if isinstance(out.get("delta_v_m_s"), list) and out["delta_v_m_s"]:
        out["delta_v_max_m_s"] = float(max(out["delta_v_m_s"]))
    return out, traj


def warm_kernels(problem_data: dict | None = None) -> float:
    """Compile/load the simulator's numba kernels in this process (a few steps of a tiny problem),
    the free flight's (the formation 1 km from the target for two output intervals) and the
    capture metrics'.

    Returns the seconds it took. Called once per worker by the study runner's initializer.
    """
    from .. import assess, load_problem, simulate
    from ..problem import apply_overrides

    t0 = time.perf_counter()
    data = problem_data or {}
    dt = float(data.get("sim", {}).get("dt_s", 5e-6))
    small = apply_overrides(data, {"sim.duration_s": 20 * dt})
    small.pop("approach", None)
    try:
        simulate(load_problem(small), progress=False)
        rate = float(data.get("sim", {}).get("output_rate_hz", 200.0))
        far = apply_overrides(small, {"sim.duration_s": 2.0 / rate, "sim.free_flight": "fast",
                                      "initial.position_m": [0.0, -1000.0, 0.0]})
        assess(simulate(load_problem(far), progress=False))
    except Exception:  # noqa: BLE001 - warming is an optimisation; the case itself reports real errors
        pass
    return time.perf_counter() - t0
