"""The tracker's reference and its linearisation, once per plan.

The MPC grid is ``t_k = k·dt``. :func:`reference` flies the plan's model from the plan node at or
before ``t_k`` under the plan's piecewise-constant thrust (coasting past the plan's end) and
gives the exact defect of the discrete step along it; :func:`linearise` takes the robots' block
of the step's CasADi Jacobians at every plan node (and at the arrival state, for the coast),
merging intervals whose matrices agree to :data:`SAME_ATOL`; :func:`lqr` gives the DARE's
terminal cost and the fallback gain of each interval. The tracker's state is the robots'
positions and velocities relative to the target (:func:`relative_state`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import casadi as ca
import numpy as np

from .plan_check import PlanMismatch

SAME_ATOL = 1e-11  # linearisations of two plan intervals closer than this (× largest entry) are merged


def plan_model(problem, plan, dt: float):
    """The plan's :class:`~tetheropt.symbolic.FormationModel` (same tether model and nodes as the
    plan), with enough RK4 substeps for one MPC step ``dt``."""
    from ..symbolic import FormationModel

    if getattr(plan, "kind", "approach") == "reel-in":
        from .reel_model import ReelStepModel

        model = ReelStepModel(problem, plan, dt)
        if model.nx != plan.x.shape[1]:
            raise PlanMismatch(f"plan state has {plan.x.shape[1]} entries, the reel-in model of"
                               f" {plan.robots} robots {model.nx}")
        return model
    s = plan.settings
    tm = s.get("tether_model", "quasi-static")
    M = int(s.get("tether_nodes_per_arm", 0)) if tm == "dynamic" else 0
    kw = dict(smoothing_m=float(s.get("smoothing_m", 1e-3)), norm_eps_m=float(s.get("norm_eps_m", 1e-6)),
              quasi_static=(tm == "quasi-static"))
    model = FormationModel(problem, M, substeps=1, **kw)
    rate = max(problem.orbit.mean_motion_rad_s, float(np.linalg.norm(problem.target.angular_velocity_rad_s)),
               model.stiff_rate_rad_s() / 5.0)  # RK4 is stable to |λ h| ≈ 2.8; keep the tether at 0.2·that
    sub = max(1, math.ceil(dt * rate / 0.2))
    if sub > 1:
        model = FormationModel(problem, M, substeps=sub, **kw)
    if model.nx != plan.x.shape[1]:
        raise PlanMismatch(f"plan state has {plan.x.shape[1]} entries, the problem's model {model.nx}"
                           f" (tether model {tm!r}, {M} nodes per arm)")
    return model


def state_indices(model, robots: int) -> tuple[np.ndarray, np.ndarray]:
    """Indices in the model's state of the robots' ``[positions, velocities]`` (6R) and of the
    target's ``[position, velocity]`` (6)."""
    n3 = 3 * model.nodes
    ridx = np.r_[0:3 * robots, n3:n3 + 3 * robots]
    tidx = np.r_[2 * n3:2 * n3 + 3, 2 * n3 + 3:2 * n3 + 6]
    return ridx, tidx


def relative_state(x_full, ridx: np.ndarray, tidx: np.ndarray, robots: int) -> np.ndarray:
    """Robots' state relative to the target, ``(…, 6R)``, from model states ``(…, nx)``."""
    x = np.asarray(x_full, float)
    tp, tv = x[..., tidx[:3]], x[..., tidx[3:]]
    r = x[..., ridx]
    pos = r[..., :3 * robots] - np.tile(tp, robots)
    vel = r[..., 3 * robots:] - np.tile(tv, robots)
    return np.concatenate([pos, vel], axis=-1)


def interval_params(model, plan) -> tuple[np.ndarray, np.ndarray]:
    """The model's parameters ``p`` and their value per plan interval (+ the coast), ``(J+1, np)``:
    the arms' tension of the plan's taut phase acts on the robots as in the planner's model, so
    reference and linearisation agree."""
    J = plan.intervals
    p = model.params()
    p_int = np.tile(p, (J + 1, 1))
    if getattr(plan, "kind", "approach") == "reel-in":  # (the anchors, fixed on the target's body)
        return p, p_int
    tension, n_taut = float(plan.meta.get("arm_tension_n", 0.0)), int(plan.meta.get("taut_intervals", 0))
    if tension > 0.0 and n_taut > 0:
        from ..symbolic import P_TENSION

        p_int[J - n_taut:, P_TENSION] = tension
    return p, p_int


@dataclass
class Reference:
    """The reference along the MPC grid ``t_grid`` (n = K + N + 1 points): the plan interval
    ``jk`` holding each point (J: the coast), the thrust per interval ``u_int`` (J+1, 3R) and per
    point ``u_ref`` (n, 3R), the model states ``x_ref`` (n, nx), the tracked states ``y_ref``
    (n, 6R) and the defects ``defect`` (n−1, 6R) of the discrete step along it."""

    jk: np.ndarray
    u_int: np.ndarray
    u_ref: np.ndarray
    x_ref: np.ndarray
    y_ref: np.ndarray
    defect: np.ndarray
    t_grid: np.ndarray


