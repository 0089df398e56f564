"""Payload placement (paper §5: "the rolling up of the tethers enables fine level position control of
a larger object"): the robots grip the target, each holding the payload ([payload]) by its arm, and
move it to its goal pose on the target's surface by their reel rates alone.

- :func:`payload_docked`: the start, every robot gripping at its surface point, the payload at a
  pose with each arm straight from its robot to its attachment point (the reel holds the rest).
- :class:`PlacementController`: flies a placement plan (``tetheropt.plan.place``) with reel rates
  as the only inputs: each control step a small QP (OSQP) for the rates that track the planned arm
  lengths, corrected by the measured pose error, within the rate bounds and the linearised
  tension bounds.
"""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp

from ..errors import ProblemError, TetheroptError
from ..problem import Problem
from ..sim import kernels as K
from ..sim.model import REEL_MERGE_RATIO
from ..sim.payload import goal_pose, initial_pose, place_network, tension_bounds, to_body
from ..sim.simulator import Command, Observation, Simulator
from .docked import surface_point

__all__ = ["PlacementController", "arm_geometry", "payload_docked"]


def payload_docked(problem: Problem, grip_points, centre_b=None, R_b=None, tension_n=0.0) -> Simulator:
    """A simulator with every robot gripping at ``grip_points`` (R, 3) m (target body frame, on the
    surface: refused farther than 1 cm), the payload at (``centre_b``, ``R_b``) (target body frame;
    default ``payload.position_m`` / ``attitude_quat``), at rest with the target, and each arm
    straight from its robot's centre to its attachment, pretensioned to ``tension_n`` (scalar or
    (R,)) N: each robot stands off its grip anchor by the mount's give T u / k_grip toward the
    payload (the mount then balances the arm), its arm's deployed rest length is the chord D over
    (1 + T/EA), the reel holding the rest."""
    if not problem.payload.enabled:
        raise ProblemError("payload.enabled", "no payload in this problem")
    if not problem.reels_on:
        raise ProblemError("reels.enabled", "placement needs reels")
    sim = Simulator(problem)
    m, s = sim.model, sim.state
    R = m.robot_nodes.size
    grips = np.asarray(grip_points, float)
    if grips.shape != (R, 3):
        raise ProblemError("grip_points", f"expected ({R}, 3) m, body frame (got shape {grips.shape})")
    c0, R0 = initial_pose(problem)
    centre_b = c0 if centre_b is None else np.asarray(centre_b, float)
    R_b = R0 if R_b is None else np.asarray(R_b, float)
    tension = np.broadcast_to(np.asarray(tension_n, float), (R,))
    robots_b = []
    for r in range(R):
        c, n = surface_point(m, grips[r], f"grip_points[{r}]")
        centre = c + problem.robots.radius_m * n
        s.grip_on[r] = 1
        s.grip_anchor[r] = centre
        s.grip_normal[r] = n
        u = centre_b + R_b @ m.payload_attach_ref[r] - centre
        u /= np.linalg.norm(u)
        if u @ n < 0.0 and tension[r] > 0.0:  # the mount is tension-only along the normal
            raise TetheroptError(f"payload_docked: robot {r}'s arm would press it into the surface")
        robots_b.append(centre + tension[r] / problem.robots.grip_stiffness_n_m * u)
    host = np.full(m.node_count, -1, np.int64)
    stored0 = problem.reels.stored_length_m if problem.reels_on else 0.0
    for r in range(R):
        M = int(m.arm_count[r])
        nodes, edges = m.arm_nodes[r], m.arm_edges[r]
        end_b = centre_b + R_b @ m.payload_attach_ref[r]
        D = float(np.linalg.norm(robots_b[r] - end_b))
        l_nom = float(m.reel_nominal[r])
        EA = float(m.EA[edges[0]])
        nominal = max(0, int(np.floor(D / l_nom)) - 1)
        l_reel = D - nominal * l_nom
        k = M - nominal - 1
        if k < 0 or l_reel < REEL_MERGE_RATIO * l_nom:
            raise TetheroptError(f"payload_docked: robot {r}'s arm cannot span {D:.3g} m (it holds {M * l_nom:.3g} m)")
        deployed0 = float(np.sum(m.rest_length0[edges[m.reel_k0[r]:M]]))
        if stored0 + deployed0 - D < 0.0:
            raise TetheroptError(f"payload_docked: robot {r}'s arm is {D:.3g} m, more than its arm and reel hold"
                                 f" ({deployed0 + stored0:.3g} m)")
        shrink = D - D / (1.0 + tension[r] / EA)
        for q in range(M):
            s.rest[edges[q]] = np.inf if q < k else ((l_reel - shrink) if q == k else l_nom)
        for q in range(1, k + 1):
            host[nodes[q]] = nodes[0]
        s.reel_k[r] = k
        s.arm_length[r] = D - shrink
        s.reel_stored[r] = stored0 + deployed0 - s.arm_length[r]
    # positions along each straight arm: place_network walks the arms at their rest lengths; the
    # strained elements are then stretched uniformly to span the chord
    place_network(m, s, centre_b, R_b, robot_b=np.array(robots_b))
    Rt = np.zeros((3, 3))
    K.quat_to_matrix(s.target_quat, Rt)
    for r in range(R):
        M = int(m.arm_count[r])
        nodes, edges = m.arm_nodes[r], m.arm_edges[r]
        k = int(s.reel_k[r])
        rb = s.target_pos + Rt @ robots_b[r]
        end = s.pos[nodes[M]]
        lengths = np.array([s.rest[edges[q]] for q in range(k, M)])
        frac = np.concatenate([[0.0], np.cumsum(lengths[::-1])]) / lengths.sum()  # from the end
        for i, q in enumerate(range(M, k - 1, -1)):
            s.pos[nodes[q]] = end + frac[i] * (rb - end)
        for q in range(0, k + 1):
            s.pos[nodes[q]] = rb
    body_mass = m.node_mass.copy()
    for node in np.flatnonzero(host >= 0):
        body_mass[host[node]] += body_mass[node]
        body_mass[node] = 0.0
    s.body_mass[:] = body_mass
    s.inv_mass[:] = np.divide(1.0, body_mass, out=np.zeros_like(body_mass), where=body_mass > 0)
    s.node_host[:] = host
    s.scratch["stiff"][:] = m.EA / s.rest
    s.scratch["reel_book"][:, 5] = 0.0
    return sim
