"""Slip recovery: a robot whose grip tears off is caught by its tether and flown back onto the target.

The paper's Section 5: a robot that slips "will dangle from a tether and can then simply proceed to
swing and grapple onto the surface again". :class:`SlipRecovery` is an ordinary controller
(``controller(t, observation) -> Command``) wrapped around a base controller (None: hold). It
reads only what each robot senses (its grip, the anchor it held, its reel's tension and deployed
length, its own motion and the target's pose) and, per robot:

1. **Notices the slip.** ``obs.grip`` goes 1 → 0 while its gripper was commanded armed: the grip
   tore off (an opening the base commanded is no slip). The anchor it held (``obs.grip_anchor``,
   target body frame) becomes its goal.
2. **Arrest.** Reel locked; the clutch set to stop the robot within ``arrest_length_m`` of tether,
   T = m v² / (2 d) (v its speed over the target's surface, d at most ``arrest_store_share`` of
   the tether left on the reel), between ``min_clutch_n`` and ``max_clutch_n``: the arm between it
   and the hub catches it and takes the motion along the arm as clutch heat. The motion across the
   arm (the swing about the hub) the clutch cannot take; the thrust brakes it (at most
   ``max_thrust_n``, against the velocity over the surface).
3. **Return**, once the arm paid out nothing for ``settle_s``: a saturated PD law
   F = m (ω² e + 2 ζ ω ė), |F| ≤ ``max_thrust_n``, on the robot's position relative to a point
   fixed in the target (so in its rotating frame: e and ė relative to that point's position and
   velocity, the goal converted from the body frame at each call). The point is the lost anchor
   pressed ``press_m`` into its face while the robot is over that face, else a waypoint around
   the edge (``clearance_m`` off the face it is over, ``lookahead_m`` toward the anchor's face).
   The clutch keeps the law of 2, except that a robot slower than ``payout_speed_m_s`` has it at
   ``payout_tension_n``, below the thrust, so that it draws out the tether it needs (the hub moves
   when the arm goes slack: the other arms pull it toward themselves). With mechanism "both", the
   reel takes up slack: it reels in while the arm carries less than the clutch setting and is
   longer than it was at the anchor (+ ``slack_m``).
4. **Grip.** While recovering, the gripper is armed only when the robot moves slower than
   ``dock_speed_m_s`` over the surface and is within ``goal_radius_m`` of its anchor (None:
   anywhere; after ``goal_timeout_s`` anywhere): it closes on the slow touch. Gripping again
   (``obs.grip`` back to 1), the robot is the base controller's again.

``mechanism`` selects the return: "both" (thrust and reel, the default), "thrust" (reel locked
after the arrest) or "reel" (no thrust: the reel pulls the robot in at ``reel_rate_m_s`` against
``hold_clutch_n`` until it lands and grips wherever it lands). docs/servicing.md gives the
measured comparison behind the default.

``phase`` (R,) holds each robot's phase (``HOLD``, ``ARREST``, ``RETURN``; ``phase_names`` as
words), ``recovery_time`` (R,) s each robot's last recovery (from the slip noticed to the grip
sensed; NaN: none finished), ``recoveries`` one dict per finished recovery (robot, lost_t,
grip_t, duration_s), ``goal`` (R, 3) the anchor each robot last returned to and ``anchor`` (R, 3)
the last it held (body frame).
"""

from __future__ import annotations

from typing import Callable

import numpy as np

from ..problem import Problem
from ..sim.kernels import quat_to_matrix
from ..sim.simulator import Command, Observation
from .controller import surface_speed

__all__ = ["SlipRecovery", "MECHANISMS"]

MECHANISMS = ("both", "thrust", "reel")


