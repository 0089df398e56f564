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
from ..sim.payload import initial_pose, place_network, to_body
from ..sim.simulator import Command, Observation, Simulator
from .docked import arm_split, gripping_simulator, stow, surface_point

__all__ = ["PlacementController", "arm_geometry", "payload_docked"]


def payload_docked(problem: Problem, grip_points, centre_b=None, R_b=None, tension_n=0.0, target=None) -> Simulator:
    """A simulator with every robot gripping at ``grip_points`` (R, 3) m (target body frame, on the
    surface: refused farther than 1 cm), the payload at (``centre_b``, ``R_b``) (target body frame;
    default ``payload.position_m`` / ``attitude_quat``), at rest with the target, and each arm
    straight from its robot's centre to its attachment, pretensioned to ``tension_n`` (scalar or
    (R,)) N: each robot stands off its grip anchor by the mount's give T u / k_grip toward the
    payload (the mount then balances the arm), its arm's deployed rest length is the chord D over
    (1 + T/EA), the reel holding the rest. ``target``: a state (``SimState``) whose target motion
    (position, velocity, attitude, rate) and time the simulator takes (default the problem's)."""
    if not problem.payload.enabled:
        raise ProblemError("payload.enabled", "no payload in this problem")
    sim, grips = gripping_simulator(problem, grip_points, "placement")
    m, s = sim.model, sim.state
    if target is not None:
        for name in ("target_pos", "target_vel", "target_quat", "target_omega"):
            getattr(s, name)[:] = getattr(target, name)
        s.t = float(target.t)
    R = m.robot_nodes.size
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
    for r in range(R):
        M = int(m.arm_count[r])
        nodes, edges = m.arm_nodes[r], m.arm_edges[r]
        end_b = centre_b + R_b @ m.payload_attach_ref[r]
        D = float(np.linalg.norm(robots_b[r] - end_b))
        l_nom = float(m.reel_nominal[r])
        EA = float(m.EA[edges[0]])
        k, l_reel, stored = arm_split(problem, m, r, D, "payload_docked")
        shrink = D - D / (1.0 + tension[r] / EA)
        for q in range(M):
            s.rest[edges[q]] = np.inf if q < k else ((l_reel - shrink) if q == k else l_nom)
        for q in range(1, k + 1):
            host[nodes[q]] = nodes[0]
        s.reel_k[r] = k
        s.arm_length[r] = D - shrink
        s.reel_stored[r] = stored + shrink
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
    stow(sim, host)
    s.scratch["reel_book"][:, 5] = tension  # what the first observation senses at each reel
    return sim


def arm_geometry(problem: Problem) -> np.ndarray:
    """(R, 3) m, each arm's attachment point on the payload (payload frame)."""
    from ..sim.payload import attachment_points

    return attachment_points(problem)


def _pose_in_face(obs: Observation, origin, RF):
    """(centre, rotation payload -> face frame, robot centres) of an observation, in the face frame."""
    c, Rb = to_body(obs.target_pos, obs.target_quat, obs.payload_pos, obs.payload_quat)
    Rt = np.zeros((3, 3))
    K.quat_to_matrix(obs.target_quat, Rt)
    anchors_b = (obs.robot_pos - obs.target_pos) @ Rt
    return RF.T @ (c - origin), RF.T @ Rb, (anchors_b - origin) @ RF


