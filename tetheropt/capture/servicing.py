"""The servicing scenario of a problem's ``[servicing]`` section (paper §5, problems/servicing.toml).

1. **Docked.** The network grips the target at ``dock_points_m`` (:func:`~tetheropt.capture.docked`),
   the state a capture ends in, at rest with the target. Or, with ``start = "capture"``, the
   network flies at the target from ``[initial]`` and the active capture
   (:class:`~tetheropt.capture.CaptureController`) docks it for ``capture_s``; the scenario goes
   on from wherever the robots grip then (every one must).
2. **Crawl.** :func:`tetheropt.plan.crawl` plans the moves to ``crawl_goals_m`` (one robot at a
   time, at least ``min_anchored`` gripping and still); :class:`~tetheropt.capture.CrawlController`
   flies them.
3. **Slip.** ``settle_s`` after the last move, robot ``slip_robot`` is pulled away from the surface
   (along its grip's normal) by ``slip_pull_n`` (default twice its grip strength) for
   ``slip_pull_s`` (:meth:`tetheropt.sim.Simulator.push`): its grip tears.
4. **Recovery.** :class:`~tetheropt.capture.recovery.SlipRecovery`, wrapped around the crawl
   controller from the start, notices the torn grip, arrests the robot on its tether, flies it
   back to its anchor and grips again; the others hold.

5. **Placement** (with ``placement``, a problem with a ``[payload]``). The robots crawl to its
   ``payload.grip_points_m`` (the gather, planned and flown as the crawl); there they take the
   payload: the placement's simulator starts from where each robot grips, the target moving as it
   is, at the same time, the payload at its start pose on its arms (the tethers end on the
   payload, another network: re-rigging them from the junction is not simulated). Then
   :func:`tetheropt.plan.place` and :class:`~tetheropt.capture.PlacementController` set it on its
   spot (:func:`run_placement`'s flight).

One simulation of ``sim.duration_s`` records phases 1-4 from the docked state (after the
capture's own, ``ServicingResult.capture``); :func:`servicing_metrics` says what each achieved.
:func:`run_placement` flies a problem's ``[payload]`` placement on its own
(problems/payload_placement.toml).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..errors import TetheroptError
from ..problem import Problem
from ..sim.kernels import quat_to_matrix
from ..sim.metrics import assess
from ..sim.trajectory import Trajectory
from .crawl import CrawlController
from .docked import docked
from .recovery import SlipRecovery

__all__ = ["PlacementResult", "ServicingResult", "placement_metrics", "run_placement", "run_servicing",
           "servicing_metrics"]

GOAL_TOLERANCE_M = 0.02  # a robot's grip anchor within this of its goal's has arrived
GATHER_MARGIN_S = 1.5  # the gather flies its plan, the crawl controller's tension phase and this a move


@dataclass
class ServicingResult:
    """The scenario's trajectory from the docked state, crawl plan, metrics
    (:func:`servicing_metrics`), the recovery controller (its ``recoveries``); with
    ``start = "capture"`` the capture's trajectory and :func:`~tetheropt.assess` metrics; with
    ``placement`` the gather's trajectory and plan and the placement (:class:`PlacementResult`)."""

    trajectory: Trajectory
    plan: object
    metrics: dict
    recovery: SlipRecovery
    capture: Trajectory | None = None
    capture_metrics: dict | None = None
    gather: Trajectory | None = None
    gather_plan: object = None
    placement: PlacementResult | None = None


def run_servicing(problem: Problem, progress: bool | None = None) -> ServicingResult:
    """Fly the scenario of ``problem.servicing`` (module docstring)."""
    from ..plan.crawl import crawl

    sv = problem.servicing
    if sv is None:
        raise ValueError("run_servicing: the problem has no [servicing] section")
    placing = problem.placement_problem()
    captured = None
    if sv.start == "capture":
        sim, captured = _capture(problem, progress)
    else:
        sim = docked(problem, np.asarray(sv.dock_points_m, float),
                     None if sv.hub_point_m is None else np.asarray(sv.hub_point_m, float))
    goals = np.asarray(sv.crawl_goals_m, float)
    plan = crawl(problem, sim.state, goals, min_anchored=sv.min_anchored)
    crawler = CrawlController(problem, plan)
    recovery = SlipRecovery(problem, base=crawler)
    pull_n = sv.slip_pull_n if sv.slip_pull_n is not None else 2.0 * problem.robots.grip_strength_n
    pulled = {"t": None, "crawl_done": None}
    R = np.zeros((3, 3))

    def controller(t, obs):
        if crawler.done and pulled["crawl_done"] is None:
            pulled["crawl_done"] = t
        if pulled["t"] is None and pulled["crawl_done"] is not None and t >= pulled["crawl_done"] + sv.settle_s:
            r = sv.slip_robot
            quat_to_matrix(np.asarray(obs.target_quat, float), R)
            normal = R @ sim.state.grip_normal[r]  # the grip's outward normal, LVLH
            sim.push(r, pull_n * normal, sv.slip_pull_s)
            pulled["t"] = t
        return recovery(t, obs)

    traj = sim.run(controller, progress=progress)
    metrics = servicing_metrics(traj, problem, goals, pulled["crawl_done"], pulled["t"], recovery)
    if captured is not None:
        metrics = {"capture_time_s": captured[1]["capture_time_s"], **metrics}
    result = ServicingResult(trajectory=traj, plan=plan, metrics=metrics, recovery=recovery,
                             capture=None if captured is None else captured[0],
                             capture_metrics=None if captured is None else captured[1])
    if placing is not None:
        _gather_and_place(problem, placing, sim, result, progress)
    return result


