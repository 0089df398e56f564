"""A network docked on the target: every robot gripping at a given surface point, each arm laid
over the surface from the junction to its robot, at rest with the target (the state servicing
starts from, and the set-up of the servicing tests).

An arm's path is the central projection of the chord junction → grip point onto the surface
offset by the tether's radius (on each face plane the projection of a line is a line, so over a
polyhedron the path is straight on every face and bends at the edges it crosses). Its deployed
length is the path's length: the reel holds the rest, so every arm lies on the surface with zero
strain.
"""

from __future__ import annotations

import numpy as np

from ..errors import ProblemError, TetheroptError
from ..problem import SURFACE_TOLERANCE_M, Problem
from ..sim import kernels as K
from ..sim.gjk import point_query
from ..sim.model import REEL_MERGE_RATIO
from ..sim.simulator import Simulator

__all__ = ["arm_split", "docked", "gripping_simulator", "stow", "surface_path", "surface_point"]

PATH_SAMPLES = 400  # chord samples per arm path


def surface_point(model, point_b: np.ndarray, key: str) -> tuple[np.ndarray, np.ndarray]:
    """(surface point, outward normal) of the target nearest ``point_b`` (body frame); refuses a
    point farther than ``SURFACE_TOLERANCE_M`` from the surface (``key`` names it in the error)."""
    p = np.asarray(point_b, float)
    d, nx, ny, nz, cx, cy, cz = point_query(p[0], p[1], p[2], model.verts, model.face_n, model.face_h,
                                            np.zeros(5, np.int64))
    off = d - model.prm[K.P_EDGE_R]
    if abs(off) > SURFACE_TOLERANCE_M:
        raise ProblemError(key, f"{np.round(p, 4).tolist()} m is {off:+.3g} m off the target's surface"
                                f" (at most {SURFACE_TOLERANCE_M} m)")
    n = np.array([nx, ny, nz])
    return np.array([cx, cy, cz]) + model.prm[K.P_EDGE_R] * n, n


def surface_path(model, a_b: np.ndarray, b_b: np.ndarray, offset_m: float) -> np.ndarray:
    """(PATH_SAMPLES, 3) body-frame polyline from a to b over the target's face planes moved out by
    ``offset_m``: each chord point projected along its ray from the centre of mass."""
    s = np.linspace(0.0, 1.0, PATH_SAMPLES)[:, None]
    chord = (1.0 - s) * a_b + s * b_b
    u = chord / np.linalg.norm(chord, axis=1, keepdims=True)
    nu = u @ model.face_n.T  # (S, F)
    h = model.face_h + model.prm[K.P_EDGE_R] + offset_m
    with np.errstate(divide="ignore"):
        t = np.where(nu > 1e-12, h[None, :] / nu, np.inf).min(axis=1)
    return u * t[:, None]


def _arc(path: np.ndarray) -> np.ndarray:
    return np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(path, axis=0), axis=1))])


def gripping_simulator(problem: Problem, grip_points, what: str) -> tuple[Simulator, np.ndarray]:
    """A simulator of ``problem`` and the (R, 3) grip points of its robots, checked for shape
    (``what`` names the set-up in errors): the start of every docked set-up."""
    if not problem.reels_on:
        raise ProblemError("reels.enabled", f"{what} needs reels: each arm's unused length is stowed on its reel")
    sim = Simulator(problem)
    R = sim.model.robot_nodes.size
    grips = np.asarray(grip_points, float)
    if grips.shape != (R, 3):
        raise ProblemError("grip_points", f"expected ({R}, 3) m, body frame (got shape {grips.shape})")
    return sim, grips


def arm_split(problem: Problem, model, r: int, length_m: float, what: str) -> tuple[int, float, float]:
    """How robot ``r``'s arm deploys ``length_m`` from its reel: (k, the reel element's rest length,
    the tether left on the reel). Entries 1..k of ``model.arm_nodes[r]`` are stowed, the reel's
    element (from the robot to the first free node) is in [1, 2) nominal lengths, the rest nominal."""
    l_nom = float(model.reel_nominal[r])
    M = int(model.arm_count[r])
    nominal = max(0, int(np.floor(length_m / l_nom)) - 1)  # elements of nominal length from the far end
    l_reel = length_m - nominal * l_nom
    k = M - nominal - 1
    if k < 0 or l_reel < REEL_MERGE_RATIO * l_nom:
        raise TetheroptError(f"{what}: robot {r}'s arm cannot span {length_m:.3g} m (the arm holds {M * l_nom:.3g} m)")
    deployed0 = float(np.sum(model.rest_length0[model.arm_edges[r][model.reel_k0[r]:M]]))
    stored = problem.reels.stored_length_m + deployed0 - length_m
    if stored < 0.0:
        raise TetheroptError(f"{what}: robot {r}'s arm would deploy {length_m:.3g} m, more than its arm and reel"
                             f" hold ({deployed0 + problem.reels.stored_length_m:.3g} m)")
    return k, l_reel, stored