class PlacementController:
    """Flies a placement plan (``tetheropt.plan.place``) with the reel rates as the only inputs.

    Each control step (``sim.control_rate_hz``), in the goal's face frame:

    - the target pose: the plan's at the next step (after the plan's end: the goal);
    - each arm's target rest length: its chord from the robot's measured centre to the target pose's
      attachment, plus ``gain`` × (that chord − the chord at the measured pose) (pose feedback
      through the arm lengths), less the stretch of the target tension: T ℓ/EA for the cord and
      (T − T_measured)/k_grip for the grip mount, which gives way under the change (the target
      tension is the plan's; after its end the balanced hold tension, ``hold_tension_n`` on
      average with no net pull along the face and no yaw torque at the goal);
    - a QP (OSQP) for the reel rates w: min Σ (l_r − w_r Δt − l*_r)² + ρ Σ s_r² subject to
      |w_r| ≤ ``reels.max_rate_m_s`` and the linearised tension after the step,
      T_r + k_r (ℓ̇_r + w_r) Δt, within [T_min, T_max] (softened by s_r ≥ 0: a slack arm must be
      taken up, not refused), k_r = 1/(ℓ/EA + 1/k_grip) the arm's stiffness with its mount.
    """

    def __init__(self, problem: Problem, plan, gain: float = 0.3, hold_tension_n: float = 2.0,
                 slack_weight: float = 1.0, time_constant_s: float = 0.3, tension_gain: float = 0.2,
                 tension_floor_n: float = 1.0):
        import osqp  # noqa: F401  (a dependency; imported here so that the module loads without it)

        if plan.kind != "placement":
            raise TetheroptError(f"PlacementController: a placement plan is needed (got kind {plan.kind!r})")
        self.problem, self.plan = problem, plan
        m = plan.meta
        self.origin, self.RF = np.asarray(m["face_origin_b"]), np.asarray(m["face_R_b"])
        self.attach = np.asarray(m["attachments_m"])
        self.t0 = float(m["start_time_s"])
        self.T_nodes = np.asarray(m["tension_nodes_n"])
        self.t_min, self.t_max = m["tension_bounds_n"]
        self.vmax = problem.reels.max_rate_m_s
        self.EA = problem.tether.E_pa * problem.tether.area_m2
        self.k_grip = problem.robots.grip_stiffness_n_m
        self.dt = 1.0 / problem.sim.control_rate_hz
        self.gain, self.hold, self.rho = gain, hold_tension_n, slack_weight
        self.time_constant = time_constant_s
        self.tension_gain = tension_gain
        self.floor = tension_floor_n
        self.goal = np.asarray(m["goal_f"])
        self._prev = None  # (t, chords) of the last call
        self.log = []  # (t, target rest lengths, commanded rates, QP status)

    def planned(self, tau: float):
        """(centre, rotation, tensions) of the plan at plan time ``tau`` (the goal and the hold tension
        after its end)."""
        from ..plan.place import rotation_zyx

        p = self.plan
        if tau >= p.t[-1]:
            x = self.goal
            return x[:3], rotation_zyx(*x[3:6]), None
        x = np.array([np.interp(tau, p.t, p.x[:, i]) for i in range(6)])
        T = np.array([np.interp(tau, p.t, self.T_nodes[:, r]) for r in range(self.T_nodes.shape[1])])
        return x[:3], rotation_zyx(*x[3:6]), T

    def chords(self, centre, R, anchors):
        d = anchors - (centre + self.attach @ R.T)
        return np.linalg.norm(d, axis=1), d

    def hold_tensions(self, centre, R, anchors) -> np.ndarray:
        """Tensions near ``hold_tension_n`` with no net force along the face and no torque about its
        normal at the pose: the least-squares T nearest the mean hold tension on that balance."""
        ell, d = self.chords(centre, R, anchors)
        u = d / ell[:, None]
        arm = self.attach @ R.T
        A = np.vstack([u[:, 0], u[:, 1], np.cross(arm, u)[:, 2]])
        T0 = np.full(len(ell), self.hold)
        T = T0 - A.T @ np.linalg.solve(A @ A.T, A @ T0)
        return np.clip(T, self.t_min, self.t_max)

    def __call__(self, t: float, obs: Observation) -> Command:
        import osqp

        R_ = obs.robot_pos.shape[0]
        tau = t - self.t0
        c_m, R_m, anchors = _pose_in_face(obs, self.origin, self.RF)
        c_p, R_p, T_p = self.planned(tau)
        c_n, R_n, _ = self.planned(tau + self.dt)
        ell_p, _ = self.chords(c_p, R_p, anchors)
        ell_n, _ = self.chords(c_n, R_n, anchors)
        ell_m, _ = self.chords(c_m, R_m, anchors)
        if T_p is None:
            T_p = self.hold_tensions(c_p, R_p, anchors)
        T_p = np.maximum(T_p, self.floor)
        T_meas = np.asarray(obs.reel_tension, float)
        # the arm's stiffness over a control step: the cord's (the robot, 3 kg on its mount, hardly
        # moves within it); statically the mount gives way too, k_s = 1/(ℓ/EA + 1/k_grip)
        k = self.EA / ell_m
        k_s = 1.0 / (ell_m / self.EA + 1.0 / self.k_grip)
        # tension feedback: an arm below its target tension is shortened by part of the difference
        # over its static stiffness
        target = (ell_p + self.gain * (ell_p - ell_m) - T_p * ell_p / self.EA
                  - self.tension_gain * (T_p - T_meas) / k_s)
        rest = np.asarray(obs.arm_length, float)
        # the plan's own rate (feedforward) and the length error taken out over time_constant_s
        w_des = (ell_p - ell_n) / self.dt + (rest - target) / self.time_constant
        ell_dot = np.zeros(R_) if self._prev is None else (ell_m - self._prev[1]) / max(t - self._prev[0], 1e-9)
        self._prev = (t, ell_m)
        dt = self.dt
        P = sp.diags(np.concatenate([np.full(R_, 2.0), np.full(R_, 2 * self.rho)])).tocsc()
        q = np.concatenate([-2.0 * w_des, np.zeros(R_)])
        I = sp.eye(R_)
        A = sp.vstack([sp.hstack([I, 0 * I]), sp.hstack([0 * I, I]), sp.hstack([sp.diags(k * dt), I]),
                       sp.hstack([sp.diags(k * dt), -I])]).tocsc()
        base = T_meas + k * ell_dot * dt
        lo = np.concatenate([np.full(R_, -self.vmax), np.zeros(R_), max(self.t_min, self.floor) - base,
                             np.full(R_, -np.inf)])
        hi = np.concatenate([np.full(R_, self.vmax), np.full(R_, np.inf), np.full(R_, np.inf), self.t_max - base])
        qp = osqp.OSQP()
        qp.setup(P, q, A, lo, hi, verbose=False, eps_abs=1e-8, eps_rel=1e-8, polishing=True)
        res = qp.solve(raise_error=False)
        ok = res.x is not None and np.all(np.isfinite(res.x[:R_]))
        w = np.clip(np.asarray(res.x[:R_]) if ok else w_des, -self.vmax, self.vmax)
        self.log.append((t, target.copy(), w.copy(), res.info.status))
        return Command(np.zeros((R_, 3)), reel_rate=w)
