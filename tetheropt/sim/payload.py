"""A rigid payload held by the robots' tethers (``[payload]``; docs/servicing.md, "Payload placement").

The payload is a solid box. The simulator carries it as a stiff pseudo-rigid truss of 9 point
masses: the 8 corners (1/24 of the mass each) and the centre (2/3), which have exactly the solid
box's mass, centre of mass and inertia tensor (a corner's share m/24 at (±a/2, ±b/2, ±c/2) gives
I_xx = 8 (m/24)((b/2)² + (c/2)²) = m (b² + c²)/12). They are joined by 36 bars (12 edges, 12 face
diagonals, 4 body diagonals, 8 spokes) that carry compression as well as tension. Each robot's arm
ends at an attachment node on the payload's surface, held to every truss node by a bar.

The pose (centre, attitude) is the best rigid fit of the truss nodes to their reference
positions (Kabsch), in the target's body frame.
"""

from __future__ import annotations

import itertools
import math

import numpy as np

from ..errors import ProblemError

# the truss's highest mode is kept this factor below the tether's (its stable step above the tether's)
TRUSS_FREQUENCY_RATIO = 1.0 / 3.0
TRUSS_DAMPING_RATIO = 0.3  # modal damping ratio of the truss's highest mode (stiffness-proportional)


def truss(size_m) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(reference points (9, 3) in the payload frame: 8 corners then the centre, mass fractions (9,),
    bars (36, 2) int): every pair of corners (edges, face and body diagonals) and the 8 spokes."""
    a = 0.5 * np.asarray(size_m, float)
    corners = np.array([[sx, sy, sz] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)], float) * a
    ref = np.vstack([corners, np.zeros(3)])
    frac = np.array([1.0 / 24.0] * 8 + [2.0 / 3.0])
    bars = [(i, j) for i, j in itertools.combinations(range(8), 2)] + [(i, 8) for i in range(8)]
    return ref, frac, np.array(bars, np.int64)


def box_inertia(mass_kg: float, size_m) -> np.ndarray:
    """The solid box's inertia about its centre, payload axes (kg m²)."""
    a, b, c = map(float, size_m)
    return mass_kg / 12.0 * np.diag([b * b + c * c, a * a + c * c, a * a + b * b])


def attachment_points(problem) -> np.ndarray:
    """(R, 3) m, payload frame: where each robot's arm ends (``payload.attachments_m``; default for 4
    robots: the four edges along z at ``attach_height`` of the height, corners ordered as the
    robots around the face: (+,+), (−,+), (−,−), (+,−))."""
    pl = problem.payload
    R = problem.robots.count
    if pl.attachments_m is not None:
        pts = np.asarray(pl.attachments_m, float)
    else:
        if R != 4:
            raise ProblemError("payload.attachments_m", f"required for {R} robots (the default is one per edge along z,"
                                                        " for 4 robots)")
        a, b, c = 0.5 * np.asarray(pl.size_m, float)
        z = -c + 2.0 * c * pl.attach_height
        pts = np.array([[a, b, z], [-a, b, z], [-a, -b, z], [a, -b, z]])
    if pts.shape != (R, 3):
        raise ProblemError("payload.attachments_m", f"one point per robot: expected {R} (got {len(pts)})")
    return pts


