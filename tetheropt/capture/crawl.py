"""The crawl controller: flies a :class:`~tetheropt.plan.crawl.CrawlPlan` in the simulator, one
robot moving at a time, the others anchored (paper §5).

An ordinary controller ``(t, observation) -> Command``. Phases, event-driven:

1. **Tension.** The docked network lies on the surface with slack (each arm's stub from the
   surface up to its robot's centre): every gripping robot reels in at ``take_up_m_s`` with its
   clutch at ``tension_n``, so that each arm ends taut at that tension (the clutch pays out the
   rest). The first move starts once every arm carries ``TAUT_FRACTION`` of it (or after
   ``tension_timeout_s``).
2. **Move.** The plan's next robot rolls: its ``roll_to`` is the plan's surface point a short
   look-ahead along its path (``lookahead_s`` of plan time, at most ``max_lead_m`` ahead of where
   the robot is; over an edge's arc the first point past it), so that it follows the planned path
   around edges at the planned speed; its ``reel_rate`` is the planned rate plus
   ``gain·(tension_n − T)`` on its arm's tension T, its clutch at ``CLUTCH_FACTOR·tension_n`` (the
   arm never pulls harder, whatever the plan's length error). The move ends when the plan's time
   is up and the robot's anchor is within ``arrive_tol_m`` of the goal (it rolls on to the goal
   until then).
3. **Settle.** ``settle_s`` with every robot anchored, then the next move.

A moving robot whose grip is lost stops its move (the plan's clock waits, its gripper armed to
close again on the surface); nothing else starts meanwhile.

A robot not moving is anchored: gripper closed, no roll, its reel reeling in at
``gain·(tension_n − T)`` (at most ``take_up_m_s``) while its arm carries less than ``tension_n``,
never paying out, its clutch at ``capture.hold_clutch_n`` (below the grip strength: no arm can
tear a grip off).

The gain: the reel's length error reaches the tension through the arm's stiffness EA/L (an
anchored robot's shell is held by friction, so the arm is the compliance);
``gain = GAIN_FRACTION / (Δt_control · EA/L)`` puts the loop's discrete pole at
``1 − GAIN_FRACTION``. At 50 Hz that is slow (a 1 mm length error is ~100 N on a 0.7 m arm of the
1 mm cord): the clutch settings, not the gain, bound the tensions.
"""

from __future__ import annotations

import math

import numpy as np

from ..problem import Problem
from ..sim.simulator import Command, Observation

__all__ = ["CrawlController"]

GAIN_FRACTION = 0.3
CLUTCH_FACTOR = 1.5  # the moving robot's clutch: this × tension_n
TAUT_FRACTION = 0.8  # the tension phase ends once every arm carries this × tension_n