def _defaults(problem: Problem) -> dict:
    c, rb = problem.capture, problem.robots
    return dict(
        max_thrust_n=rb.max_thrust_n,  # the recovery's thrust limit (at most robots.max_thrust_n)
        hold_tension_n=c.hold_tension_n,  # hold: a gripping robot reels in below this tension ...
        hold_clutch_n=c.hold_clutch_n,  # ... its clutch below the grip strength
        arrest_length_m=0.3,  # the clutch stops a slipped robot within this much tether
        arrest_store_share=0.7,  # ... at most this share of the tether left on its reel
        min_clutch_n=5.0,  # the clutch's floor while recovering (above the thrust: it cannot draw tether)
        max_clutch_n=c.hold_clutch_n,  # and its ceiling (the arm pulls the hub, which the other arms hold)
        settle_s=c.settle_s,  # an arm that paid out nothing this long has caught its robot
        omega_rad_s=3.0,  # the PD law's natural frequency ...
        zeta=1.0,  # ... and damping ratio
        press_m=0.03,  # the goal lies this far inside the anchor's face (so that the robot touches)
        clearance_m=0.3,  # the waypoint around an edge: this far off the face the robot is over ...
        lookahead_m=0.3,  # ... and this far along it toward the anchor's face
        reel_rate_m_s=c.cinch_rate_m_s,  # reel-in rate (hold, slack take-up, "reel")
        slack_m=0.02,  # the reel leaves the arm this much longer than it was at the anchor
        payout_speed_m_s=0.2,  # a returning robot slower than this over the surface ...
        payout_tension_n=0.5,  # ... has its clutch here, below the thrust: it draws out the tether it needs
        dock_speed_m_s=1.0,  # a recovering robot's gripper is armed only slower than this ...
        goal_radius_m=0.25,  # ... and within this of its anchor (None: anywhere)
        goal_timeout_s=15.0,  # after this long, anywhere
        mechanism="both",
    )