def reference(plan, model, p_int: np.ndarray, dt: float, K: int, N: int, relative) -> Reference:
    """The plan's model flown along the grid from the plan node at or before each point (module
    docstring); ``relative(x)`` maps model states to tracked states."""
    J = plan.intervals
    n = K + N + 1
    tk = np.arange(n) * dt
    T = plan.duration_s
    jk = np.searchsorted(plan.t, tk + 1e-9 * dt, side="right") - 1
    jk = np.clip(jk, 0, J - 1)
    jk[tk >= T - 1e-9 * dt] = J  # the coast after arrival
    from .reel_model import plan_controls

    uj = plan_controls(plan)
    u_int = np.concatenate([uj, np.zeros((1, uj.shape[1]))])  # (J+1, nu)
    u_ref = u_int[jk]  # (n, 3R)
    node_x = np.concatenate([plan.x[:J], plan.x[-1:]])
    node_t = np.concatenate([plan.t[:J], plan.t[-1:]])
    step = model.step
    xr = np.zeros((n, model.nx))
    for k in range(n):
        j = jk[k]
        if k == 0 or j != jk[k - 1]:
            tau = tk[k] - node_t[j]
            xr[k] = node_x[j] if tau < 1e-12 else np.asarray(step(node_x[j], u_int[j], p_int[j], tau)).ravel()
        else:
            xr[k] = np.asarray(step(xr[k - 1], u_int[j], p_int[j], dt)).ravel()
    y_ref = relative(xr)
    xn = np.asarray(step.map(n)(xr.T, u_ref.T, p_int[jk].T, dt)).T
    defect = relative(xn)[:-1] - y_ref[1:]  # (n−1, 6R)
    return Reference(jk, u_int, u_ref, xr, y_ref, defect, tk)


def linearise(plan, model, dt: float, u_int: np.ndarray, p_int: np.ndarray,
              ridx: np.ndarray, tidx: np.ndarray | None = None,
              rtol: float = SAME_ATOL) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``(A (J+1, 6R, 6R), B (J+1, 6R, nu), lin_index (J+1,))``: the robots' block of the step's
    Jacobians at each plan node (+ the arrival state with zero thrust); ``lin_index[j]`` is the
    interval whose matrices interval ``j`` shares (merged to ``rtol`` of the largest entry,
    default :data:`SAME_ATOL`). With ``tidx``
    (the target's position and velocity in the state) the block is of the robots' state relative
    to the target, ``∂(y_r − y_c)⁺/∂y_r``: the target's own response to the robots (an arm's
    tension pulls it) taken out, as a reel-in's arms couple them."""
    x = ca.SX.sym("x", model.nx)
    u = ca.SX.sym("u", model.nu)
    p = ca.SX.sym("p", model.np)
    h = ca.SX.sym("h")
    xn = model.step(x, u, p, h)
    ri = [int(i) for i in ridx]
    Jx, Ju = ca.jacobian(xn, x), ca.jacobian(xn, u)
    if tidx is None:
        outs = [Jx[ri, ri], Ju[ri, :]]
    else:
        R = len(ri) // 6
        ti = [int(i) for i in np.r_[np.tile(tidx[:3], R), np.tile(tidx[3:], R)]]
        outs = [Jx[ri, ri] - Jx[ti, ri], Ju[ri, :] - Ju[ti, :]]
    jac = ca.Function("mpc_jac", [x, u, p, h], outs)
    J = plan.intervals
    nxr, nu = len(ri), u_int.shape[1]
    X = np.concatenate([plan.x[:J], plan.x[-1:]])  # linearisation points: plan nodes (+ arrival, coast)
    A = np.zeros((J + 1, nxr, nxr))
    B = np.zeros((J + 1, nxr, nu))
    jm = jac.map(J + 1)
    Am, Bm = jm(X.T, u_int.T, p_int.T, dt)
    Am, Bm = np.asarray(Am), np.asarray(Bm)
    for j in range(J + 1):
        A[j] = Am[:, j * nxr:(j + 1) * nxr]
        B[j] = Bm[:, j * nu:(j + 1) * nu]
    # intervals whose linearisations agree with the last distinct one to SAME_ATOL of the
    # largest entry share its matrices (the plan model's Jacobians along a straight approach
    # differ between plan nodes only by the roundoff of their evaluation, ~1e-16): the QP's
    # matrices then change only where the model really changes, not at every plan node
    lin_index = np.zeros(J + 1, dtype=np.int64)
    rep = 0
    for j in range(1, J + 1):
        if np.abs(A[j] - A[rep]).max() <= rtol * np.abs(A[rep]).max() and \
                np.abs(B[j] - B[rep]).max() <= rtol * np.abs(B[rep]).max():
            A[j], B[j] = A[rep], B[rep]
        else:
            rep = j
        lin_index[j] = rep
    return A, B, lin_index


def weights(settings, robots: int, tensions: int = 0) -> tuple[np.ndarray, np.ndarray]:
    """The stage weights ``Q`` (6R, 6R: positions, then velocities) and ``R`` (3R + tensions:
    ``thrust_weight`` on the thrusts, ``tension_weight`` on the arms' tensions)."""
    s = settings
    Q = np.diag(np.r_[np.full(3 * robots, s.position_weight), np.full(3 * robots, s.velocity_weight)])
    R = np.diag(np.r_[np.full(3 * robots, s.thrust_weight), np.full(tensions, s.tension_weight)])
    return Q, R


def lqr(A: np.ndarray, B: np.ndarray, Q: np.ndarray, R: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Per interval, the DARE's solution ``S`` (symmetrised) and the LQR gain ``K``
    (``control.dlqr``), computed once per run of equal linearisations."""
    import control

    Jn, nx, nu = A.shape[0], A.shape[1], B.shape[2]
    S = np.zeros((Jn, nx, nx))
    Kgain = np.zeros((Jn, nu, nx))
    for j in range(Jn):
        if j and np.array_equal(A[j], A[j - 1]) and np.array_equal(B[j], B[j - 1]):
            S[j], Kgain[j] = S[j - 1], Kgain[j - 1]
            continue
        K, Sj, _ = control.dlqr(A[j], B[j], Q, R)
        S[j], Kgain[j] = 0.5 * (Sj + Sj.T), K
    return S, Kgain