def _gather_and_place(problem: Problem, placing: Problem, sim, result: ServicingResult, progress) -> None:
    """Phase 5 (module docstring) from the servicing's end in ``sim``: the gather crawl to
    ``placing.payload.grip_points_m`` and the placement from where the robots grip then, into
    ``result``. A gather that does not end with every robot there is a ``TetheroptError`` (its
    ``trajectory`` the gather's, ``servicing`` the result so far)."""
    from ..plan.crawl import crawl
    from .placement import payload_docked

    goals = np.asarray(placing.payload.grip_points_m, float)
    plan = crawl(problem, sim.state, goals, min_anchored=problem.servicing.min_anchored)
    crawler = CrawlController(problem, plan)
    duration = plan.duration_s + crawler.tension_timeout_s + GATHER_MARGIN_S * max(1, len(plan.moves))
    gather = sim.run(crawler, duration_s=duration, progress=progress)
    result.gather, result.gather_plan = gather, plan
    anchored = ((gather.grip == 1) & (gather.rolling == 0)).sum(axis=1)
    result.metrics.update(gather_time_s=float(crawler.log[-1]["arrive_s"] - gather.t[0]) if crawler.done and crawler.log
                          else float("nan"),
                          gather_min_anchored=int(anchored.min()),
                          gather_grips_lost=sum(1 for e in gather.events if e["kind"] == "release"))
    s = sim.state
    grips = s.grip_anchor - problem.robots.radius_m * s.grip_normal  # the surface points they grip
    off = np.linalg.norm(grips - goals, axis=1)
    if not crawler.done or not s.grip_on.all() or off.max() > GOAL_TOLERANCE_M:
        err = TetheroptError(f"servicing.placement: after the gather's {duration:.3g} s the robots grip"
                             f" {np.round(off, 3).tolist()} m from payload.grip_points_m (at most"
                             f" {GOAL_TOLERANCE_M} m; gripping {s.grip_on.tolist()})")
        err.trajectory, err.servicing = gather, result
        raise err
    start = payload_docked(placing, grips, tension_n=placing.payload.start_tension_n, target=s)
    result.placement = _place(placing, start, progress)


def _capture(problem: Problem, progress):
    """The simulator after the active capture of ``problem`` has flown ``servicing.capture_s``,
    and (its trajectory, its metrics); a ``TetheroptError`` (its ``trajectory`` the capture's)
    unless every robot then grips."""
    from ..sim.simulator import Simulator
    from .controller import CaptureController

    sim = Simulator(problem)
    traj = sim.run(CaptureController(problem), duration_s=problem.servicing.capture_s, progress=progress)
    m = assess(traj)
    gripping = int(np.count_nonzero(sim.state.grip_on))
    if gripping < problem.robots.count:
        err = TetheroptError(f"servicing.capture_s: after the capture's {problem.servicing.capture_s:g} s"
                             f" {gripping} of {problem.robots.count} robots grip; the crawl starts from every"
                             f" robot docked (capture_s longer?)")
        err.trajectory = traj
        raise err
    return sim, (traj, m)


