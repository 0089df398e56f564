"""Fly a plan in the high-fidelity simulator and measure the flight: :func:`fly_plan`, the one
flight path of every controller (the plan's thrust open loop, a tracker, any ``controller(t,
observation)``), and its views :func:`verify` (the measurement only) and
:func:`tetheropt.mpc.fly` (under the problem's disturbances).

The simulator is the judge: it flies the full tether (``tether.nodes`` lumped masses, contact,
drag) from the plan's start, under the controller; a ``prepare(sim)`` hook may change the
simulator's state before the run (the initial dispersion of a disturbed flight).

Approach plans fly from the approach start through the capture window ``sim.duration_s`` after
the plan's arrival time. Capture plane: the plane with normal ``d`` (the approach direction) at
``standoff`` in front of the target's centre; it moves with the target. The formation crosses it
when the hub (node 0 of the full tether; the robots' centroid for topology 'none') reaches
``(hub − target)·d = −standoff``, found between output samples by linear interpolation. At that
instant:

- ``miss_position_m``: |hub − target| offset from the plan's (lateral, in the plane),
- ``miss_velocity_m_s``: |formation velocity − the plan's|, formation velocity = robots' mean,
  relative to the target,
- ``miss_shape_m``: max over robots of |(robot − hub) − the plan's (robot − hub)|,
- ``arrival_time_error_s``: crossing time − the plan's arrival time,

next to the plan's own values (``plan_*``), and the simulator's capture metrics (``assess``).

Reel-in plans (``plan.kind == "reel-in"``, :func:`verify_reel_in`): the simulator is rebuilt at the
state the plan started from (``start=``: a Simulator, a ``(Trajectory or trajectory.h5 path, t_s)``
pair or a :class:`~tetheropt.plan.reel_in.ReelInStart` read from a simulator; else
``plan.meta["start"]``, the trajectory file and time it was planned from) and flies the plan open
loop (:class:`~tetheropt.plan.result.OpenLoop`: thrust and reel rate, grippers armed, a robot's reel
held once it grips) or under the given controller (the OSQP tracker: :func:`tetheropt.mpc.fly`) for the plan's duration plus ``hold_s``, the controller called at
``control_rate_hz`` (1 kHz: the plan's intervals, not a controller's period, set the timing). Per
robot it reports:

- ``docking_miss_m``: |robot centre − its docking point| (the plan's body-frame point carried by the
  simulated target) at the plan's final time,
- ``docking_speed_m_s``: the robot's speed relative to the target's surface point under it, at its
  gripper's closing (the last sample before the grip event) or, without a grip, at the final time,
- ``grip_time_s`` (NaN: none) and ``grips_closed`` (holding at the end of the run),
- ``max_tension_n``: the largest element tension of its arm over the run's samples, next to the
  plan's bound ``tension_bound_n`` (``T_max``) and the hard limits (reel stall and clutch, grip
  strength, breaking load); ``peak_tension_n``: the simulator's running maximum over all elements.
"""

from __future__ import annotations

import copy
import time
from typing import Callable

import numpy as np

from ..errors import TetheroptError
from ..metrics import assess
from ..orbit import quat_matrix
from ..sim import Simulator, restart
from ..sim.trajectory import Trajectory
from .result import Plan, open_loop

Prepare = Callable[[Simulator], object]  # called with the simulator at the plan's start, before the run


def _interp(t, series, tc):
    k = int(np.clip(np.searchsorted(t, tc), 1, len(t) - 1))
    a = (tc - t[k - 1]) / max(t[k] - t[k - 1], 1e-300)
    return (1 - a) * series[k - 1] + a * series[k]


def fly_plan(plan: Plan, problem, controller=None, *, prepare: Prepare | None = None, progress: bool = False,
             **options) -> tuple[dict, Trajectory]:
    """Fly ``plan`` in the simulator under ``controller`` and measure the flight (module
    docstring): ``(metrics, trajectory)``. ``controller``: None (the plan's thrust, open loop),
    or any ``controller(t, observation)``; ``prepare(sim)``: called with the simulator at the
    plan's start before it runs. ``options``: ``capture_window_s`` for an approach plan
    (default ``sim.duration_s``); ``start``, ``hold_s``, ``control_rate_hz`` for a reel-in plan."""
    if plan.kind == "reel-in":
        return _fly_reel_in(plan, problem, controller, prepare=prepare, progress=progress, **options)
    return _fly_approach(plan, problem, controller, prepare=prepare, progress=progress, **options)


def verify(plan: Plan, problem, controller=None, *, capture_window_s: float | None = None, progress: bool = False,
           return_trajectory: bool = False, **kwargs):
    """Simulate ``plan`` for ``problem`` and report the miss at the capture plane (module docstring):
    :func:`fly_plan`'s metrics (and trajectory with ``return_trajectory``). A reel-in plan is flown
    as :func:`verify_reel_in` (``start=``, ``hold_s=``, ``control_rate_hz=``)."""
    if plan.kind != "reel-in":
        kwargs["capture_window_s"] = capture_window_s
    out, traj = fly_plan(plan, problem, controller, progress=progress, **kwargs)
    return (out, traj) if return_trajectory else out


