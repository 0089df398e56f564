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
from ..problem import Problem
from ..sim import kernels as K
from ..sim.gjk import point_query
from ..sim.model import REEL_MERGE_RATIO
from ..sim.simulator import Simulator

__all__ = ["docked", "surface_point", "surface_path"]

PATH_SAMPLES = 400  # chord samples per arm path
SURFACE_TOLERANCE_M = 0.01  # a grip point farther than this from the target's surface is refused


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


def docked(problem: Problem, grip_points, hub_point=None) -> Simulator:
    """A simulator whose network is docked on the target at rest with it (module docstring).

    ``grip_points`` (R, 3) m: each robot's contact point on the target's surface, body frame
    (refused farther than 1 cm from it); ``hub_point`` (3,): the junction's, default the surface
    point in the direction of the grip points' mean. Needs reels (they take up what the paths do
    not use) and grippers."""
    if problem.target.polyhedron is None:
        raise ProblemError("target.shape", "docking needs a target")
    if not problem.reels_on:
        raise ProblemError("reels.enabled", "docking needs reels: each arm's unused length is stowed on its reel")
    if not problem.robots.grip:
        raise ProblemError("robots.grip", "docking needs grippers")
    sim = Simulator(problem)
    m, s = sim.model, sim.state
    R = m.robot_nodes.size
    grips = np.asarray(grip_points, float)
    if grips.shape != (R, 3):
        raise ProblemError("grip_points", f"expected ({R}, 3) m, body frame (got shape {grips.shape})")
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

    body_mass = m.node_mass.copy()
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
        nominal = max(0, int(np.floor(D / l_nom)) - 1)  # elements of nominal length from the hub
        l_reel = D - nominal * l_nom  # the reel's element, in [l, 2 l)
        k = M - nominal - 1  # stowed entries 1..k of the arm
        if k < 0 or l_reel < REEL_MERGE_RATIO * l_nom:
            raise TetheroptError(f"docked: robot {r}'s arm cannot span its {D:.3g} m path from the junction"
                                 f" (the arm holds {M * l_nom:.3g} m)")
        nodes, edges = m.arm_nodes[r], m.arm_edges[r]
        stored0 = problem.reels.stored_length_m
        deployed0 = float(np.sum(m.rest_length0[edges[m.reel_k0[r]:M]]))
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
        if stored0 + deployed0 - D < 0.0:
            raise TetheroptError(f"docked: robot {r}'s path is {D:.3g} m, more than its arm and reel hold"
                                 f" ({deployed0 + stored0:.3g} m)")
        s.reel_k[r] = k
        s.arm_length[r] = D
        s.reel_stored[r] = stored0 + deployed0 - D
        s.grip_on[r] = 1
        s.grip_anchor[r] = centre_b
        s.grip_normal[r] = n
    for node in np.flatnonzero(host >= 0):
        body_mass[host[node]] += body_mass[node]
        body_mass[node] = 0.0
    s.body_mass[:] = body_mass
    s.inv_mass[:] = np.divide(1.0, body_mass, out=np.zeros_like(body_mass), where=body_mass > 0)
    s.node_host[:] = host
    s.rest[:] = rest
    s.scratch["stiff"][:] = m.EA / rest
    s.scratch["reel_book"][:, 5] = 0.0
    return sim