class SlipRecovery:
    """The controller of the module docstring (paper Section 5: a slipped robot dangles from its
    tether, swings back and grapples onto the surface again).

    ``base(t, obs)`` -> Command or thrust array, or None: hold (each gripping robot reels in while
    its arm carries less than ``hold_tension_n``, clutch at ``hold_clutch_n``, gripper armed). A
    field the base leaves None keeps what was last sent. Keyword parameters: the keys of
    ``_defaults`` (commented there; defaults from ``[capture]`` and ``[robots]`` where one exists);
    an unknown key is refused, as is ``max_thrust_n`` above ``robots.max_thrust_n``."""

    HOLD, ARREST, RETURN = range(3)
    PHASE_NAMES = ("hold", "arrest", "return")

    def __init__(self, problem: Problem, base: Callable | None = None, **params):
        if not problem.reels_on:
            raise ValueError("slip recovery: the robots have no reels (reels.enabled is false)")
        rb = problem.robots
        prm = _defaults(problem)
        unknown = set(params) - set(prm)
        if unknown:
            raise TypeError(f"SlipRecovery: unknown parameter(s) {sorted(unknown)} (known: {sorted(prm)})")
        prm.update(params)
        if prm["mechanism"] not in MECHANISMS:
            raise ValueError(f"SlipRecovery: mechanism must be one of {MECHANISMS} (got {prm['mechanism']!r})")
        if prm["max_thrust_n"] > rb.max_thrust_n:
            raise ValueError(f"SlipRecovery: max_thrust_n {prm['max_thrust_n']} exceeds robots.max_thrust_n"
                             f" {rb.max_thrust_n}")
        self.problem, self.base, self.params = problem, base, prm
        R = rb.count
        self.phase = np.full(R, self.HOLD)
        self.recovery_time = np.full(R, np.nan)
        self.recoveries: list[dict] = []
        self.goal = np.full((R, 3), np.nan)  # body frame: the anchor each recovering robot returns to
        self.goal_arm = np.full(R, np.nan)  # its arm's deployed length while it gripped there
        self._lost_t = np.full(R, np.nan)
        self.anchor = np.full((R, 3), np.nan)  # body frame: the last anchor each robot sensed gripping
        self._arm = np.full(R, np.nan)
        self._grip_prev: np.ndarray | None = None
        self._payout_t = np.zeros(R)
        self._arm_prev: np.ndarray | None = None
        # what was last sent (the simulator's start values): a base's None field keeps it
        self._sent = {"reel_rate": np.zeros(R), "grip": np.ones(R, np.int64),
                      "clutch": np.full(R, problem.reels.clutch_tension_n)}

    @property
    def phase_names(self) -> list[str]:
        return [self.PHASE_NAMES[p] for p in self.phase]

    # --- the base: hold ------------------------------------------------------------------------
    def _hold(self, t: float, obs: Observation) -> Command:
        p, R = self.params, self.phase.size
        gripping = obs.grip > 0
        rate = np.where(gripping & (obs.reel_tension < p["hold_tension_n"]), p["reel_rate_m_s"], 0.0)
        clutch = np.full(R, float(p["hold_clutch_n"]))
        return Command(thrust=np.zeros((R, 3)), reel_rate=rate, grip=np.ones(R, np.int64), clutch=clutch)

    def _base(self, t: float, obs: Observation) -> dict:
        R = self.phase.size
        out = self.base(t, obs) if self.base is not None else self._hold(t, obs)
        if not isinstance(out, Command):
            out = Command(thrust=np.asarray(out, float))
        cmd = {"thrust": np.array(out.thrust, float, copy=True), "roll_to": out.roll_to, "detach": out.detach}
        for k in ("reel_rate", "grip", "clutch"):
            v = getattr(out, k)
            cmd[k] = np.array(v, copy=True) if v is not None else self._sent[k].copy()
        cmd["grip"] = (np.asarray(cmd["grip"]) != 0).astype(np.int64)
        cmd["reel_rate"] = np.asarray(cmd["reel_rate"], float).reshape(R)
        cmd["clutch"] = np.asarray(cmd["clutch"], float).reshape(R)
        return cmd

    # --- the controller ------------------------------------------------------------------------
    def __call__(self, t: float, obs: Observation) -> Command:
        grip = np.asarray(obs.grip) > 0
        if self._grip_prev is None:
            self._grip_prev = grip.copy()
            self._arm_prev = obs.arm_length.copy()
        # a slip: the grip sensed a call ago is gone while the gripper was armed
        slipped = self._grip_prev & ~grip & (self._sent["grip"] != 0) & (self.phase == self.HOLD)
        for r in np.flatnonzero(slipped):
            self.phase[r] = self.ARREST
            self._lost_t[r] = t
            self.goal[r] = self.anchor[r]
            self.goal_arm[r] = self._arm[r]
            self._payout_t[r] = t
        # regripped: the base takes over
        for r in np.flatnonzero(grip & (self.phase != self.HOLD)):
            dt = t - self._lost_t[r]
            self.recovery_time[r] = dt
            self.recoveries.append({"robot": int(r), "lost_t": float(self._lost_t[r]), "grip_t": float(t),
                                    "duration_s": float(dt)})
            self.phase[r] = self.HOLD
        anchor = np.asarray(obs.grip_anchor) if obs.grip_anchor is not None else np.full((grip.size, 3), np.nan)
        held = grip & np.all(np.isfinite(anchor), axis=1)
        self.anchor[held] = anchor[held]
        self._arm[grip] = obs.arm_length[grip]
        paying = obs.arm_length > self._arm_prev + 1e-9
        self._payout_t[paying] = t
        self._arm_prev = obs.arm_length.copy()
        self._grip_prev = grip.copy()

        cmd = self._base(t, obs)
        active = self.phase != self.HOLD
        if active.any():
            self._recover(t, obs, cmd, active)
        for k in ("reel_rate", "grip", "clutch"):
            self._sent[k] = cmd[k].copy()
        return Command(thrust=cmd["thrust"], reel_rate=cmd["reel_rate"], grip=cmd["grip"], clutch=cmd["clutch"],
                       roll_to=cmd["roll_to"], detach=cmd["detach"])

    def _recover(self, t: float, obs: Observation, cmd: dict, active: np.ndarray) -> None:
        p = self.params
        m = self.problem.robots.mass_kg
        speed = surface_speed(obs)
        settled = (self.phase == self.ARREST) & (t - self._payout_t >= p["settle_s"])
        self.phase[settled] = self.RETURN
        Rm = np.zeros((3, 3))
        quat_to_matrix(np.asarray(obs.target_quat, float), Rm)
        w = Rm @ np.asarray(obs.target_omega, float)  # relative to LVLH, LVLH axes
        for r in np.flatnonzero(active):
            near = True  # the gripper is armed near the goal only, until goal_timeout_s
            if (p["mechanism"] != "reel" and p["goal_radius_m"] is not None and np.all(np.isfinite(self.goal[r]))
                    and t - self._lost_t[r] < p["goal_timeout_s"]):
                xb = Rm.T @ (obs.robot_pos[r] - obs.target_pos)
                near = np.linalg.norm(xb - self.goal[r]) < p["goal_radius_m"]
            cmd["grip"][r] = 1 if speed[r] < p["dock_speed_m_s"] and near else 0
            cmd["thrust"][r] = 0.0
            # the clutch stops the robot within arrest_length_m of tether: T = m v² / (2 d)
            d = min(p["arrest_length_m"], p["arrest_store_share"] * max(obs.stored_length[r], 1e-3))
            brake = float(np.clip(m * speed[r] ** 2 / (2.0 * d), p["min_clutch_n"], p["max_clutch_n"]))
            cmd["clutch"][r] = brake
            if self.phase[r] == self.ARREST:  # reel locked
                cmd["reel_rate"][r] = 0.0
                if p["mechanism"] != "reel":  # and its thrust brakes its motion over the surface
                    x = obs.robot_pos[r]
                    v_rel = obs.robot_vel[r] - obs.target_vel - np.cross(w, x - obs.target_pos)
                    cmd["thrust"][r] = _saturate(-m * 2.0 * p["zeta"] * p["omega_rad_s"] * v_rel, p["max_thrust_n"])
                continue
            mech = p["mechanism"]
            if mech == "reel":  # the reel pulls it in against the hold clutch until it lands
                cmd["clutch"][r] = p["hold_clutch_n"]
                cmd["reel_rate"][r] = p["reel_rate_m_s"]
                continue
            g = self.goal[r]
            if not np.all(np.isfinite(g)):  # no anchor sensed: reel in
                cmd["clutch"][r] = p["hold_clutch_n"]
                cmd["reel_rate"][r] = p["reel_rate_m_s"]
                continue
            # the goal: the lost anchor pressed into the surface, or a waypoint around an edge
            gb = self._aim(Rm.T @ (obs.robot_pos[r] - obs.target_pos), g)
            x_g = obs.target_pos + Rm @ gb
            v_g = obs.target_vel + np.cross(w, x_g - obs.target_pos)
            e = x_g - obs.robot_pos[r]
            de = v_g - obs.robot_vel[r]
            om, z = p["omega_rad_s"], p["zeta"]
            cmd["thrust"][r] = _saturate(m * (om * om * e + 2.0 * z * om * de), p["max_thrust_n"])
            # "both": the reel takes up slack down to the arm it had at the anchor; a slow robot's
            # clutch lets its thrust draw out the tether it needs
            cmd["reel_rate"][r] = 0.0
            if mech != "both":
                continue
            if speed[r] < p["payout_speed_m_s"]:  # slow: the thrust may draw tether out through the clutch
                cmd["clutch"][r] = p["payout_tension_n"]
            if obs.reel_tension[r] < min(cmd["clutch"][r], p["min_clutch_n"]) and np.isfinite(self.goal_arm[r]):
                excess = obs.arm_length[r] - (self.goal_arm[r] + p["slack_m"])
                cmd["reel_rate"][r] = float(np.clip(2.0 * excess, 0.0, p["reel_rate_m_s"]))

    def _aim(self, x: np.ndarray, g: np.ndarray) -> np.ndarray:
        """Body-frame point the PD law steers to from the robot's centre x toward the anchor g: g
        pressed ``press_m`` into its face while the robot is over that face (the face plane it is
        farthest out of); else a waypoint ``clearance_m`` out of the face it is over and
        ``lookahead_m`` along that face out past the edge toward g's face, so that it goes around
        the edges, not into the target."""
        poly = self.problem.target.polyhedron
        if poly is None:
            return g
        p = self.params
        N, H = poly.face_normals, poly.face_offsets
        fg = int(np.argmax(N @ g - H))
        fr = int(np.argmax(N @ x - H))
        if fr == fg:
            return g - p["press_m"] * N[fg]
        n = N[fr]
        height = float(n @ x - H[fr])
        u = N[fg] - (N[fg] @ n) * n  # out past the edge toward the anchor's face
        if np.linalg.norm(u) < 1e-6:  # over the opposite face: along it toward the anchor
            u = (g - x) - ((g - x) @ n) * n
        return x + (p["clearance_m"] - height) * n + p["lookahead_m"] * u / max(float(np.linalg.norm(u)), 1e-12)


def _saturate(f: np.ndarray, limit: float) -> np.ndarray:
    n = float(np.linalg.norm(f))
    return f * (limit / n) if n > limit else f