def servicing_metrics(traj: Trajectory, problem: Problem, goals: np.ndarray, crawl_done_s, pulled_s,
                      recovery: SlipRecovery) -> dict:
    """What each phase achieved: the crawl (robots at their goals, the fewest anchored while one
    moved, grips lost), the slip (torn, back and gripping, how long it took, how far from its
    anchor) and the whole run (breaks, peak tension against the grip strength and breaking load)."""
    t = traj.t
    crawl_end = crawl_done_s if crawl_done_s is not None else t[-1]
    during = t <= crawl_end
    anchored = ((traj.grip == 1) & (traj.rolling == 0)).sum(axis=1)
    k_end = int(np.searchsorted(t, crawl_end, side="right")) - 1
    goal_anchor = np.full_like(goals, np.nan)
    for r, g in enumerate(goals):  # the goal's anchor: its surface point stood off by the robot's radius
        n = traj.grip_normal[k_end, r]
        goal_anchor[r] = g + problem.robots.radius_m * n
    arrived = np.linalg.norm(traj.grip_anchor[k_end] - goal_anchor, axis=1) <= GOAL_TOLERANCE_M
    releases = [e for e in traj.events if e["kind"] == "release"]
    slip_r = problem.servicing.slip_robot
    torn = [e for e in releases if pulled_s is not None and e["robot"] == slip_r and e["t"] >= pulled_s]
    back = [rc for rc in recovery.recoveries if rc["robot"] == slip_r and torn and rc["lost_t"] >= torn[0]["t"] - 1e-9]
    a = assess(traj)
    return {
        "crawl_time_s": float(crawl_done_s - t[0]) if crawl_done_s is not None else float("nan"),
        "crawl_arrived": int(arrived.sum()),
        "crawl_min_anchored": int(anchored[during].min()),
        "crawl_grips_lost": sum(1 for e in releases if e["t"] <= crawl_end),
        "slip_torn": bool(torn),
        "slip_torn_at_s": float(torn[0]["t"]) if torn else float("nan"),
        "slip_load_n": float(torn[0]["value"]) if torn else float("nan"),
        "slip_recovered": bool(back),
        "slip_recovery_s": float(back[0]["duration_s"]) if back else float("nan"),
        "slip_regrip_off_anchor_m": (float(np.linalg.norm(traj.grip_anchor[-1, slip_r] - traj.grip_anchor[k_end, slip_r]))
                                     if back else float("nan")),
        "other_grips_lost": sum(1 for e in releases if e["t"] > crawl_end and e["robot"] != slip_r),
        "robots_gripping_at_end": int(traj.grip[-1].sum()),
        "tether_breaks": a["tether_breaks"],
        "max_tension_n": a["max_tension_n"],
        "grip_strength_n": float(problem.robots.grip_strength_n),
        "breaking_load_n": a["breaking_load_n"],
        "tangle_wraps": a["tangle_wraps"],
        "energy_balance_error": a["energy_balance_error"],
        "duration_s": float(t[-1] - t[0]),
        "wall_time_s": float(traj.wall_time_s),
    }


@dataclass
class PlacementResult:
    """The placement's trajectory, plan and metrics (:func:`placement_metrics`)."""

    trajectory: Trajectory
    plan: object
    metrics: dict


def run_placement(problem: Problem, progress: bool | None = None) -> PlacementResult:
    """Place the payload of ``problem.payload`` (paper §5): the robots gripping at
    ``payload.grip_points_m``, the payload at its start pose on pretensioned arms
    (:func:`~tetheropt.capture.payload_docked`); :func:`tetheropt.plan.place` plans the move to the
    goal, :class:`~tetheropt.capture.PlacementController` flies it by reel rates for
    ``sim.duration_s``."""
    from .placement import payload_docked

    pl = problem.payload
    if not pl.enabled or pl.grip_points_m is None:
        raise ValueError("run_placement: needs payload.enabled and payload.grip_points_m")
    return _place(problem, payload_docked(problem, np.asarray(pl.grip_points_m, float), tension_n=pl.start_tension_n),
                  progress)


def _place(problem: Problem, sim, progress) -> PlacementResult:
    """Plan the placement from ``sim``'s state and fly it for ``sim.duration_s``."""
    from ..plan.place import place
    from .placement import PlacementController

    plan = place(problem, sim)
    traj = sim.run(PlacementController(problem, plan), progress=progress)
    return PlacementResult(trajectory=traj, plan=plan, metrics=placement_metrics(traj, problem, plan))


def placement_metrics(traj: Trajectory, problem: Problem, plan=None) -> dict:
    """The payload's final pose against its goal (position m, attitude deg, target body frame),
    the arms' tensions against the placement's bounds over the flight and once placed, the
    planner's solve."""
    from ..sim.payload import goal_pose, tension_bounds, to_body

    c_goal, R_goal = goal_pose(problem)
    c, Rq = to_body(traj.target_pos[-1], traj.target_quat[-1], traj.payload_pos[-1], traj.payload_quat[-1])
    cos = np.clip(0.5 * (np.trace(R_goal.T @ Rq) - 1.0), -1.0, 1.0)
    lo, hi = tension_bounds(problem)
    arm = traj.reel_tension
    placed = traj.t >= traj.t[-1] - 1.0
    return {
        "position_error_m": float(np.linalg.norm(np.asarray(c) - c_goal)),
        "attitude_error_deg": float(np.degrees(np.arccos(cos))),
        "max_arm_tension_n": float(arm.max()),
        "max_peak_tension_n": float(traj.peak_tension.max()),
        "tension_bound_n": float(hi),
        "min_arm_tension_n": float(arm.min()),
        "min_arm_tension_placed_n": float(arm[placed].min()),
        "tension_floor_n": float(lo),
        "samples_below_floor": float((arm < lo).any(axis=1).mean()),
        "grips_lost": sum(1 for e in traj.events if e["kind"] == "release"),
        "tether_breaks": sum(1 for e in traj.events if e["kind"] == "break"),
        "plan_iterations": int(plan.iterations) if plan is not None else -1,
        "plan_solve_s": float(plan.build_s + plan.solve_s) if plan is not None else float("nan"),
        "plan_duration_s": float(plan.t[-1]) if plan is not None else float("nan"),
        "energy_balance_error": float(assess(traj)["energy_balance_error"]),
        "duration_s": float(traj.t[-1] - traj.t[0]),
        "wall_time_s": float(traj.wall_time_s),
    }