def approach_problem(plan: Plan, problem, capture_window_s: float | None = None):
    """The problem the simulator flies an approach ``plan`` in: the formation at the approach
    start, moving at the plan's start velocity, facing the approach direction, for the plan's
    duration plus the capture window (default ``sim.duration_s``), starting at the plan's
    ``start_utc`` when it timed the capture inside a pass."""
    if problem.approach is None:
        raise TetheroptError("verify: the problem has no [approach] section")
    meta = plan.meta
    d = np.asarray(meta["direction"], float)
    window = problem.sim.duration_s if capture_window_s is None else float(capture_window_s)
    v0 = np.asarray(problem.target.velocity_m_s, float) + np.asarray(meta["start_velocity_m_s"], float)
    overrides = {
        "initial.position_m": list(meta["start_position_m"]),
        "initial.velocity_m_s": v0.tolist(),
        "initial.normal": d.tolist(),
        "sim.duration_s": plan.duration_s + window,
    }
    # a capture timed inside a pass (approach.capture_in_pass): the flight starts when the plan says
    overrides.update(meta.get("capture_pass", {}).get("orbit_overrides", {}))
    return problem.with_overrides(overrides)


def _fly_approach(plan: Plan, problem, controller=None, *, prepare: Prepare | None = None, progress: bool = False,
                  capture_window_s: float | None = None, **kwargs) -> tuple[dict, Trajectory]:
    if kwargs:
        raise TetheroptError(f"verify: unknown arguments for an approach plan: {', '.join(sorted(kwargs))}")
    sim_problem = approach_problem(plan, problem, capture_window_s)
    meta = plan.meta
    d = np.asarray(meta["direction"], float)
    standoff = float(meta["standoff_m"])
    T = plan.duration_s
    ctl = controller if controller is not None else open_loop(plan)
    t0 = time.perf_counter()
    sim = Simulator(sim_problem)
    if prepare is not None:
        prepare(sim)
    traj = sim.run(ctl, progress=progress)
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
    return out, traj


REEL_IN_CONTROL_RATE_HZ = 1000.0
REEL_IN_HOLD_S = 1.0


def reel_in_simulator(plan: Plan, problem, start=None, control_rate_hz: float = REEL_IN_CONTROL_RATE_HZ):
    """A simulator at the state ``plan`` (a reel-in) starts from (see :func:`verify_reel_in`); a given
    Simulator is copied, not advanced."""
    rate = max(float(control_rate_hz), problem.sim.control_rate_hz)
    sim_problem = problem.with_overrides({"sim.control_rate_hz": rate}) if rate != problem.sim.control_rate_hz \
        else problem
    if start is not None and hasattr(start, "simulator") and start.simulator is not None:
        start = start.simulator
    if start is None:
        src = plan.meta.get("start") or {}
        if not src.get("trajectory"):
            raise TetheroptError("verify: a reel-in plan is flown from the state it started from: pass start="
                                 " (the Simulator, or (trajectory, t_s)); this plan does not name a trajectory file")
        start = (src["trajectory"], src["t_s"])
    if isinstance(start, tuple):
        traj, t_s = start
        if not hasattr(traj, "node_pos"):
            traj = Trajectory.load(traj)
        return restart(sim_problem, traj, float(t_s))
    if hasattr(start, "state") and hasattr(start, "model"):
        sim = Simulator(sim_problem, model=start.model)
        sim.state = copy.deepcopy(start.state)
        return sim
    raise TetheroptError(f"verify: start must be a Simulator or a (trajectory, t_s) pair (got {type(start).__name__})")


def _arm_edges(model, r: int) -> list[int]:
    """Element indices of robot ``r``'s whole arm (reel to hub)."""
    edge_of = {}
    for ie, (i, j) in enumerate(np.asarray(model.edges, np.int64)):
        edge_of[(int(i), int(j))] = edge_of[(int(j), int(i))] = ie
    row = [int(n) for n in np.asarray(model.arm_nodes)[r] if n >= 0]
    return [edge_of[(a, b)] for a, b in zip(row[:-1], row[1:]) if (a, b) in edge_of]


def verify_reel_in(plan: Plan, problem, controller=None, *, start=None, hold_s: float = REEL_IN_HOLD_S,
                   control_rate_hz: float = REEL_IN_CONTROL_RATE_HZ, progress: bool = False,
                   return_trajectory: bool = False):
    """Fly a reel-in ``plan`` in the simulator from its start and report the docking (module docstring):
    :func:`fly_plan`'s metrics (and trajectory with ``return_trajectory``)."""
    out, traj = _fly_reel_in(plan, problem, controller, start=start, hold_s=hold_s, control_rate_hz=control_rate_hz,
                             progress=progress)
    return (out, traj) if return_trajectory else out


