"""The active capture controller: clutches absorb the impact, reels cinch, grippers dock.

An ordinary controller (``controller(t, observation) -> Command``): it reads only what each robot
senses (its reel's tension and deployed length, its contact and grip) and a clock, and commands
each robot's reel rate, clutch setting and gripper. ``simulate(problem)`` flies it when
``capture.mode = "active"``; pass it to ``simulate(problem, controller)`` or wrap it like any
other controller.

Phases (``[capture]`` keys):

1. **Flight.** Reels locked (clutch at ``reels.clutch_tension_n``), grippers armed.
2. **Pass.** From the first impact any robot senses (a reel tension above
   ``contact_tension_n`` or a touch), for ``pass_time_s`` every clutch slips at
   ``pass_clutch_n``: the hub is stopped by the target's front, the robots fly on past its sides,
   paying out tether, so that the arms end up wrapped around the target with the robots behind it.
3. **Brake.** Then the clutches slip at ``brake_clutch_n``: each robot's motion relative to the
   target is absorbed as clutch heat T·Δl along its arm (½ m v² = T Δl: a 3 kg robot at 15 m/s
   needs 1.7 m of tether at 200 N).
4. **Cinch.** A robot whose arm paid out nothing for ``settle_s`` has stopped; its reel pulls it
   in at ``cinch_rate_m_s`` (at most ``reels.max_rate_m_s``, against at most
   ``reels.max_tension_n``) onto the target, where its gripper closes on the slow touch.
5. **Hold.** A gripping robot's clutch is set to ``hold_clutch_n``, below the gripper's
   strength, so that no arm can tear it off; it reels in while its arm carries less than
   ``hold_tension_n``, keeping the net taut.
"""

from __future__ import annotations

import numpy as np

from .problem import Problem
from .sim.simulator import Command, Observation

__all__ = ["CaptureController", "controller_for"]


class CaptureController:
    """The phases of the module docstring, per robot; ``phase`` (R,) holds each robot's phase."""

    FLIGHT, PASS, BRAKE, CINCH, HOLD = range(5)

    def __init__(self, problem: Problem):
        if not problem.reels_on:
            raise ValueError("capture controller: the robots have no reels (reels.enabled is false)")
        self.problem = problem
        self.c = problem.capture
        R = problem.robots.count
        self.impact_t: float | None = None
        self.phase = np.full(R, self.FLIGHT)
        self._last_length: np.ndarray | None = None
        self._last_payout_t = np.zeros(R)

    def __call__(self, t: float, obs: Observation) -> Command:
        c, R = self.c, self.phase.size
        if self.impact_t is None and (obs.reel_tension.max() > c.contact_tension_n or obs.contact.any()):
            self.impact_t = t
        if self._last_length is None:
            self._last_length = obs.arm_length.copy()
        paying_out = obs.arm_length > self._last_length + 1e-9
        self._last_payout_t[paying_out] = t
        self._last_length = obs.arm_length.copy()
        clutch = np.full(R, self.problem.reels.clutch_tension_n)
        rate = np.zeros(R)
        if self.impact_t is not None:
            since = t - self.impact_t
            ph = self.phase
            ph[ph == self.FLIGHT] = self.PASS
            if since >= c.pass_time_s:
                ph[ph == self.PASS] = self.BRAKE
                settled = (ph == self.BRAKE) & (t - self._last_payout_t >= c.settle_s)
                ph[settled] = self.CINCH
            gripping = obs.grip > 0
            ph[gripping] = self.HOLD
            ph[(ph == self.HOLD) & ~gripping] = self.CINCH  # a grip lost: pull it back in
            clutch[ph == self.PASS] = c.pass_clutch_n
            clutch[(ph == self.BRAKE) | (ph == self.CINCH)] = c.brake_clutch_n
            clutch[ph == self.HOLD] = c.hold_clutch_n
            rate[ph == self.CINCH] = c.cinch_rate_m_s
            slack = (ph == self.HOLD) & (obs.reel_tension < c.hold_tension_n)
            rate[slack] = c.cinch_rate_m_s
        return Command(thrust=np.zeros((R, 3)), reel_rate=rate, grip=np.ones(R, np.int64), clutch=clutch)


def controller_for(problem: Problem):
    """The controller a problem flies by itself: the capture controller when
    ``capture.mode = "active"``, else None (no commands)."""
    return CaptureController(problem) if problem.capture.mode == "active" else None