class CrawlController:
    """Flies ``plan`` (module docstring). ``replan``: each move is re-planned (``plan.crawl``, the
    plan's settings) from the observation at its start, so that it starts from where the hub and
    the robot are then. ``log``: one dict per move (robot, ``start_s``, ``arrive_s``; ``stats``
    of a re-plan); ``done``: every move flown and settled."""

    TENSION, MOVE, SETTLE, DONE = "tension", "move", "settle", "done"

    def __init__(self, problem: Problem, plan, *, tension_n: float | None = None, lookahead_s: float | None = None,
                 max_lead_m: float = 0.05, arrive_tol_m: float = 0.005, settle_s: float = 0.2,
                 take_up_m_s: float = 0.1, tension_timeout_s: float = 3.0, replan: bool = False):
        if not problem.reels_on:
            raise ValueError("crawl controller: the robots have no reels (reels.enabled is false)")
        self.problem = problem
        self.plan = plan
        self.moves = list(plan.moves)
        self.R = problem.robots.count
        self.tension_n = float(problem.capture.hold_tension_n if tension_n is None else tension_n)
        dt_c = 1.0 / problem.sim.control_rate_hz
        self.lookahead_s = dt_c if lookahead_s is None else float(lookahead_s)
        self.max_lead_m = float(max_lead_m)
        self.arrive_tol_m = float(arrive_tol_m)
        self.settle_s = float(settle_s)
        self.tension_timeout_s = float(tension_timeout_s)
        self.take_up_m_s = min(float(take_up_m_s), problem.reels.max_rate_m_s)
        tet = problem.tether
        self._EA = tet.E_pa * math.pi * (0.5 * tet.diameter_m) ** 2
        self._dt_c = dt_c
        self.replan = bool(replan)
        self._model = None
        self.phase = self.TENSION
        self.index = 0  # the move flown (or next)
        self._t_phase: float | None = None
        self.log: list[dict] = []

    @property
    def done(self) -> bool:
        return self.phase == self.DONE

    def _gain(self, arm_length: np.ndarray) -> np.ndarray:
        L = np.maximum(np.asarray(arm_length, float), 1e-3)
        return GAIN_FRACTION * L / (self._dt_c * self._EA)

    def _start(self, t: float, obs: Observation) -> None:
        if self.index >= len(self.moves):
            self.phase = self.DONE
            return
        self.phase = self.MOVE
        self._t_phase = t
        move = self.moves[self.index]
        entry = {"robot": move.robot, "start_s": t, "arrive_s": None}
        if self.replan:  # the move re-planned from where the network is now (its hub, the robot's anchor)
            from ..plan.crawl import crawl
            from ..sim.model import compile_model

            if self._model is None:
                self._model = compile_model(self.problem, check_dt=False)
            goals = np.full((self.R, 3), np.nan)
            goals[move.robot] = move.goal
            s = self.plan.settings
            new = crawl(self.problem, obs, goals, min_anchored=0, solver=s.get("solver"), model=self._model,
                        **{k: s[k] for k in ("intervals", "slack_m", "accel_m_s2") if k in s})
            if new.moves:
                self.moves[self.index] = new.moves[0]
                entry["stats"] = new.moves[0].stats
        self.log.append(entry)

    def __call__(self, t: float, obs: Observation) -> Command:
        R = self.R
        if self._t_phase is None:
            self._t_phase = t
        reels = self.problem.reels
        T = np.asarray(obs.reel_tension, float)
        gain = self._gain(obs.arm_length)
        gripping = np.asarray(obs.grip) > 0
        # anchored: reel in below the hold tension, never pay out
        rate = np.where(gripping, np.clip(gain * (self.tension_n - T), 0.0, self.take_up_m_s), 0.0)
        roll = np.full((R, 3), np.nan)
        clutch = np.full(R, self.problem.capture.hold_clutch_n)
        grip = np.ones(R, np.int64)

        if self.phase == self.TENSION:
            if np.all(T[gripping] >= TAUT_FRACTION * self.tension_n) or t - self._t_phase >= self.tension_timeout_s:
                self._start(t, obs)
            else:
                rate = np.where(gripping, self.take_up_m_s, 0.0)
                clutch[:] = self.tension_n
        elif self.phase == self.SETTLE and t - self._t_phase >= self.settle_s:
            self.index += 1
            self._start(t, obs)

        if self.phase == self.MOVE:
            move = self.moves[self.index]
            r = move.robot
            tau = t - self._t_phase
            a = np.asarray(obs.grip_anchor[r], float)
            goal_anchor = move.path_anchor[-1]
            arrived = (tau >= move.duration_s and np.all(np.isfinite(a))
                       and np.linalg.norm(a - goal_anchor) <= self.arrive_tol_m)
            if arrived:
                self.log[-1]["arrive_s"] = t
                self.phase, self._t_phase = self.SETTLE, t
            elif not gripping[r]:  # its grip lost: the move waits (its clock stopped), the gripper armed
                self._t_phase += self._dt_c
            else:
                s_robot = float(move.path_s[np.argmin(np.linalg.norm(move.path_anchor - a, axis=1))])
                s_plan = move.length_m if tau >= move.duration_s else move.s_at(tau + self.lookahead_s)
                s_cmd = min(s_plan, s_robot + self.max_lead_m)
                roll[r] = move.path_contact[-1] if s_cmd >= move.length_m else move.roll_target(s_cmd)
                rate[r] = np.clip(move.reel_rate_at(tau) + gain[r] * (self.tension_n - T[r]),
                                  -reels.max_rate_m_s, reels.max_rate_m_s)
                clutch[r] = CLUTCH_FACTOR * self.tension_n
        return Command(thrust=np.zeros((R, 3)), reel_rate=rate, grip=grip, clutch=clutch, roll_to=roll)
