"""Capture metrics of a trajectory (``tetheropt.assess``): a flat dict of numbers and flags.

**Captured** (physical definition): at a sample the target is *held* when

1. *enclosed*: the target's centre of mass lies inside the convex hull of the tether nodes and
   robots, with at least ``ENCLOSURE_MIN`` of its vertices inside that hull (the net surrounds
   the body, not just touches one face), and
2. *moving with it*: the mass-weighted mean velocity of the network differs from the target's
   by less than ``CO_MOTION_M_S``, and no robot is farther than ``TETHER_REACH`` arm lengths
   from the target's centre.

``captured`` is true when the target is held over the whole final ``HOLD_S`` seconds of the run;
``capture_time_s`` is the start of the last uninterrupted held interval (NaN if not captured).
``enclosure`` is the share of the target's vertices inside the network's hull (the quality
measure of the net-capture literature: 1 = fully wrapped).
"""

from __future__ import annotations

import numpy as np
from scipy.spatial import ConvexHull, QhullError

from .trajectory import Trajectory

ENCLOSURE_MIN = 0.5
CO_MOTION_M_S = 0.5
TETHER_REACH = 1.5
HOLD_S = 0.5


def _quat_matrices(q: np.ndarray) -> np.ndarray:
    w, x, y, z = q[:, 0], q[:, 1], q[:, 2], q[:, 3]
    return np.stack([
        np.stack([1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)], -1),
        np.stack([2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)], -1),
        np.stack([2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)], -1)], -2)


def enclosure_series(traj: Trajectory) -> tuple[np.ndarray, np.ndarray]:
    """(T,) share of target vertices inside the network's convex hull, (T,) CoM inside it."""
    T = traj.t.size
    share = np.zeros(T)
    com_in = np.zeros(T, bool)
    if traj.target_vertices.size == 0 or traj.node_pos.shape[1] < 4:
        return share, com_in
    R = _quat_matrices(traj.target_quat)
    for k in range(T):
        pts = traj.node_pos[k]
        try:
            hull = ConvexHull(pts)
        except QhullError:  # flat net: encloses nothing
            continue
        eq = hull.equations  # a·x + b <= 0 inside
        tol = 1e-9
        verts = traj.target_pos[k] + traj.target_vertices @ R[k].T
        inside = np.all(verts @ eq[:, :3].T + eq[:, 3] <= tol, axis=1)
        share[k] = inside.mean()
        com_in[k] = bool(np.all(eq[:, :3] @ traj.target_pos[k] + eq[:, 3] <= tol))
    return share, com_in


def held_series(traj: Trajectory, arm_length_m: float) -> tuple[np.ndarray, np.ndarray]:
    """(T,) held flags by the definition above, and (T,) relative speed network − target."""
    share, com_in = enclosure_series(traj)
    m = traj.node_mass
    v_net = np.einsum("n,tnk->tk", m, traj.node_vel) / m.sum()
    rel = np.linalg.norm(v_net - traj.target_vel, axis=1)
    reach = np.linalg.norm(traj.robot_pos - traj.target_pos[:, None, :], axis=2).max(axis=1)
    held = com_in & (share >= ENCLOSURE_MIN) & (rel < CO_MOTION_M_S) & (reach < TETHER_REACH * arm_length_m
                                                                         + _target_radius(traj))
    return held, rel


def _target_radius(traj: Trajectory) -> float:
    return float(np.linalg.norm(traj.target_vertices, axis=1).max()) if traj.target_vertices.size else 0.0


def assess(traj: Trajectory) -> dict:
    """Capture metrics (module docstring) of ``traj``; a flat dict of floats, ints and bools."""
    arm = float(traj.problem.get("tether", {}).get("arm_length_m", 2.0))
    held, rel = held_series(traj, arm)
    share, _ = enclosure_series(traj)
    t = traj.t
    hold_from = t[-1] - HOLD_S
    final = t >= hold_from
    captured = bool(t[-1] >= HOLD_S and held[final].all())
    capture_time = float("nan")
    if captured:
        k = len(held) - 1
        while k > 0 and held[k - 1]:
            k -= 1
        capture_time = float(t[k])
    max_tension = float(traj.peak_tension.max(initial=0.0))
    E = traj.total_energy()
    e_scale = max(abs(E[0]), np.abs(traj.energy["work_thrust"]).max(initial=0.0), 1e-12)
    spin = np.rad2deg(np.linalg.norm(traj.target_omega[-1]))
    release = sum(1 for e in traj.events if e["kind"] == "release")
    grips = sum(1 for e in traj.events if e["kind"] == "grip")
    return {
        "status": traj.status,
        "captured": captured,
        "capture_time_s": capture_time,
        "enclosure": float(share[-1]),
        "max_enclosure": float(share.max(initial=0.0)),
        "robots_gripping": int(traj.grip[-1].sum()) if traj.grip.size else 0,
        "grip_events": grips,
        "grip_releases": release,
        "relative_speed_m_s": float(rel[-1]),
        "max_tension_n": max_tension,
        "breaking_load_n": float(traj.breaking_load_n),
        "tension_margin": float(traj.breaking_load_n / max_tension) if max_tension > 0 else float("inf"),
        "max_penetration_m": float(traj.peak_penetration.max(initial=0.0)),
        "peak_contact_force_n": float(traj.peak_contact_force.max(initial=0.0)),
        "target_final_speed_m_s": float(np.linalg.norm(traj.target_vel[-1])),
        "target_final_spin_deg_s": float(spin),
        "energy_balance_error": float(np.abs(traj.energy_residual()).max() / e_scale),
        "energy_dissipated_j": float(sum(traj.energy[k][-1] for k in traj.energy if k.startswith("dissipated"))),
        "duration_s": float(t[-1]),
        "wall_time_s": float(traj.wall_time_s),
        "realtime_factor": float(t[-1] / traj.wall_time_s) if traj.wall_time_s > 0 else float("nan"),
    }
