"""Placement of a payload by reel rates (paper §5; docs/servicing.md, "Payload placement").

The robots grip the target; each arm runs straight from its robot's centre (its reel) to an
attachment point of the payload. The payload is then a cable-driven parallel robot: its motion is
planned from its start pose to the goal pose on the target's face as an optimal control problem
(CasADi, IPOPT), whose controls are the arm tensions and whose reel rates are the rates of the
cable lengths.

Model (the face frame: origin at the goal spot, z along the face's outward normal, x along the
goal's yaw-0 axis; the target is taken as inertial over the placement):

- the payload a rigid body of mass m (the reduced mass m M/(m + M) with the target and the robots
  for its translation) and the box's inertia; attitude by yaw-pitch-roll angles, body rates ω;
- each arm straight and taut from its robot's centre a_r (fixed at its measured position) to its
  attachment x_r = p + R b_r, length ℓ_r = |a_r − x_r|, tension T_r along u_r = (a_r − x_r)/ℓ_r:
  m v̇ = Σ T_r u_r, I ω̇ + ω × I ω = Σ b_r × Rᵀ T_r u_r;
- the reel rate (positive reels in) is −ℓ̇_r = u_r · (v + R (ω × b_r)).

Constraints: T_min ≤ T_r ≤ T_max (``payload.min_tension_n``; min(stall, grip strength, breaking
load) / ``payload.tension_margin``), |ℓ̇_r| ≤ ``reels.max_rate_m_s``, |v̇| ≤ ``payload.max_accel_m_s2``,
every bottom corner above the face; at the end the goal pose (the bottom face on the face, the
goal's yaw, level), at rest but for a landing speed along the normal of at most
``LANDING_SPEED_M_S``. The normal motion is not free: the arms, running from the robots' centres
(a robot radius off the face) up to the payload's upper corners, always pull it toward the face,
so the plan is a controlled descent. Objective: the landing speed, smooth tensions, short time.
Trapezoidal collocation over ``intervals`` (tensions piecewise linear).
"""

from __future__ import annotations

import math
import time

import casadi as ca
import numpy as np

from ..errors import ProblemError, TetheroptError
from ..sim import kernels as K
from ..sim.payload import box_inertia, goal_pose, tension_bounds, to_body
from .result import Plan
from .solver import load_solver

__all__ = ["place", "PlacementStart", "face_frame", "euler_zyx", "rotation_zyx"]

LANDING_SPEED_M_S = 0.05  # the largest speed along the face's normal at touchdown
LANDING_TILT_RAD = math.radians(1.0)  # roll and pitch at touchdown, at most
LANDING_RATE_RAD_S = 0.05  # body rates at touchdown, at most
LANDING_DRIFT_M_S = 0.005  # speed along the face at touchdown, at most
INTERVALS = 40
STATE_NAMES = ["p.x", "p.y", "p.z", "roll", "pitch", "yaw", "v.x", "v.y", "v.z", "w.x", "w.y", "w.z"]


def rotation_zyx(roll, pitch, yaw, lib=np):
    """R = Rz(yaw) Ry(pitch) Rx(roll) (payload -> face frame), for numpy or casadi."""
    cr, sr, cp, sp, cy, sy = lib.cos(roll), lib.sin(roll), lib.cos(pitch), lib.sin(pitch), lib.cos(yaw), lib.sin(yaw)
    rows = [[cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr],
            [sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr],
            [-sp, cp * sr, cp * cr]]
    if lib is np:
        return np.array(rows, float)
    return ca.vertcat(*[ca.horzcat(*r) for r in rows])


def euler_zyx(R: np.ndarray) -> np.ndarray:
    """(roll, pitch, yaw) of R = Rz Ry Rx."""
    return np.array([math.atan2(R[2, 1], R[2, 2]), -math.asin(max(-1.0, min(1.0, R[2, 0]))),
                     math.atan2(R[1, 0], R[0, 0])])


def face_frame(problem) -> tuple[np.ndarray, np.ndarray]:
    """(origin, rotation face frame -> target body) of the goal's face frame: the goal spot, the
    goal's axes at yaw 0 (z the face's outward normal)."""
    c, R = goal_pose(problem)
    psi = math.radians(problem.payload.goal_yaw_deg)
    Rz = rotation_zyx(0.0, 0.0, psi)
    R0 = R @ Rz.T
    h = 0.5 * problem.payload.size_m[2] + problem.payload.corner_radius_m
    return c - h * R0[:, 2], R0