def _fly_reel_in(plan: Plan, problem, controller=None, *, prepare: Prepare | None = None, start=None,
                 hold_s: float = REEL_IN_HOLD_S, control_rate_hz: float = REEL_IN_CONTROL_RATE_HZ,
                 progress: bool = False) -> tuple[dict, Trajectory]:
    sim = reel_in_simulator(plan, problem, start, control_rate_hz)
    if prepare is not None:
        prepare(sim)
    t0 = float(sim.state.t)
    t_plan0 = float(plan.meta.get("start_time_s", t0))
    if abs(t0 - t_plan0) > 0.6 / problem.sim.output_rate_hz:
        raise TetheroptError(f"verify: the start is at t = {t0:.6g} s, the plan was made at t = {t_plan0:.6g} s")
    ctl = controller if controller is not None else open_loop(plan, t0=t0)
    T = plan.duration_s
    wall = time.perf_counter()
    traj = sim.run(ctl, duration_s=T + float(hold_s), progress=progress)
    wall = time.perf_counter() - wall
    R = plan.robots
    t = traj.t
    t_end = t0 + T
    y_body = np.asarray(plan.meta["docking_points_body_m"], float)
    rpos, rvel = traj.robot_pos, traj.robot_vel
    n = problem.orbit.mean_motion_rad_s

    def surface_rel(k, r, y=None):
        """Position of robot r relative to its docking point and its velocity relative to the body
        point under it (or at ``y``, body frame), at sample k."""
        q = traj.target_quat[k]
        Rm = quat_matrix(q / np.linalg.norm(q))
        w_rel = traj.target_omega[k]  # relative to LVLH, body axes
        Om = Rm @ w_rel
        p = rpos[k, r] - traj.target_pos[k]
        dock = Rm @ (y_body[r] if y is None else y)
        v_surf = traj.target_vel[k] + np.cross(Om, p)
        return rpos[k, r] - (traj.target_pos[k] + dock), rvel[k, r] - v_surf

    k1 = int(np.clip(np.searchsorted(t, t_end), 1, len(t) - 1))
    a = (t_end - t[k1 - 1]) / max(t[k1] - t[k1 - 1], 1e-300)
    grip_t = np.full(R, np.nan)
    for ev in traj.events:
        if ev.get("kind") == "grip" and np.isnan(grip_t[ev["robot"]]):
            grip_t[ev["robot"]] = ev["t"]
    miss, speed, speed_end = np.zeros(R), np.zeros(R), np.zeros(R)
    for r in range(R):
        d0, v0 = surface_rel(k1 - 1, r)
        d1, v1 = surface_rel(k1, r)
        miss[r] = float(np.linalg.norm((1 - a) * d0 + a * d1))
        speed_end[r] = float(np.linalg.norm((1 - a) * v0 + a * v1))
        if np.isfinite(grip_t[r]):
            kg = max(int(np.searchsorted(t, grip_t[r])) - 1, 0)
            speed[r] = float(np.linalg.norm(surface_rel(kg, r)[1]))
        else:
            speed[r] = speed_end[r]
    max_t = np.zeros(R)
    for r in range(R):
        edges = _arm_edges(sim.model, r)
        if edges and traj.tension.size:
            max_t[r] = float(traj.tension[:, edges].max())
    rl = problem.reels
    out = {
        "robots": R, "start_time_s": t0, "plan_duration_s": T, "hold_s": float(hold_s),
        "docking_miss_m": miss.tolist(), "max_docking_miss_m": float(miss.max()),
        "docking_speed_m_s": speed.tolist(), "docking_speed_at_end_m_s": speed_end.tolist(),
        "grip_max_speed_m_s": problem.robots.grip_max_speed_m_s,
        "grip_time_s": [None if np.isnan(v) else float(v) for v in grip_t],
        "grips_closed": [bool(g) for g in traj.grip[-1]], "all_gripped": bool(np.all(traj.grip[-1])),
        "max_tension_n": max_t.tolist(), "peak_tension_n": float(traj.peak_tension.max(initial=0.0)),
        "tension_bound_n": float(plan.meta.get("max_tension_n", np.nan)),
        "plan_peak_tension_n": float(np.max(plan.tension)) if plan.tension is not None else float("nan"),
        "reel_max_tension_n": rl.max_tension_n, "clutch_tension_n": rl.clutch_tension_n,
        "grip_strength_n": problem.robots.grip_strength_n, "breaking_load_n": float(traj.breaking_load_n),
        "sim_arm_length_end_m": (traj.arm_length[k1].tolist() if traj.arm_length.size else None),
        "sim_wall_s": wall, "sim_status": traj.status, "control_rate_hz": sim.problem.sim.control_rate_hz,
    }
    out["within_bounds"] = bool(max(max_t.max(initial=0.0), 0.0) <= out["tension_bound_n"] * (1 + 1e-9))
    return out, traj
