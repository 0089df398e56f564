"""The tracker's model of a reel-in plan: the planner's reduced model
(:class:`~tetheropt.plan.reel_in.ReelInModel`: point robots on straight, taut, inextensible arms
from anchors fixed on a rigid target) as a discrete step, and the arms' reel rates and lengths as
functions of the state, for :mod:`.linearise` and the QP's reel rows (:class:`ReelRows`).

Inputs of the step are physical: ``u = [F (3R) N, T (R) N]``, the robots' thrusts and their arms'
tensions (the reduced model's controls; the arm length is eliminated, ``l = |x − a|``, and the
reel rate is the robot's speed towards its anchor, ``w = −ė·…`` a function of the state). The
tracker therefore plans thrust and tension on the linearised dynamics and commands the reel rate
its predicted state has (:class:`~.tracker.Tracker`): a reel motor is a rate source, and the taut
cord carries whatever tension keeps the robot moving with it.
"""

from __future__ import annotations

import math

import casadi as ca
import numpy as np

from .qp_assembly import KEEP_OUT_OFF_M


class ReelStepModel:
    """The reel-in plan's reduced model as the tracker uses a plan model: ``step(x, u, p, h)``
    (RK4, ``substeps`` per step, ``u`` physical, ``p`` the anchors in the body frame (3R)),
    ``nx, nu, np``, ``nodes`` (= robots: the state holds no tether node), :meth:`params`, and
    ``arms(x, p) -> (reel rate (R), length (R))``."""

    def __init__(self, problem, plan, dt: float):
        from ..plan.reel_in import ReelInModel

        m = plan.meta
        R = plan.robots
        J = problem.target.polyhedron.inertia(problem.target.mass_kg)
        F_s = float(m["max_thrust_n"]) if float(m["max_thrust_n"]) > 0 else 1.0
        self.base = ReelInModel(R, problem.robots.mass_kg, problem.target.mass_kg, J, problem.orbit.mean_motion_rad_s,
                                bool(m.get("target_fixed", False)), F_s, float(m["max_tension_n"]))
        self.robots = self.nodes = R
        self.nx, self.nu, self.np = self.base.nx, 4 * R, 3 * R
        self.anchors_b = np.asarray(m["anchors_body_m"], float).reshape(R, 3)
        self.substeps = max(1, math.ceil(dt / 5e-3))  # RK4 of a smooth, non-stiff model: 5 ms steps
        x = ca.SX.sym("x", self.nx)
        u = ca.SX.sym("u", self.nu)
        p = ca.SX.sym("p", self.np)
        h = ca.SX.sym("h")
        scale = ca.DM(np.r_[np.full(3 * R, self.base.F_scale), np.full(R, self.base.T_scale)])
        us = u / scale
        f = self.base.f
        hs = h / self.substeps
        xk = x
        for _ in range(self.substeps):
            k1 = f(xk, us, p)
            k2 = f(xk + 0.5 * hs * k1, us, p)
            k3 = f(xk + 0.5 * hs * k2, us, p)
            k4 = f(xk + hs * k3, us, p)
            xk = xk + hs / 6.0 * (k1 + 2 * k2 + 2 * k3 + k4)
        self.step = ca.Function("reel_step", [x, u, p, h], [xk])
        d = self.base.parts(x)
        arms = self.base.arms(d, p)
        rate = ca.vertcat(*[a[3] for a in arms])
        length = ca.vertcat(*[a[2] for a in arms])
        self.arms = ca.Function("reel_arms", [x, p], [rate, length])
        ri = list(range(6 * R))  # the robots' positions and velocities (relative ≡ absolute, target held)
        self.arms_jac = ca.Function("reel_arms_jac", [x, p], [ca.jacobian(rate, x)[:, ri], ca.jacobian(length, x)[:, ri]])

    def params(self) -> np.ndarray:
        return self.anchors_b.ravel().copy()


def plan_controls(plan) -> np.ndarray:
    """A plan's inputs per interval, ``(J, nu)``: the thrust (3R) and, for a reel-in, the arms'
    tensions (R), N."""
    J = plan.intervals
    u = plan.thrust.reshape(J, -1)
    if getattr(plan, "kind", "approach") == "reel-in":
        u = np.concatenate([u, np.asarray(plan.tension, float).reshape(J, -1)], axis=1)
    return u