class PlacementStart:
    """Where a placement starts (target body frame): the payload's centre and attitude (payload ->
    body), its velocity relative to the target (body axes) and its rates relative to the target
    (payload axes), each robot's centre (its reel), the time."""

    def __init__(self, centre_b, R_b, anchors_b, vel_b=None, omega_b=None, t_s=0.0):
        self.centre_b = np.asarray(centre_b, float)
        self.R_b = np.asarray(R_b, float)
        self.anchors_b = np.asarray(anchors_b, float)
        self.vel_b = np.zeros(3) if vel_b is None else np.asarray(vel_b, float)
        self.omega_b = np.zeros(3) if omega_b is None else np.asarray(omega_b, float)
        self.t_s = float(t_s)

    @classmethod
    def from_simulator(cls, sim) -> "PlacementStart":
        obs = sim.observe()
        if obs.payload_pos is None:
            raise ProblemError("payload.enabled", "no payload in this problem")
        c, R = to_body(obs.target_pos, obs.target_quat, obs.payload_pos, obs.payload_quat)
        Rt = np.zeros((3, 3))
        K.quat_to_matrix(obs.target_quat, Rt)
        anchors = (obs.robot_pos - obs.target_pos) @ Rt
        m = sim.model
        pn = m.payload_nodes
        mass = m.node_mass[pn]
        w_t = Rt @ obs.target_omega  # the target's rate relative to LVLH, LVLH axes
        v_c = (mass / mass.sum()) @ obs.node_vel[pn]
        v_rel = v_c - obs.target_vel - np.cross(w_t, obs.payload_pos - obs.target_pos)
        # the payload's own rate from its nodes' angular momentum about its centre, L = I ω
        r = obs.node_pos[pn] - obs.payload_pos
        L = (mass[:, None] * np.cross(r, obs.node_vel[pn] - v_c)).sum(axis=0)
        inertia = (mass[:, None, None] * ((r * r).sum(axis=1)[:, None, None] * np.eye(3)
                                          - r[:, :, None] * r[:, None, :])).sum(axis=0)
        w_rel = np.linalg.solve(inertia, L) - w_t
        Rp = Rt @ R  # payload -> LVLH
        return cls(c, R, anchors, vel_b=Rt.T @ v_rel, omega_b=Rp.T @ w_rel, t_s=obs.t)


def _dynamics(problem, anchors_f, attach, mu, inertia):
    """casadi Functions f(x, T) -> ẋ, lengths(x) -> ℓ (R,), rates(x) -> −ℓ̇ (R,), accel(x, T) -> v̇."""
    x = ca.SX.sym("x", 12)
    T = ca.SX.sym("T", anchors_f.shape[0])
    p, ang, v, w = x[0:3], x[3:6], x[6:9], x[9:12]
    R = rotation_zyx(ang[0], ang[1], ang[2], ca)
    F = ca.SX.zeros(3)
    tau = ca.SX.zeros(3)
    lengths, rates = [], []
    for r in range(anchors_f.shape[0]):
        b = ca.DM(attach[r])
        xr = p + R @ b
        d = ca.DM(anchors_f[r]) - xr
        ell = ca.sqrt(ca.dot(d, d))
        u = d / ell
        lengths.append(ell)
        rates.append(ca.dot(u, v + R @ ca.cross(w, b)))
        F += T[r] * u
        tau += ca.cross(b, R.T @ (T[r] * u))
    I = ca.DM(inertia)
    wdot = ca.solve(I, tau - ca.cross(w, I @ w))
    cr, sr, cp, sp = ca.cos(ang[0]), ca.sin(ang[0]), ca.cos(ang[1]), ca.sin(ang[1])
    angdot = ca.vertcat(w[0] + sr * sp / cp * w[1] + cr * sp / cp * w[2], cr * w[1] - sr * w[2],
                        (sr * w[1] + cr * w[2]) / cp)
    acc = F / mu
    f = ca.Function("f", [x, T], [ca.vertcat(v, angdot, acc, wdot)])
    return (f, ca.Function("ell", [x], [ca.vertcat(*lengths)]), ca.Function("rate", [x], [ca.vertcat(*rates)]),
            ca.Function("acc", [x, T], [acc]))


