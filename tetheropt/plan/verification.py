"""Fly a plan in the high-fidelity simulator and measure the miss at the capture plane (issue 3).

The simulator is the judge: it flies the full tether (``tether.nodes`` lumped masses, contact,
drag) from the approach start, under the plan's thrust played open loop (or a given controller),
through the capture window ``sim.duration_s`` after the plan's arrival time.

Capture plane: the plane with normal ``d`` (the approach direction) at ``standoff`` in front of the
target's centre; it moves with the target. The formation crosses it when the hub (node 0 of the
full tether; the robots' centroid for topology 'none') reaches ``(hub − target)·d = −standoff``,
found between output samples by linear interpolation. At that instant:

- ``miss_position_m``: |hub − target| offset from the plan's (lateral, in the plane),
- ``miss_velocity_m_s``: |formation velocity − the plan's|, formation velocity = robots' mean,
  relative to the target,
- ``miss_shape_m``: max over robots of |(robot − hub) − the plan's (robot − hub)|,
- ``arrival_time_error_s``: crossing time − the plan's arrival time,

next to the plan's own values (``plan_*``), and the simulator's capture metrics (``assess``).
"""

from __future__ import annotations

import time

import numpy as np

from ..errors import TetheroptError
from .result import Plan, open_loop


def _interp(t, series, tc):
    k = int(np.clip(np.searchsorted(t, tc), 1, len(t) - 1))
    a = (tc - t[k - 1]) / max(t[k] - t[k - 1], 1e-300)
    return (1 - a) * series[k - 1] + a * series[k]


def verify(plan: Plan, problem, controller=None, *, capture_window_s: float | None = None, progress: bool = False,
           return_trajectory: bool = False):
    """Simulate ``plan`` for ``problem`` and report the miss at the capture plane (module docstring)."""
    from ..metrics import assess
    from ..sim import simulate

    if problem.approach is None:
        raise TetheroptError("verify: the problem has no [approach] section")
    meta = plan.meta
    d = np.asarray(meta["direction"], float)
    standoff = float(meta["standoff_m"])
    T = plan.duration_s
    window = problem.sim.duration_s if capture_window_s is None else float(capture_window_s)
    v0 = np.asarray(problem.target.velocity_m_s, float) + np.asarray(meta["start_velocity_m_s"], float)
    sim_problem = problem.with_overrides({
        "initial.position_m": list(meta["start_position_m"]),
        "initial.velocity_m_s": v0.tolist(),
        "initial.normal": d.tolist(),
        "sim.duration_s": T + window,
    })
    ctl = controller if controller is not None else open_loop(plan)
    t0 = time.perf_counter()
    traj = simulate(sim_problem, ctl, progress=progress)
    wall = time.perf_counter() - t0

    R = plan.robots
    robots = np.asarray(traj.robot_nodes)
    rpos = traj.node_pos[:, robots]
    rvel = traj.node_vel[:, robots]
    hub = traj.node_pos[:, 0] if problem.tether.topology != "none" else rpos.mean(axis=1)
    rel = hub - traj.target_pos
    s = rel @ d + standoff
    crossed = bool(np.any(s >= 0))
    if crossed:
        k = int(np.argmax(s >= 0))
        if k == 0:
            tc = float(traj.t[0])
        else:
            a = -s[k - 1] / (s[k] - s[k - 1])
            tc = float(traj.t[k - 1] + a * (traj.t[k] - traj.t[k - 1]))
    else:
        tc = float(min(T, traj.t[-1]))
    t = traj.t
    sim_rel = _interp(t, rel, tc)
    sim_vel = _interp(t, rvel.mean(axis=1) - traj.target_vel, tc)
    sim_shape = _interp(t, rpos - hub[:, None, :], tc)

    st = plan.states()
    tgt_plan = st["target_pos"][-1]
    hub_plan = tgt_plan - standoff * d
    plan_rel = hub_plan - tgt_plan
    plan_vel = st["robot_vel"][-1].mean(axis=0) - st["target_vel"][-1]
    plan_shape = st["robot_pos"][-1] - hub_plan

    out = {
        "crossed_capture_plane": crossed,
        "plan_arrival_time_s": T,
        "sim_crossing_time_s": tc,
        "arrival_time_error_s": tc - T,
        "miss_position_m": float(np.linalg.norm(sim_rel - plan_rel)),
        "miss_velocity_m_s": float(np.linalg.norm(sim_vel - plan_vel)),
        "miss_shape_m": float(np.max(np.linalg.norm(sim_shape - plan_shape, axis=1))),
        "plan_speed_m_s": float(plan_vel @ d),
        "sim_speed_m_s": float(sim_vel @ d),
        "plan_arm_chord_m": float(np.mean(np.linalg.norm(plan_shape, axis=1))),
        "sim_arm_chord_m": float(np.mean(np.linalg.norm(sim_shape, axis=1))),
        "sim_wall_s": wall,
        "sim_status": traj.status,
        "robots": R,
    }
    for k, v in assess(traj).items():
        out.setdefault(k, v)
    return (out, traj) if return_trajectory else out