class ReelRows:
    """The reel-in's soft state rows, 3 per robot and stage, in the keep-out rows' place of the
    QP (same slacks and exact L1 penalty): reel rate ``w ≤ v_max`` and ``w ≥ −v_max``, arm length
    ``l ≥ l_min``, each written ``c·δy + s ≥ lb``. ``w`` and ``l`` are linearised in the robots'
    state at the plan node of the window's start (coefficients ``coef`` (J+1, nk, 6R) on the
    ``pattern`` (nk, 6R)) about the reference's exact values at each grid point (``w_ref, l_ref``
    (n, R)), so ``lb = bound − g(x_ref[k])``; consecutive nodes' slopes that agree to ``rtol`` (× the
    largest) share the first's. Robots that grip at the plan's start have no rows
    and no row binds past the plan's end (lower bounds −:data:`KEEP_OUT_OFF_M`). Interface of :class:`.qp_assembly.KeepOut`."""

    centroid = False
    radius = 0.0

    def __init__(self, plan, model: ReelStepModel, x_ref: np.ndarray, jk: np.ndarray, N: int, rtol: float = 0.0):
        R, J = plan.robots, plan.intervals
        m = plan.meta
        self.jk, self.N, self.nk = jk, N, 3 * R
        p = model.params()
        X = np.concatenate([plan.x[:J], plan.x[-1:]])
        jw, jl = model.arms_jac.map(J + 1)(X.T, np.tile(p, (J + 1, 1)).T)
        jw = np.asarray(jw).reshape(R, J + 1, 6 * R).transpose(1, 0, 2)  # (J+1, R, 6R)
        jl = np.asarray(jl).reshape(R, J + 1, 6 * R).transpose(1, 0, 2)
        w_ref, l_ref = model.arms.map(len(x_ref))(x_ref.T, np.tile(p, (len(x_ref), 1)).T)
        self.w_ref, self.l_ref = np.asarray(w_ref).T, np.asarray(l_ref).T  # (n, R)
        live = np.ones(R, bool)
        live[list(m.get("gripped_at_start", []))] = False
        self.live = live
        coef = np.concatenate([-jw, jw, jl], axis=1) * np.tile(live, 3)[None, :, None]  # (J+1, 3R, 6R)
        rep = 0
        self.coef_index = np.zeros(J + 1, np.int64)  # the node whose slopes each node shares
        for j in range(1, J + 1):  # slopes that agree to rtol share the last distinct one's (as linearise)
            if np.abs(coef[j] - coef[rep]).max() <= rtol * np.abs(coef[rep]).max():
                coef[j] = coef[rep]
            else:
                rep = j
            self.coef_index[j] = rep
        self.coef = coef
        pat = np.zeros((3 * R, 6 * R), bool)
        for r in range(R):  # robot r's rows touch its own position and velocity only
            own = np.r_[3 * r:3 * r + 3, 3 * R + 3 * r:3 * R + 3 * r + 3]
            for g in range(3):
                pat[g * R + r, own] = live[r]
        self.pattern = pat
        v_max, l_min = float(m["max_reel_rate_m_s"]), float(m["min_length_m"])
        lb = np.concatenate([-(v_max - self.w_ref), -v_max - self.w_ref, l_min - self.l_ref], axis=1)  # (n, 3R)
        lb[:, ~np.tile(live, 3)] = -KEEP_OUT_OFF_M
        lb[jk == J] = -KEEP_OUT_OFF_M  # past the plan's end (the coast) the rows cannot bind
        self.lb = lb
        self.flat = np.ascontiguousarray(lb).ravel()
        self.normal = self.coef  # (the per-node coefficients: KeepOut's name)

    def node_table(self, k: int):
        return self.jk[k], 0, self.flat

    def table(self, k: int) -> tuple[np.ndarray, int]:
        """The lower bounds of every grid point (flat) and the offset of stage k+1's."""
        return self.flat, (k + 1) * self.nk

    def window_lower(self, k: int) -> np.ndarray:
        return self.lower(k)

    def lower(self, k: int) -> np.ndarray:
        """Lower bounds of the rows of stages k+1..k+N."""
        return self.lb[k + 1:k + self.N + 1].ravel()

    def rates(self, j: int, k: int, dy: np.ndarray) -> np.ndarray:
        """The linearised reel rates ``w_ref[k] + C_j δy`` (R,) at grid point ``k`` for a deviation
        ``dy`` (6R,), with the coefficients of plan node ``j`` (the window's start)."""
        R = self.nk // 3
        return self.w_ref[k] + self.coef[j, R:2 * R] @ dy