def place(problem, state=None, goal=None, intervals: int = INTERVALS, solver=None) -> Plan:
    """Plan the payload's placement from ``state`` (a Simulator or a :class:`PlacementStart`) to
    ``goal`` ((centre, rotation payload -> body) in the target's body frame; default the problem's
    goal pose). Returns a :class:`~tetheropt.plan.Plan` of kind "placement": ``x`` the payload's
    state in the face frame at the nodes (:data:`STATE_NAMES`), ``tension`` (N, R) the mean of the
    node tensions, ``reel_rate`` (N, R) the mean reel rates, ``arm_length`` (N+1, R) the lengths;
    ``meta`` the face frame, anchors, attachments, the node tensions and bounds. Raises
    :class:`~tetheropt.errors.TetheroptError` when IPOPT finds no plan."""
    from ..capture.placement import arm_geometry

    pl = problem.payload
    if not pl.enabled:
        raise ProblemError("payload.enabled", "no payload in this problem")
    if state is None:
        raise TetheroptError("place: a start is needed (a Simulator or a PlacementStart)")
    start = state if isinstance(state, PlacementStart) else PlacementStart.from_simulator(state)
    origin, RF = face_frame(problem)
    if goal is None:
        goal = goal_pose(problem)
    c_goal, R_goal = goal
    attach = arm_geometry(problem)
    R = attach.shape[0]
    anchors_f = (start.anchors_b - origin) @ RF
    p0 = RF.T @ (start.centre_b - origin)
    a0 = euler_zyx(RF.T @ start.R_b)
    v0 = RF.T @ start.vel_b
    pg = RF.T @ (np.asarray(c_goal, float) - origin)
    ag = euler_zyx(RF.T @ np.asarray(R_goal, float))
    t_min, t_max = tension_bounds(problem)
    vmax = problem.reels.max_rate_m_s
    amax = pl.max_accel_m_s2
    M_rest = problem.target.mass_kg + problem.robots.count * problem.robots.mass_kg
    mu = pl.mass_kg * M_rest / (pl.mass_kg + M_rest)
    inertia = box_inertia(pl.mass_kg, pl.size_m)
    f, ell, rate, acc = _dynamics(problem, anchors_f, attach, mu, inertia)
    a, b, c = 0.5 * np.asarray(pl.size_m, float)
    bottom = np.array([[sx * a, sy * b, -c] for sx in (-1, 1) for sy in (-1, 1)])
    rc = pl.corner_radius_m

    N = intervals
    t0 = time.perf_counter()
    X = ca.SX.sym("X", 12, N + 1)
    t_ref = max(10.0 * t_min, 1.0)  # the tensions' scale: U = T / t_ref
    U = ca.SX.sym("U", R, N + 1)  # tensions / t_ref at the nodes
    tf = ca.SX.sym("tf")
    g, lbg, ubg = [], [], []
    h = tf / N
    J = 0
    for k in range(N + 1):
        Tk = t_ref * U[:, k]
        if k < N:
            Tn = t_ref * U[:, k + 1]
            g.append(X[:, k + 1] - X[:, k] - 0.5 * h * (f(X[:, k], Tk) + f(X[:, k + 1], Tn)))
            lbg += [0.0] * 12
            ubg += [0.0] * 12
            J += 1e-2 * ca.sumsqr(U[:, k + 1] - U[:, k]) + 1e-4 * ca.sumsqr(U[:, k])
        g.append(rate(X[:, k]))
        lbg += [-vmax] * R
        ubg += [vmax] * R
        g.append(ca.sumsqr(acc(X[:, k], Tk)))
        lbg.append(0.0)
        ubg.append(amax**2)
        if 0 < k < N:  # every bottom corner above the face
            Rk = rotation_zyx(X[3, k], X[4, k], X[5, k], ca)
            for q in bottom:
                g.append((X[0:3, k] + Rk @ ca.DM(q))[2])
                lbg.append(rc)
                ubg.append(ca.inf)
    J += 1e2 * X[8, N] ** 2 / LANDING_SPEED_M_S**2 + 1e-3 * tf
    w = ca.vertcat(ca.vec(X), ca.vec(U), tf)
    lbx = -np.inf * np.ones(w.shape[0])
    ubx = np.inf * np.ones(w.shape[0])
    Xi = np.arange(12 * (N + 1)).reshape(N + 1, 12)  # (column-major vec: X[:, k] contiguous)
    Ui = 12 * (N + 1) + np.arange(R * (N + 1)).reshape(N + 1, R)
    lbx[Ui.ravel()] = t_min / t_ref
    ubx[Ui.ravel()] = t_max / t_ref
    x_start = np.concatenate([p0, a0, v0, start.omega_b])
    lbx[Xi[0]] = ubx[Xi[0]] = x_start
    # the end: the goal's position and yaw; level and at rest within the landing tolerances (the
    # contact levels it: four arms cannot hold six degrees of freedom and their rates at once)
    tol = np.concatenate([[0.0, 0.0, 0.0], [LANDING_TILT_RAD, LANDING_TILT_RAD, 0.0],
                          [LANDING_DRIFT_M_S, LANDING_DRIFT_M_S, 0.0], [LANDING_RATE_RAD_S] * 3])
    end = np.concatenate([pg, ag, [0.0, 0.0, -0.5 * LANDING_SPEED_M_S], np.zeros(3)])
    lbx[Xi[N]], ubx[Xi[N]] = end - tol, end + tol
    lbx[Xi[N][8]], ubx[Xi[N][8]] = -LANDING_SPEED_M_S, 0.0
    lbx[-1], ubx[-1] = 0.2, 20.0
    # initial guess: the pose interpolated, the time of a fall at the least tension's pull
    drop = max(p0[2] - pg[2], 1e-3)
    a_n = max(float(-acc(x_start, np.full(R, 2 * t_min))[2]), 1e-4)
    tf0 = min(max(math.sqrt(2 * drop / a_n), 0.5), 15.0)
    s = np.linspace(0.0, 1.0, N + 1)
    sm = 3 * s**2 - 2 * s**3
    Xg = np.zeros((N + 1, 12))
    Xg[:, 0:6] = (1 - sm)[:, None] * np.concatenate([p0, a0]) + sm[:, None] * np.concatenate([pg, ag])
    Xg[:, 6:12] = np.gradient(Xg[:, 0:6], tf0 / N, axis=0)
    w0 = np.concatenate([Xg.ravel(), np.full((N + 1) * R, 2 * t_min / t_ref), [tf0]])
    st = load_solver(solver)
    opts = {k: v for k, v in st.ipopt.items()}
    opts["max_iter"] = min(int(opts.get("max_iter", 1000)), 1000)
    nlp = ca.nlpsol("place", "ipopt", {"x": w, "f": J, "g": ca.vertcat(*g)},
                    {"ipopt": opts, "print_time": False})
    build = time.perf_counter() - t0
    t1 = time.perf_counter()
    sol = nlp(x0=w0, lbx=lbx, ubx=ubx, lbg=np.array(lbg), ubg=np.array(ubg))
    solve = time.perf_counter() - t1
    stats = nlp.stats()
    wopt = np.asarray(sol["x"]).ravel()
    if not stats["success"]:
        raise TetheroptError(f"place: IPOPT found no placement ({stats['return_status']}, "
                             f"{stats['iter_count']} iterations)")
    Xs = wopt[Xi]
    Ts = t_ref * wopt[Ui]
    T_f = float(wopt[-1])
    tt = np.linspace(0.0, T_f, N + 1)
    lengths = np.array([np.asarray(ell(Xs[k])).ravel() for k in range(N + 1)])
    rates = np.array([np.asarray(rate(Xs[k])).ravel() for k in range(N + 1)])
    meta = {"start_time_s": start.t_s, "face_origin_b": origin.tolist(), "face_R_b": RF.tolist(),
            "anchors_f": anchors_f.tolist(), "attachments_m": attach.tolist(), "tension_nodes_n": Ts.tolist(),
            "reel_rate_nodes_m_s": rates.tolist(), "tension_bounds_n": [t_min, t_max], "max_rate_m_s": vmax,
            "goal_f": np.concatenate([pg, ag]).tolist(), "landing_speed_m_s": float(-Xs[-1, 8]),
            "reduced_mass_kg": mu}
    return Plan(t=tt, x=Xs, thrust=np.zeros((N, R, 3)), settings={"intervals": N, "collocation": "trapezoidal"},
                objective_kind="placement", objective=float(sol["f"]), status=stats["return_status"], success=True,
                iterations=int(stats["iter_count"]), build_s=build, solve_s=solve, kind="placement",
                problem_name=problem.name, meta=meta, state_names=list(STATE_NAMES),
                problem=problem.to_dict(), reel_rate=-np.diff(lengths, axis=0) / np.diff(tt)[:, None],
                tension=0.5 * (Ts[1:] + Ts[:-1]), arm_length=lengths)