def _quat_to_matrix(q) -> np.ndarray:
    w, x, y, z = np.asarray(q, float) / np.linalg.norm(q)
    return np.array([[1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
                     [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
                     [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)]])


def matrix_to_quat(R: np.ndarray) -> np.ndarray:
    """Scalar-first unit quaternion of a rotation matrix (Shepperd's method), w ≥ 0."""
    t = np.trace(R)
    if t > 0:
        s = 2.0 * math.sqrt(1.0 + t)
        q = np.array([0.25 * s, (R[2, 1] - R[1, 2]) / s, (R[0, 2] - R[2, 0]) / s, (R[1, 0] - R[0, 1]) / s])
    else:
        i = int(np.argmax(np.diag(R)))
        j, k = (i + 1) % 3, (i + 2) % 3
        s = 2.0 * math.sqrt(1.0 + R[i, i] - R[j, j] - R[k, k])
        q = np.zeros(4)
        q[0] = (R[k, j] - R[j, k]) / s
        q[1 + i] = 0.25 * s
        q[1 + j] = (R[j, i] + R[i, j]) / s
        q[1 + k] = (R[k, i] + R[i, k]) / s
    q /= np.linalg.norm(q)
    return q if q[0] >= 0 else -q


def kabsch(points: np.ndarray, ref: np.ndarray, weights: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Best rigid fit x ≈ c + R r of ``points`` (n, 3) to ``ref`` (n, 3) with ``weights`` (the masses:
    c is then the centre of mass); returns (c, R)."""
    w = weights / weights.sum()
    c = w @ points
    r0 = w @ ref
    H = (ref - r0).T @ ((points - c) * w[:, None])
    U, _, Vt = np.linalg.svd(H)
    d = np.sign(np.linalg.det(Vt.T @ U.T))
    R = Vt.T @ np.diag([1.0, 1.0, d]) @ U.T
    return c - R @ r0, R


def _faces(poly):
    """(normals, offsets) of the target's faces in its body frame (centred on the centre of mass)."""
    n = np.asarray(poly.face_normals, float)
    return n, np.asarray(poly.face_offsets, float) - n @ np.asarray(poly.centroid, float)


def _face_of(poly, point_b, key):
    """(face index, normal, signed distance) of the face nearest the body-frame point."""
    from ..problem import SURFACE_TOLERANCE_M

    n, h = _faces(poly)
    g = n @ np.asarray(point_b, float) - h
    f = int(np.argmax(g))
    if abs(g[f]) > SURFACE_TOLERANCE_M:
        raise ProblemError(key, f"{np.round(point_b, 4).tolist()} m is {g[f]:+.3g} m off the target's surface"
                                f" (at most {SURFACE_TOLERANCE_M} m)")
    return f, n[f], g[f]


def goal_pose(problem) -> tuple[np.ndarray, np.ndarray]:
    """(centre (3,), rotation payload -> target body (3, 3)) of the goal: the bottom face's centre on
    the spot at the corners' rounding, z along the face's outward normal, x the projection of the
    target's x (y on a face normal to x) onto the face, turned by ``goal_yaw_deg`` about the normal.
    Refuses a spot off the target's surface, or one where the payload's footprint leaves the face."""
    pl, poly = problem.payload, problem.target.polyhedron
    if poly is None:
        raise ProblemError("target.shape", "a payload is placed on a target")
    f, n, g = _face_of(poly, pl.goal_point_m, "payload.goal_point_m")
    spot = np.asarray(pl.goal_point_m, float) - g * n
    ref = np.array([1.0, 0.0, 0.0]) if abs(n[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
    x = ref - ref.dot(n) * n
    x /= np.linalg.norm(x)
    y = np.cross(n, x)
    psi = math.radians(pl.goal_yaw_deg)
    x, y = math.cos(psi) * x + math.sin(psi) * y, -math.sin(psi) * x + math.cos(psi) * y
    R = np.stack([x, y, n], axis=1)
    a, b, c = 0.5 * np.asarray(pl.size_m, float)
    fn, fh = _faces(poly)
    for sx, sy in ((1, 1), (-1, 1), (-1, -1), (1, -1)):
        q = spot + R @ np.array([sx * a, sy * b, 0.0])
        over = fn @ q - fh
        over[f] = 0.0
        if over.max() > 1e-9:
            raise ProblemError("payload.goal_point_m", f"the payload's {2 * a:g} × {2 * b:g} m footprint at"
                                                       f" {np.round(spot, 4).tolist()} m (yaw {pl.goal_yaw_deg:g}°)"
                                                       f" leaves the target's face by {over.max():.3g} m")
    return spot + (c + pl.corner_radius_m) * n, R


def initial_pose(problem) -> tuple[np.ndarray, np.ndarray]:
    """(centre, rotation payload -> target body) at the start: ``payload.position_m`` (unset: 2 cm
    above the goal) and ``payload.attitude_quat`` (unset: the goal's)."""
    pl = problem.payload
    c_goal, R_goal = goal_pose(problem)
    R = R_goal if pl.attitude_quat is None else _quat_to_matrix(pl.attitude_quat)
    c = c_goal + 0.02 * R_goal[:, 2] if pl.position_m is None else np.asarray(pl.position_m, float)
    return c, R


def tension_bounds(problem) -> tuple[float, float]:
    """(T_min, T_max) N of the placement: ``payload.min_tension_n`` and min(stall, grip strength,
    breaking load) / ``payload.tension_margin``."""
    pl = problem.payload
    t_max = min(problem.reels.max_tension_n, problem.robots.grip_strength_n,
                problem.tether.breaking_load_n) / pl.tension_margin
    return float(pl.min_tension_n), float(t_max)


def hold_force_n(problem) -> float:
    """The pull (N) the arms must be able to give to hold the payload: its mass times the largest
    acceleration the placement may demand (``payload.max_accel_m_s2``) plus the centripetal
    acceleration of the goal about the target's spin, |ω|² r."""
    pl = problem.payload
    c_goal, _ = goal_pose(problem)
    w = np.linalg.norm(problem.target.angular_velocity_rad_s)
    return float(pl.mass_kg * (pl.max_accel_m_s2 + w * w * np.linalg.norm(c_goal)))


def check_payload(problem) -> None:
    """Load-time checks of ``[payload]`` (raised as ``payload.key: reason``)."""
    pl = problem.payload
    if pl.enabled != (problem.tether.topology == "payload"):
        raise ProblemError("payload.enabled" if not pl.enabled else "tether.topology",
                           "a payload is held by the topology 'payload' (each robot's arm ends on it): set"
                           " payload.enabled = true and tether.topology = \"payload\" together")
    if problem.target.polyhedron is None:
        raise ProblemError("target.shape", "a payload is placed on a target")
    attachment_points(problem)
    goal_pose(problem)
    if pl.grip_points_m is not None:
        from ..problem import check_surface_points

        check_surface_points(problem, "payload.grip_points_m", pl.grip_points_m)
    need = hold_force_n(problem)
    can = problem.robots.count * problem.reels.max_tension_n
    if need > can:
        raise ProblemError("payload.mass_kg", f"a {pl.mass_kg:g} kg payload needs {need:.4g} N to be held"
                                              f" (mass × (payload.max_accel_m_s2 + |ω|² r)), more than"
                                              f" {problem.robots.count} reels stall at ({can:.4g} N)")


def pose_lvlh(model, pos: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(centre (3,), quaternion (4,) payload -> LVLH) of the payload from its truss nodes' positions
    ``pos[model.payload_nodes]`` (Kabsch, mass-weighted: the centre is the centre of mass)."""
    pn = model.payload_nodes
    c, R = kabsch(pos[pn], model.payload_ref, model.node_mass[pn])
    return c, matrix_to_quat(R)


def to_body(target_pos, target_quat, pos_lvlh, quat_lvlh) -> tuple[np.ndarray, np.ndarray]:
    """A payload pose (LVLH) in the target's body frame: (centre, rotation payload -> body (3, 3))."""
    Rt = _quat_to_matrix(target_quat)
    return Rt.T @ (np.asarray(pos_lvlh) - np.asarray(target_pos)), Rt.T @ _quat_to_matrix(quat_lvlh)


def place_network(model, state, centre_b, R_b, robot_b=None) -> None:
    """Put the payload at (``centre_b``, ``R_b``) in the target's body frame, at rest with the target,
    and each arm straight from its attachment: to ``robot_b[r]`` (body frame; the deployed rest
    lengths are kept) or, unset, outward along the attachment's direction in the payload's xy-plane
    at the arm's deployed length. Stowed nodes sit at their robot."""
    from .kernels import quat_to_matrix
    from .model import P_N

    Rt = np.zeros((3, 3))
    quat_to_matrix(state.target_quat, Rt)
    n_mean = model.prm[P_N]
    w_rel = Rt @ (state.target_omega - n_mean * Rt[2, :])

    def world(p_b):
        x = state.target_pos + Rt @ p_b
        return x, state.target_vel + np.cross(w_rel, x - state.target_pos)

    for q, node in enumerate(model.payload_nodes):
        state.pos[node], state.vel[node] = world(centre_b + R_b @ model.payload_ref[q])
    for r in range(model.robot_nodes.size):
        M = int(model.arm_count[r])
        nodes, edges = model.arm_nodes[r], model.arm_edges[r]
        end_b = centre_b + R_b @ model.payload_attach_ref[r]
        lengths = [state.rest[edges[q]] for q in range(M)]
        deployed = float(sum(x for x in lengths if np.isfinite(x)))
        if robot_b is None:
            u = R_b @ (model.payload_attach_ref[r] * [1.0, 1.0, 0.0])
            u /= np.linalg.norm(u)
            rb = end_b + deployed * u
        else:
            rb = np.asarray(robot_b[r], float)
        u = (rb - end_b) / np.linalg.norm(rb - end_b)
        x_b = end_b.copy()
        state.pos[nodes[M]], state.vel[nodes[M]] = world(x_b)
        for q in range(M - 1, -1, -1):
            if np.isfinite(lengths[q]) and q > 0:
                x_b = x_b + lengths[q] * u
                state.pos[nodes[q]], state.vel[nodes[q]] = world(x_b)
            else:
                state.pos[nodes[q]], state.vel[nodes[q]] = world(rb)
