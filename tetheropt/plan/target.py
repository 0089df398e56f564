"""The uncontrolled target as the approach planner predicts it, and the direction of the approach.

The target's centre drifts under HCW (``orbit.hcw_stm``) and its drag (``tetheropt.aero``, held at
its value at t = 0: the target's speed relative to the air changes by parts in 1e5); its attitude
is the torque-free rigid body the simulator integrates (``orbit.torque_free_attitude``); all from
the problem's ``target`` section at t = 0. The approach direction is a fixed LVLH axis or vector, or ``"face"``: towards the
target face that faces the start point at the arrival time.
"""

from __future__ import annotations

import numpy as np

from ..errors import ProblemError
from ..aero import body_drag_acceleration
from ..orbit import hcw_matrices, hcw_stm, quat_matrix, torque_free_attitude
from ..symbolic import drag_constants, target_inertia

AXES = {"+x": (1, 0, 0), "-x": (-1, 0, 0), "+y": (0, 1, 0), "-y": (0, -1, 0), "+z": (0, 0, 1), "-z": (0, 0, -1)}


def arrival_time_nominal(problem) -> float:
    """The approach's arrival time: its duration, or the upper end of a free duration's range."""
    d = problem.approach.duration_s
    return float(d) if not isinstance(d, tuple) else float(d[1])


def target_attitude(problem, t):
    """The target's attitude (body -> LVLH, ``(..., 4)``) and inertial angular velocity (body
    axes, ``(..., 3)``) at times ``t``: the torque-free rigid body the simulator integrates
    (``orbit.torque_free_attitude``: Euler's equations, seen from the turning LVLH frame), from
    ``target.attitude_quat`` and ``target.angular_velocity_deg_s`` (relative to LVLH) at t = 0."""
    tg = problem.target
    return torque_free_attitude(tg.attitude_quat, tg.angular_velocity_rad_s, target_inertia(problem),
                                problem.orbit.mean_motion_rad_s, t)


def target_track(problem, t: np.ndarray, n: float) -> np.ndarray:
    """The uncontrolled target at times ``t``: ``(len(t), 13)`` position, velocity (HCW at mean
    motion ``n``, and the drag held at its initial value: the exact solution of the forced linear
    system, ``expm`` of its augmented matrix), attitude and inertial rate (:func:`target_attitude`),
    the model's layout."""
    r0 = np.concatenate([problem.target.position_m, problem.target.velocity_m_s]).astype(float)
    t = np.asarray(t, float)
    out = np.zeros((len(t), 13))
    drag = drag_constants(problem)
    a = np.array(body_drag_acceleration(r0[3:], drag["air_m_s"], drag["target"])) if drag else np.zeros(3)
    if np.any(a != 0.0):
        from scipy.linalg import expm

        A, B = hcw_matrices(n)
        M = np.zeros((7, 7))
        M[:6, :6], M[:6, 6] = A, B @ a
        for k, tk in enumerate(t):
            out[k, :6] = (expm(M * tk) @ np.r_[r0, 1.0])[:6]
    else:
        for k, tk in enumerate(t):
            out[k, :6] = hcw_stm(n, tk) @ r0
    out[:, 6:10], out[:, 10:13] = target_attitude(problem, t)
    return out


def approach_direction(problem) -> np.ndarray:
    """Unit approach direction (LVLH). ``"face"``: minus the outward normal of the target face that
    faces the start point at the arrival time, the attitude predicted by :func:`target_attitude`."""
    a = problem.approach
    d = a.direction
    if isinstance(d, str) and d != "face":
        return np.asarray(AXES[d], float)
    if d == "face":
        poly = problem.target.polyhedron
        if poly is None:
            raise ProblemError("approach.direction", "'face' needs a target shape (target.shape is 'none')")
        q = target_attitude(problem, arrival_time_nominal(problem))[0]
        normals = np.asarray(poly.face_normals, float) @ quat_matrix(q / np.linalg.norm(q)).T  # LVLH
        towards_start = np.asarray(a.start_position_m, float)
        towards_start /= max(np.linalg.norm(towards_start), 1e-12)
        best = normals[int(np.argmax(normals @ towards_start))]
        return -best / np.linalg.norm(best)
    v = np.asarray(d, float)
    return v / np.linalg.norm(v)


__all__ = ["AXES", "approach_direction", "arrival_time_nominal", "target_attitude", "target_track"]
