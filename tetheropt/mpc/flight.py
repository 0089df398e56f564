"""Disturbed flights: fly a plan in the simulator under the problem's disturbances.

:func:`fly` builds the disturbed case of ``problem.disturbances`` (:class:`tetheropt.nav.DisturbedCase`:
initial dispersion, thruster errors, navigation errors, one seed), wraps the controller in it and
flies it through :func:`tetheropt.plan.verification.fly_plan` (approach start, capture window,
the case's initial dispersion applied to the simulator's state by its ``prepare`` hook), which
computes the miss at the capture plane and the capture metrics: closed and open loop are flown
and measured by the same code as :func:`tetheropt.plan.verify`.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from ..errors import TetheroptError
from ..nav import DisturbedCase
from ..plan import open_loop
from ..plan.verification import approach_problem, fly_plan
from .plan_check import check_plan
from .tracker import Tracker


@dataclass
class Flight:
    """One flight: ``metrics`` (verify's miss and capture metrics + tracking numbers), the
    simulator's ``trajectory``, the controller's ``commands`` and the ``delivered`` thrust
    (both (n, R, 3) N at the control instants ``times``), the ``tracker`` (or None); a reel-in's
    commanded ``reel_rates``."""

    mode: str
    metrics: dict
    trajectory: object
    times: np.ndarray
    commands: np.ndarray
    delivered: np.ndarray
    tracker: object = None
    tracking_t: np.ndarray = field(default_factory=lambda: np.zeros(0))
    tracking_error_m: np.ndarray = field(default_factory=lambda: np.zeros(0))  # (n, R) m
    reel_rates: np.ndarray = field(default_factory=lambda: np.zeros(0))  # (n, R) m/s, a reel-in's commands


def tracking_error(tracker, traj) -> tuple[np.ndarray, np.ndarray]:
    """Position error of each robot relative to the target against the tracker's reference, at the
    trajectory samples that fall on the MPC grid before the plan's end: ``(t (n,), err (n, R) m)``."""
    t = np.asarray(traj.t)
    k = np.rint((t - tracker.t0) / tracker.dt).astype(int)
    on = (np.abs(t - tracker.t0 - k * tracker.dt) < 1e-6 * tracker.dt) & (k >= 0) & (k < tracker.K)
    R = tracker.robots
    rn = np.asarray(traj.robot_nodes)
    rel = traj.node_pos[on][:, rn] - traj.target_pos[on][:, None, :]
    ref = tracker.y_ref[k[on], :3 * R].reshape(-1, R, 3)
    return t[on], np.linalg.norm(rel - ref, axis=2)


def fly(plan, problem, controller="mpc", *, settings=None, disturbed: bool = True, progress: bool = False,
        capture_window_s: float | None = None, tracker=None, start=None, hold_s: float | None = None) -> Flight:
    """Fly ``plan`` in the simulator from the approach start through the capture window (a
    reel-in plan: from ``start``, :func:`fly_reel_in`).

    ``controller``: ``"mpc"`` (a :class:`~tetheropt.mpc.Tracker` with ``settings``, or the given
    ``tracker``), ``"open-loop"`` (the plan's thrust), or any ``controller(t, obs)``.
    ``disturbed``: apply ``problem.disturbances`` (same seed -> the same disturbed case for every
    controller). Returns a :class:`Flight`; ``flight.metrics`` has every key of
    :func:`tetheropt.plan.verify` plus ``mode``, ``delta_v_m_s`` (per robot, delivered),
    ``plan_delta_v_m_s``, ``actuator_saturations``, ``max_command_n``, tracking-error summary and,
    under the tracker, its solve-time statistics (``mpc_*``)."""
    if plan.kind == "reel-in":
        return fly_reel_in(plan, problem, controller, start=start, settings=settings, tracker=tracker,
                           progress=progress, disturbed=disturbed, **({} if hold_s is None else {"hold_s": hold_s}))
    check_plan(plan, problem)
    mode, ctl, tracker = _controller(controller, plan, problem, settings, tracker)
    flown = approach_problem(plan, problem, capture_window_s) if plan.kind != "reel-in" else problem
    case = DisturbedCase(flown) if disturbed else DisturbedCase(
        flown.with_overrides({"disturbances": {}, "navigation.source": "truth"}))
    wrapped = case.wrap(ctl)
    metrics, traj = fly_plan(plan, problem, wrapped, prepare=case.prepare, capture_window_s=capture_window_s,
                             progress=progress)
    times = np.array([c[0] for c in wrapped.commands])
    cmds = np.array([c[1] for c in wrapped.commands]).reshape(len(times), plan.robots, 3)
    dlv = np.array([c[1] for c in wrapped.delivered]).reshape(len(times), plan.robots, 3)
    # Δv actually delivered over the approach (the command is held for one control interval)
    dt_c = 1.0 / problem.sim.control_rate_hz
    before = times < plan.duration_s - 1e-9
    dv = (np.linalg.norm(dlv[before], axis=2) * dt_c).sum(axis=0) / problem.robots.mass_kg
    metrics = dict(metrics)
    metrics.update({
        "mode": mode,
        "disturbed": bool(disturbed and case.any),
        "seed": case.seed,
        "delta_v_m_s": dv.tolist(),
        "plan_delta_v_m_s": plan.delta_v_m_s().tolist(),
        "actuator_saturations": int(case.thrusters.saturations),
        "max_command_n": float(np.linalg.norm(cmds, axis=2).max()) if len(cmds) else 0.0,
        "initial_dispersion_reflected": int(case.applied.get("reflected", 0)),
        "navigation": case.source,
    })
    nav_metrics = getattr(case.sensor, "metrics", None)
    if nav_metrics is not None:  # the filter's relative error and σ at the planned capture time
        metrics.update(nav_metrics(at_s=plan.duration_s))
    te_t, te = _tracking(metrics, traj, mode, tracker, plan, problem, settings)
    return Flight(mode, metrics, traj, times, cmds, dlv, tracker if mode == "closed-loop" else None, te_t, te)


def _controller(controller, plan, problem, settings, tracker, t0: float = 0.0):
    """``(mode, controller, tracker)`` for ``fly``'s ``controller`` argument."""
    if controller == "mpc":
        if tracker is None:
            tracker = (Tracker(problem, plan, settings, t0=t0) if settings is not None
                       else Tracker(problem, plan, t0=t0))
        else:
            tracker.reset()
        return "closed-loop", tracker, tracker
    if controller == "open-loop":
        return "open-loop", open_loop(plan, t0=t0), tracker
    if callable(controller):
        return "custom", controller, tracker
    raise TetheroptError(f"fly: controller must be 'mpc', 'open-loop' or a callable (got {controller!r})")


def _tracking(metrics: dict, traj, mode: str, tracker, plan, problem, settings, t0: float = 0.0):
    """The tracking error against the tracker's reference (a fresh one for an open-loop flight) and,
    under the tracker, its statistics, added to ``metrics``; returns ``(times, error)``."""
    ref = tracker
    if ref is None:
        try:
            ref = Tracker(problem, plan, settings, t0=t0) if settings is not None else Tracker(problem, plan, t0=t0)
        except TetheroptError:
            ref = None
    te_t, te = (tracking_error(ref, traj) if ref is not None else (np.zeros(0), np.zeros((0, plan.robots))))
    if te.size:
        metrics["tracking_error_max_m"] = float(te.max())
        metrics["tracking_error_rms_m"] = float(np.sqrt(np.mean(te ** 2)))
    if mode == "closed-loop":
        for k, v in tracker.stats().items():
            metrics[f"mpc_{k}"] = v
    return te_t, te


class _Recorded:
    """A reel-in controller whose Commands are kept: ``(t, Command)`` per call."""

    def __init__(self, controller):
        self.controller, self.calls = controller, []

    def __call__(self, t, obs):
        cmd = self.controller(t, obs)
        self.calls.append((float(t), cmd))
        return cmd


def fly_reel_in(plan, problem, controller="mpc", *, start=None, settings=None, tracker=None, progress: bool = False,
                hold_s: float | None = None, disturbed: bool = True) -> Flight:
    """Fly a reel-in ``plan`` from ``start`` (a Simulator, a ``(trajectory, t_s)`` pair or a
    :class:`~tetheropt.plan.ReelInStart` read from a simulator; default: the plan's own start)
    under the tracker (``"mpc"``, with ``settings`` or the given ``tracker``), open loop
    (``"open-loop"``) or any ``controller(t, obs) -> Command``, through
    :func:`tetheropt.plan.verification.fly_plan`: ``flight.metrics`` has every key of
    :func:`tetheropt.plan.verification.verify_reel_in` plus ``mode``, ``disturbed``,
    ``sim_reel_tension_max_n`` (per robot, at its reel, the largest over the control instants),
    the tracking error against the tracker's reference and, under the tracker, its statistics
    (``mpc_*``); ``flight.commands`` the thrust commanded, ``flight.delivered`` the thrust the
    thrusters gave, ``flight.reel_rates`` (n, R) m/s.

    ``disturbed``: the thruster errors and the Gaussian navigation errors of
    ``problem.disturbances`` act as on an approach (the controller sees the robots through the
    errors, its thrust goes through the thrusters'); the initial dispersion and the ground
    navigation do not apply to a flight that starts wrapped about the target (an error)."""
    from ..plan.verification import REEL_IN_HOLD_S

    check_plan(plan, problem)
    t0 = float(plan.meta.get("start_time_s", 0.0))
    mode, ctl, tracker = _controller(controller, plan, problem, settings, tracker, t0=t0)
    case = DisturbedCase(problem) if disturbed else None
    if case is not None:
        d = case.disturbances
        if d.initial_position_sigma_m > 0 or d.initial_velocity_sigma_m_s > 0:
            raise TetheroptError("disturbances.initial_position_sigma_m: a reel-in starts from a wrapped state;"
                                 " the initial dispersion of an approach does not apply (set it to 0)")
        if case.source in ("ground", "ground+relative"):
            raise TetheroptError(f"navigation.source: a reel-in is flown on 'truth' or 'noise' navigation"
                                 f" (got {case.source!r}: the ground filter follows an approach from its start)")
    sensed = case.wrap(ctl) if case is not None and case.any else None
    rec = _Recorded(sensed if sensed is not None else ctl)
    tensions: list = []

    def observed(t, obs):
        tensions.append(np.asarray(obs.reel_tension, float).copy())
        return rec(t, obs)

    metrics, traj = fly_plan(plan, problem, observed, start=start, progress=progress,
                             hold_s=REEL_IN_HOLD_S if hold_s is None else float(hold_s))
    R = plan.robots
    times = np.array([c[0] for c in rec.calls])
    cmds = np.array([np.asarray(c[1].thrust, float) for c in rec.calls]).reshape(len(times), R, 3)
    rates = np.array([np.asarray(c[1].reel_rate, float) for c in rec.calls]).reshape(len(times), R)
    delivered = cmds
    if sensed is not None:  # what the controller asked for, before the thrusters' errors
        cmds = np.array([c[1] for c in sensed.commands]).reshape(len(times), R, 3)
    metrics = dict(metrics)
    metrics.update({"mode": mode, "disturbed": sensed is not None,
                    "max_command_n": float(np.linalg.norm(cmds, axis=2).max()) if len(cmds) else 0.0,
                    "sim_reel_tension_max_n": (np.max(tensions, axis=0).tolist() if tensions else [0.0] * R)})
    if sensed is not None:
        metrics["actuator_saturations"] = int(case.thrusters.saturations)
    te_t, te = _tracking(metrics, traj, mode, tracker, plan, problem, settings, t0=t0)
    return Flight(mode, metrics, traj, times, cmds, delivered, tracker if mode == "closed-loop" else None, te_t, te,
                  rates)
