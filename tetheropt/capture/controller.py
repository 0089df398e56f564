"""The active capture controller: clutches absorb the impact, reels cinch, grippers dock.

An ordinary controller (``controller(t, observation) -> Command``): it reads only what each robot
senses (its reel's tension and deployed length, its contact and grip) and a clock, and commands
each robot's reel rate, clutch setting and gripper. ``simulate(problem)`` flies it when
``capture.mode = "active"``; pass it to ``simulate(problem, controller)`` or wrap it like any
other controller.

Phases (``[capture]`` keys):

1. **Flight.** Reels locked (clutch at ``reels.clutch_tension_n``), grippers armed; from the
   impact on they are armed only as in 4 and 5.
2. **Pass.** From the first impact any robot senses (a reel tension above
   ``contact_tension_n`` or a touch), for ``pass_time_s`` every clutch slips at
   ``pass_clutch_n``: the hub is stopped by the target's front, the robots fly on past its sides,
   paying out tether, so that the arms end up wrapped around the target with the robots behind it.
3. **Brake.** Then the clutches brake the robots: each robot's motion relative to the target is
   absorbed as clutch heat T·Δl along its arm (½ m v² = T Δl: a 3 kg robot at 15 m/s needs
   1.7 m of tether at 200 N). ``brake = "energy"``: each robot sets its clutch, every control
   step, to stop within ``brake_store_share`` of the tether left on its reel,
   T = m v² / (2 η s) (v its speed over the target's surface, s its stored length), between
   ``pass_clutch_n`` and ``brake_clutch_n``; ``brake = "fixed"``: ``brake_clutch_n``.
4. **Cinch.** A robot whose arm paid out nothing for ``settle_s`` has stopped; its reel pulls it
   in at ``cinch_rate_m_s`` (at most ``reels.max_rate_m_s``, against at most
   ``reels.max_tension_n``) onto the target, where its gripper closes on the slow touch: the
   gripper is armed only while the robot moves slower than ``dock_speed_m_s`` over the target's
   surface (a faster catch would load the mount beyond its strength). Its
   clutch is now set to ``hold_clutch_n``, below the gripper's strength, so that its own arm
   cannot tear the grip off as it closes.
5. **Hold.** A gripping robot keeps that clutch setting and reels in while its arm carries less
   than ``hold_tension_n``, keeping the net taut.

``dock = "thrust"`` replaces the cinch of 4 (``tetheropt.capture.dock``): a stopped robot that
does not grip flies onto the point of the surface nearest it on its thrust (a saturated PD law on
the offset to that point and the velocity of the surface there), its clutch arresting swings that
pull its arm taut, its reel taking up slack; a robot whose grip tears off docks again. The
gripping robots reel in (5) only once every robot grips, so that the docking ones have the tether
they need. Under a stiff contact a reeled-in robot swinging about its wrap point rebounds off the
surface too fast to grip; the thrust takes that swing out. With ``despin_speed_m_s`` > 0 the
gripping robots thrust against the target's turn (``tetheropt.capture.dock.despin_thrust``): an
off-centre impact leaves the target and net turning at tens of deg/s (the net's momentum times
the aim offset), faster than a docking robot's thrust can follow a face, and a held target is
brought to rest.
"""

from __future__ import annotations

import numpy as np

from ..problem import Problem
from ..sim.simulator import Command, Observation
from .dock import despin_thrust, dock_thrust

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
        thrust = np.zeros((R, 3))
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
            speed = surface_speed(obs)
            braking = ph == self.BRAKE
            if c.brake == "energy":  # T = m v² / (2 η s): stop within a share η of the tether left
                store = np.maximum(obs.stored_length, 1e-3)
                need = self.problem.robots.mass_kg * speed**2 / (2.0 * c.brake_store_share * store)
                clutch[braking] = np.clip(need, c.pass_clutch_n, c.brake_clutch_n)[braking]
            else:
                clutch[braking] = c.brake_clutch_n
            clutch[(ph == self.CINCH) | (ph == self.HOLD)] = c.hold_clutch_n
            rate[ph == self.CINCH] = c.cinch_rate_m_s
            slack = (ph == self.HOLD) & (obs.reel_tension < c.hold_tension_n)
            if c.dock == "thrust" and not gripping.all():
                slack[:] = False  # docking robots need the tether: the net is drawn taut once all grip
            rate[slack] = c.cinch_rate_m_s
            # grippers armed while cinching only once the robot is slow over the surface: a faster
            # catch would load the mount beyond its strength
            slow = speed < c.dock_speed_m_s
            grip = np.where((ph == self.HOLD) | ((ph == self.CINCH) & slow), 1, 0)
            if c.dock == "thrust":
                docking = ph == self.CINCH
                thrust, d_rate, d_clutch = dock_thrust(self.problem, obs, docking, speed)
                rate[docking], clutch[docking] = d_rate[docking], d_clutch[docking]
                thrust += despin_thrust(self.problem, obs, gripping)  # the gripping ones slow the turn
        else:
            grip = np.ones(R, np.int64)
        return Command(thrust=thrust, reel_rate=rate, grip=grip, clutch=clutch)


def surface_speed(obs: Observation) -> np.ndarray:
    """(R,) m/s, each robot's speed relative to the target's point it is at: v − (v_t + ω × r)."""
    from ..sim.kernels import quat_to_matrix

    Rm = np.zeros((3, 3))
    quat_to_matrix(np.asarray(obs.target_quat, float), Rm)
    w = Rm @ obs.target_omega  # relative to LVLH, LVLH axes
    r = obs.robot_pos - obs.target_pos
    return np.linalg.norm(obs.robot_vel - obs.target_vel - np.cross(w, r), axis=1)


def controller_for(problem: Problem):
    """The controller a problem flies by itself: the capture controller when
    ``capture.mode = "active"``, else None (no commands)."""
    return CaptureController(problem) if problem.capture.mode == "active" else None
