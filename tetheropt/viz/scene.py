"""What the pictures of a trajectory draw at one sample, in the frame that follows the target.

Positions are LVLH axes with the origin at the target's centre of mass at that instant, so a
view drawn from them follows the target. The target's polyhedron is turned by its attitude
(``tetheropt.orbit.quat_matrix``, body -> LVLH); the tether is one segment per element with the
element's tension; robots carry their grip state.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..orbit import quat_matrix
from ..sim.trajectory import Trajectory

AXIS_TITLES = ("x radial (m)", "y along-track (m)", "z cross-track (m)")
TARGET_FACE = "#9db4c8"
TARGET_EDGE = "#35506b"
ROBOT_FREE = "#1b7a2a"
ROBOT_GRIP = "#c2185b"
TENSION_COLORS = ((0.0, "#6b8fb3"), (0.35, "#f2c14e"), (0.7, "#e4572e"), (1.0, "#7a0a0a"))


def sample_indices(n_samples: int, frames: int | None) -> np.ndarray:
    """``frames`` sample indices spread evenly over ``n_samples`` (first and last included; all
    samples when ``frames`` is None or not smaller)."""
    if n_samples < 1:
        raise ValueError("the trajectory has no samples")
    if frames is None or frames >= n_samples:
        return np.arange(n_samples)
    if frames < 1:
        raise ValueError(f"frames must be >= 1 (got {frames})")
    if frames == 1:
        return np.array([0])
    return np.rint(np.linspace(0, n_samples - 1, frames)).astype(int)


def triangles(faces) -> np.ndarray:
    """(F3, 3) vertex indices: each polygonal face split into a fan of triangles."""
    tri = [(f[0], f[m], f[m + 1]) for f in faces for m in range(1, len(f) - 1)]
    return np.asarray(tri, int).reshape(-1, 3)


def target_vertices(traj: Trajectory, k) -> np.ndarray:
    """The polyhedron's vertices at sample(s) ``k`` relative to the target's centre, LVLH axes:
    ``(V, 3)`` for one sample, ``(K, V, 3)`` for an index array."""
    R = quat_matrix(traj.target_quat[k])
    return np.einsum("...ij,vj->...vi", R, np.asarray(traj.target_vertices, float))


def relative_nodes(traj: Trajectory, k) -> np.ndarray:
    """Node positions at sample(s) ``k`` relative to the target's centre, ``(..., N, 3)``."""
    return traj.node_pos[k] - traj.target_pos[k][..., None, :]


def half_width(traj: Trajectory, idx, margin: float = 1.08) -> float:
    """Half the side of a cube about the target's centre that holds the whole net and the target
    at every sample in ``idx``."""
    idx = np.atleast_1d(idx)
    net = np.abs(relative_nodes(traj, idx)).max(initial=0.0)
    body = float(np.linalg.norm(traj.target_vertices, axis=1).max(initial=0.0)) if traj.target_vertices.size else 0.0
    return margin * max(net, body, 0.5)


def face_outline(vertices: np.ndarray, faces) -> np.ndarray:
    """(L, 3) polyline through every face's boundary, NaN rows between faces."""
    rows = []
    for f in faces:
        rows.append(vertices[list(f) + [f[0]]])
        rows.append(np.full((1, 3), np.nan))
    return np.concatenate(rows) if rows else np.zeros((0, 3))


def segments(nodes: np.ndarray, edges: np.ndarray) -> np.ndarray:
    """(3E, 3) polyline of the tether: both ends of each element, then a NaN row."""
    e = np.asarray(edges, int).reshape(-1, 2)
    out = np.full((len(e), 3, 3), np.nan)
    out[:, 0] = nodes[e[:, 0]]
    out[:, 1] = nodes[e[:, 1]]
    return out.reshape(-1, 3)


def grip_state(traj: Trajectory, k: int) -> np.ndarray:
    """(R,) bool, robots whose gripper holds at sample ``k``."""
    if traj.grip.size == 0:
        return np.zeros(len(traj.robot_nodes), bool)
    return traj.grip[k].astype(bool)


@dataclass
class Scene:
    """Everything drawn at one sample (relative to the target's centre, LVLH axes)."""

    t: float
    vertices: np.ndarray   # (V, 3) target polyhedron
    nodes: np.ndarray      # (N, 3) tether nodes
    tension: np.ndarray    # (E,) N
    robots: np.ndarray     # (R, 3)
    gripping: np.ndarray   # (R,) bool


def scene(traj: Trajectory, k: int) -> Scene:
    nodes = relative_nodes(traj, k)
    verts = target_vertices(traj, k) if traj.target_vertices.size else np.zeros((0, 3))
    return Scene(t=float(traj.t[k]), vertices=verts, nodes=nodes, tension=np.asarray(traj.tension[k], float),
                 robots=nodes[traj.robot_nodes], gripping=grip_state(traj, k))


def largest_tension(tension: np.ndarray) -> float:
    """The largest element tension of one sample, N (0 below a millinewton: a slack net)."""
    top = float(np.max(tension, initial=0.0))
    return top if top >= 1e-3 else 0.0


def tension_range(traj: Trajectory, idx) -> float:
    """Top of the tension colour scale (N): the largest element tension at the drawn samples."""
    top = float(np.max(traj.tension[np.atleast_1d(idx)], initial=0.0)) if traj.tension.size else 0.0
    return top if top > 0 else 1.0
