"""What one study case runs: a pipeline from a resolved problem to a flat dict of metrics.

- ``"simulate"``: :func:`tetheropt.simulate` of the problem as given, then :func:`tetheropt.assess`.
- ``"plan+simulate"``: :func:`tetheropt.plan.approach` plans the approach of ``[approach]``, then
  :func:`tetheropt.plan.verify` flies the plan open loop in the simulator (approach + capture
  window): the miss at the capture plane and the capture metrics.
- ``"plan+track"``: as ``plan+simulate``, with the MPC tracker ``tetheropt.mpc.Tracker(problem, plan)``
  as the controller (available once the tracker lands; a study naming it fails to load before).

Metrics are those of the functions above; the simulator's own status is renamed ``sim_status``
(a row's ``status`` is the case's: ``ok`` or ``failed``).
"""

from __future__ import annotations

import time

SIMULATE_METRICS = (
    "sim_status", "captured", "capture_time_s", "enclosure", "max_enclosure", "robots_gripping", "grip_events",
    "grip_releases", "relative_speed_m_s", "max_tension_n", "breaking_load_n", "tension_margin",
    "max_penetration_m", "peak_contact_force_n", "target_final_speed_m_s", "target_final_spin_deg_s",
    "energy_balance_error", "energy_dissipated_j", "duration_s", "wall_time_s", "realtime_factor",
)
VERIFY_METRICS = (
    "crossed_capture_plane", "plan_arrival_time_s", "sim_crossing_time_s", "arrival_time_error_s",
    "miss_position_m", "miss_velocity_m_s", "miss_shape_m", "plan_speed_m_s", "sim_speed_m_s",
    "plan_arm_chord_m", "sim_arm_chord_m", "sim_wall_s", "robots", "plan_delta_v_m_s", "plan_solve_s",
)
# columns whose values are timings (differ between runs of the same case)
TIMING_COLUMNS = ("wall_s", "wall_time_s", "realtime_factor", "sim_wall_s", "plan_solve_s")


def known_metrics(pipeline: str) -> set[str] | None:
    """Metric names a pipeline reports (``None``: not known in advance)."""
    if pipeline == "simulate":
        return set(SIMULATE_METRICS)
    if pipeline == "plan+simulate":
        return set(SIMULATE_METRICS) | set(VERIFY_METRICS)
    if pipeline == "plan+track":
        try:
            from .. import mpc
        except ImportError:
            return None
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

    t0 = time.perf_counter()
    plan = approach(problem, solver)
    solve_s = time.perf_counter() - t0
    controller = None
    if pipeline == "plan+track":
        from ..mpc import Tracker

        controller = Tracker(problem, plan)
    elif pipeline != "plan+simulate":
        raise ValueError(f"unknown pipeline {pipeline!r}")
    out, traj = verify(plan, problem, controller, return_trajectory=True)
    out = _rename_status(out)
    out["plan_solve_s"] = solve_s
    try:
        out["plan_delta_v_m_s"] = float(max(plan.delta_v_m_s()))
    except Exception:  # noqa: BLE001 - a plan without the per-robot Δv still gives its other metrics
        pass
    if controller is not None and callable(getattr(controller, "metrics", None)):
        for k, v in controller.metrics().items():
            out.setdefault(k, v)
    return out, traj


def warm_kernels(problem_data: dict | None = None) -> float:
    """Compile/load the simulator's numba kernels in this process (a few steps of a tiny problem).

    Returns the seconds it took. Called once per worker by the study runner's initializer.
    """
    from .. import load_problem, simulate
    from ..problem import apply_overrides

    t0 = time.perf_counter()
    data = problem_data or {}
    dt = float(data.get("sim", {}).get("dt_s", 5e-6))
    small = apply_overrides(data, {"sim.duration_s": 20 * dt})
    small.pop("approach", None)
    try:
        simulate(load_problem(small), progress=False)
    except Exception:  # noqa: BLE001 - warming is an optimisation; the case itself reports real errors
        pass
    return time.perf_counter() - t0