def stow(sim: Simulator, host: np.ndarray) -> None:
    """Put the nodes with ``host`` ≥ 0 on their robots' reels: their mass rides with the robot."""
    m, s = sim.model, sim.state
    body_mass = m.node_mass.copy()
    for node in np.flatnonzero(host >= 0):
        body_mass[host[node]] += body_mass[node]
        body_mass[node] = 0.0
    s.body_mass[:] = body_mass
    s.inv_mass[:] = np.divide(1.0, body_mass, out=np.zeros_like(body_mass), where=body_mass > 0)
    s.node_host[:] = host
    s.scratch["stiff"][:] = m.EA / s.rest


def docked(problem: Problem, grip_points, hub_point=None) -> Simulator:
    """A simulator whose network is docked on the target at rest with it (module docstring).

    ``grip_points`` (R, 3) m: each robot's contact point on the target's surface, body frame
    (refused farther than 1 cm from it); ``hub_point`` (3,): the junction's, default the surface
    point in the direction of the grip points' mean. Needs reels (they take up what the paths do
    not use) and grippers."""
    if problem.target.polyhedron is None:
        raise ProblemError("target.shape", "docking needs a target")
    if not problem.robots.grip:
        raise ProblemError("robots.grip", "docking needs grippers")
    sim, grips = gripping_simulator(problem, grip_points, "docking")
    m, s = sim.model, sim.state
    R = m.robot_nodes.size
    if np.any(m.arm_count <= 0):
        raise ProblemError("tether.topology", "docking needs a tether with arms")
    tether_r = 0.5 * problem.tether.diameter_m
    surf = [surface_point(m, g, f"grip_points[{r}]") for r, g in enumerate(grips)]
    if hub_point is None:
        mean = grips.mean(axis=0)
        hub_b = surface_path(m, mean, mean, tether_r)[0]
    else:
        c, n = surface_point(m, hub_point, "hub_point")
        hub_b = c + tether_r * n
    Rm = np.zeros((3, 3))
    K.quat_to_matrix(s.target_quat, Rm)
    n_mean = m.prm[K.P_N]
    w_rel = Rm @ (s.target_omega - n_mean * Rm[2, :])  # relative to LVLH, LVLH axes

    def world(p_b):
        return s.target_pos + p_b @ Rm.T

    def rigid_vel(x):
        return s.target_vel + np.cross(w_rel, x - s.target_pos)

    host = np.full(m.node_count, -1, np.int64)
    rest = m.rest_length0.copy()
    for r in range(R):
        c, n = surf[r]
        centre_b = c + problem.robots.radius_m * n
        path = np.vstack([surface_path(m, hub_b, c, tether_r), centre_b])
        arc = _arc(path)
        D = float(arc[-1])
        l_nom = float(m.reel_nominal[r])
        M = int(m.arm_count[r])
        k, l_reel, stored = arm_split(problem, m, r, D, "docked")
        nodes, edges = m.arm_nodes[r], m.arm_edges[r]
        for q in range(M + 1):
            node = nodes[q]
            if q == 0:
                x_b = centre_b
            elif q <= k:
                x_b = centre_b
                if host[node] < 0:
                    host[node] = nodes[0]
            else:
                x_b = np.array([np.interp((M - q) * l_nom, arc, path[:, a]) for a in range(3)])
            x = world(x_b)
            s.pos[node] = x
            s.vel[node] = rigid_vel(x)
        for q in range(M):
            rest[edges[q]] = np.inf if q < k else (l_reel if q == k else l_nom)
        s.reel_k[r] = k
        s.arm_length[r] = D
        s.reel_stored[r] = stored
        s.grip_on[r] = 1
        s.grip_anchor[r] = centre_b
        s.grip_normal[r] = n
    s.rest[:] = rest
    stow(sim, host)
    s.scratch["reel_book"][:, 5] = 0.0
    return sim
