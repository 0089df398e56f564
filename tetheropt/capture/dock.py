"""Docking by thrust: a robot that has stopped after the brake flies onto the target's surface.

The capture controller's ``dock = "thrust"`` (``tetheropt.capture.CaptureController``). Per robot
that does not grip, from what it senses (its own motion, the target's pose and motion, its reel):

- **Thrust:** a saturated PD law F = m (a_g + ω² e + 2 ω ė), |F| ≤ ``robots.max_thrust_n``,
  toward the point of the target's surface nearest the robot (pressed ``dock_press_m`` into it):
  e the offset to that point, ė the velocity of that point (v_t + ω_t × r, a point fixed in the
  target) less the robot's, a_g its centripetal acceleration ω_t × (ω_t × r) fed forward
  (without it the law settles where m ω² e balances it: at 30 deg/s and 1 rad/s, 0.25 m off a
  face, hovering). The goal is the nearest point at every call, so the law asks for no co-rotation
  with a turning target far from it: it only closes the gap and matches the surface's motion
  where the robot lands (critically damped: it touches at a fraction of the approach speed).
- **Clutch:** set to stop the robot within ``dock_arrest_m`` of tether, T = m v² / (2 d) (v its speed
  over the surface), between twice the thrust (the thrust cannot draw tether out) and
  ``hold_clutch_n``: a swing that pulls the arm taut becomes clutch heat.
- **Reel:** takes up slack at ``cinch_rate_m_s`` while the arm carries less than
  ``dock_slack_tension_n`` (it never pulls the robot: a reeled-in swing speeds up), down to
  ``dock_min_arm_m``, so that the net stays open about the target (reeled to the reels' minimum
  it collapses onto the robots).
"""

from __future__ import annotations

import numpy as np

from ..problem import Problem
from ..sim.kernels import quat_to_matrix
from ..sim.simulator import Observation

__all__ = ["despin_thrust", "dock_thrust", "nearest_surface_point"]


def nearest_surface_point(problem: Problem, x_b: np.ndarray, iterations: int = 30) -> np.ndarray:
    """Body-frame point of the target's convex hull nearest the body-frame point ``x_b`` (Dykstra's
    alternating projections onto the face half-spaces n·x ≤ h; ``x_b`` itself when inside)."""
    poly = problem.target.polyhedron
    x = np.asarray(x_b, float).copy()
    if poly is None:
        return np.zeros(3)
    N, H = poly.face_normals, poly.face_offsets
    if np.all(N @ x <= H):
        return x
    inc = np.zeros((N.shape[0], 3))
    for _ in range(iterations):
        for f in range(N.shape[0]):
            y = x + inc[f]
            x = y - max(float(N[f] @ y - H[f]), 0.0) * N[f]
            inc[f] = y - x
    return x


def dock_thrust(problem: Problem, obs: Observation, which: np.ndarray, speed: np.ndarray):
    """(thrust (R, 3) N, reel rate (R,) m/s, clutch (R,) N) of the docking law (module docstring)
    for the robots ``which`` (R,) bool; ``speed`` (R,) their speeds over the target's surface.
    Rows of robots not in ``which`` are zero (thrust, rate) and NaN (clutch)."""
    c, rb = problem.capture, problem.robots
    R = which.size
    thrust, rate, clutch = np.zeros((R, 3)), np.zeros(R), np.full(R, np.nan)
    if not which.any():
        return thrust, rate, clutch
    m, om = rb.mass_kg, c.dock_omega_rad_s
    Rm = np.zeros((3, 3))
    quat_to_matrix(np.asarray(obs.target_quat, float), Rm)
    w = Rm @ np.asarray(obs.target_omega, float)  # relative to LVLH, LVLH axes
    floor = min(2.0 * rb.max_thrust_n, c.hold_clutch_n)
    for r in np.flatnonzero(which):
        x_b = Rm.T @ (obs.robot_pos[r] - obs.target_pos)
        near_b = nearest_surface_point(problem, x_b)
        out = x_b - near_b
        n = float(np.linalg.norm(out))
        goal_b = near_b - c.dock_press_m * (out / n if n > 1e-9 else np.zeros(3))
        x_g = obs.target_pos + Rm @ goal_b
        v_g = obs.target_vel + np.cross(w, x_g - obs.target_pos)
        a_g = np.cross(w, np.cross(w, x_g - obs.target_pos))  # the goal's centripetal acceleration
        f = m * (a_g + om * om * (x_g - obs.robot_pos[r]) + 2.0 * om * (v_g - obs.robot_vel[r]))
        fn = float(np.linalg.norm(f))
        thrust[r] = f * (rb.max_thrust_n / fn) if fn > rb.max_thrust_n else f
        clutch[r] = float(np.clip(m * speed[r] ** 2 / (2.0 * c.dock_arrest_m), floor, c.hold_clutch_n))
        slack = obs.reel_tension[r] < c.dock_slack_tension_n and obs.arm_length[r] > c.dock_min_arm_m
        rate[r] = c.cinch_rate_m_s if slack else 0.0
    return thrust, rate, clutch


def despin_thrust(problem: Problem, obs: Observation, which: np.ndarray) -> np.ndarray:
    """(R, 3) N: each gripping robot of ``which`` thrusts against the motion of its grip point,
    F = −F_max (ω × r) / max(|ω × r|, ``despin_speed_m_s``) (r from the target's centre of mass).
    The torque r × F about the centre has the component −F_max Σ ρ_i along ω (ρ_i the robot's
    distance from the spin axis): a braking torque on the target and everything that grips it.
    The robots still docking need it slower (a face turning at ω pulls a robot off it unless its
    thrust gives m ω² ρ), and a held target is brought to rest."""
    R = which.size
    thrust = np.zeros((R, 3))
    v0 = problem.capture.despin_speed_m_s
    if v0 <= 0.0 or not which.any():
        return thrust
    Rm = np.zeros((3, 3))
    quat_to_matrix(np.asarray(obs.target_quat, float), Rm)
    w = Rm @ np.asarray(obs.target_omega, float)  # relative to LVLH, LVLH axes
    v = np.cross(w, obs.robot_pos - obs.target_pos)  # (R, 3): the grip points' velocity from the turn
    speed = np.linalg.norm(v, axis=1)
    scale = problem.robots.max_thrust_n / np.maximum(speed, v0)
    thrust[which] = -(v * scale[:, None])[which]
    return thrust
