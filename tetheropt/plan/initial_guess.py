"""The approach problem's initial guess, and the tether shapes it is built from.

Two cold starts (``transcription.dynamic_init``): :func:`cubic_guess` — the hub (or the robots'
centroid) on the cubic Hermite path from the start to the arrival point and velocity, the formation
in its rest shape, the thrust that path needs — and, for the dynamic tether, :func:`guess_from_plan`
— the converged quasi-static plan of the same intervals with the tether at its force balance
(:func:`tether_equilibrium`). :func:`tether_at_tension` stretches the reduced tether to the length
at which its elements carry a given tension (the start state and the rigid 'x' use it too).
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field

import numpy as np

from ..orbit import hcw_acceleration
from ..symbolic.model import RADAU_IIA
from ..topology import formation_basis
from .target import target_track
from .transcription import warm_start_point

CORNER_TENSION_FACTOR = 2.0  # dynamic tether (force form), rigid 'x': corners where each element carries this × arm_tension_n


def corner_factor(model) -> float:
    """Tension (× arm_tension_n) at which the dynamic tether's rigid 'x' holds its corners."""
    return 1.0 if model.compliant else CORNER_TENSION_FACTOR


def tether_at_tension(model, x, tension_n: float) -> np.ndarray:
    """``x`` with the reduced tether's arms straightened about the hub so that every element, at
    rest, carries ``tension_n`` in the smoothed law: ``k s softplus(δ/s) = T`` ⇒ ``δ = s ln(e^(T/ks) − 1)``
    (``T = 0``: 1e-9 of ``k s``, i.e. slack by ``20.7 s``; the smoothed tether at its rest length
    carries ``k s ln 2``, several N for the shipped cord)."""
    x = np.array(x, float)
    e = model.elements[0]
    ks = e.stiffness_n_m * model.smoothing_m
    y = max(float(tension_n), 1e-9 * ks) / ks
    delta = model.smoothing_m * (math.log(math.expm1(y)) if y < 30 else y)
    if model.compliant:  # compliance form: a taut element obeys the exact law T = k δ; slack ones the smoothed one
        if tension_n > 0:
            delta = float(tension_n) / e.stiffness_n_m
        x[model.slices["tension"]] = max(float(tension_n), 1e-9 * ks)
    scale = 1.0 + delta / e.rest_length_m
    pos = x[model.slices["node_pos"]].reshape(model.nodes, 3)
    hub = pos[model.hub].copy()
    pos[:] = hub + (pos - hub) * scale
    x[model.slices["node_pos"]] = pos.ravel()
    return x


def tether_equilibrium(model, x, accel, iters: int = 30, hold_tension: float | None = None) -> np.ndarray:
    """``x`` with the tether nodes (hub and interior) moved to their quasi-static force balance
    while the whole formation accelerates at ``accel`` (m/s², the robots held where ``x`` has
    them): each tether node's elements, at the exact taut law ``T = k δ``, supply ``m_i·accel``
    (the hub trailing behind the robots' plane: the slaved, massless-limit nodes of a singular
    perturbation). Newton on the ``3·(nodes − robots)`` balance equations from ``x``; the tension
    states (compliance form) set to ``k δ``. At the straight, unaccelerated shape a stretch is
    only second order in a node's sideways offset, so a guess there gives IPOPT a singular
    tension linearisation; at the balance it does not."""
    x = np.array(x, float)
    R, nodes = model.robots, model.nodes
    pos = x[model.slices["node_pos"]].reshape(nodes, 3).copy()
    free = np.arange(R, nodes)
    mass = model.node_mass_kg
    acc = np.asarray(accel, float)
    els = model.elements

    def forces(P):
        F = -mass[:, None] * acc[None, :]
        Ten = np.zeros(len(els))
        for ie, e in enumerate(els):
            r = P[e.j] - P[e.i]
            ell = np.linalg.norm(r)
            Ten[ie] = e.stiffness_n_m * (ell - e.rest_length_m)
            F[e.i] += Ten[ie] * r / ell
            F[e.j] -= Ten[ie] * r / ell
        return F, Ten

    outer = [max(ie for ie, e in enumerate(els) if e.arm == a_) for a_ in range(R)]
    for _ in range(iters):
        F, Ten = forces(pos)
        res = F[free].ravel()
        if hold_tension is not None:  # the robots slide along their elements until those carry hold_tension
            moved = 0.0
            for a_ in range(R):
                e = els[outer[a_]]
                r = pos[e.j] - pos[e.i]
                dl = (hold_tension - Ten[outer[a_]]) / e.stiffness_n_m
                pos[e.j] += dl * r / np.linalg.norm(r)
                moved = max(moved, abs(dl))
            if moved > 1e-15:
                F, Ten = forces(pos)
                res = F[free].ravel()
        elif np.abs(res).max() < 1e-13:
            break
        J = np.zeros((res.size, res.size))  # finite differences are too coarse at k ~ 1e4: analytic
        idx = {n: i for i, n in enumerate(free)}
        for ie, e in enumerate(els):
            r = pos[e.j] - pos[e.i]
            ell = np.linalg.norm(r)
            u = r / ell
            K = e.stiffness_n_m * np.outer(u, u) + (Ten[ie] / ell) * (np.eye(3) - np.outer(u, u))  # dF_i/dr
            for a, sa in ((e.i, 1.0), (e.j, -1.0)):
                if a not in idx:
                    continue
                for b, sb in ((e.j, 1.0), (e.i, -1.0)):  # F_a = sa T u, r = P_j − P_i
                    if b in idx:
                        J[3 * idx[a]:3 * idx[a] + 3, 3 * idx[b]:3 * idx[b] + 3] += sa * sb * K
        step = np.linalg.solve(J, -res)
        pos[free] += step.reshape(-1, 3)
    F, Ten = forces(pos)
    x[model.slices["node_pos"]] = pos.ravel()
    if model.compliant:
        x[model.slices["tension"]] = Ten
    return x


def cubic_guess(problem, model, nlp, x0, xs, d, Tlo, Thi, N, Fmax, tension) -> np.ndarray:
    """Cubic (Hermite) hub path from start to arrival; the formation in its rest shape (dynamic
    tether: taut intervals at the length where each element carries ``tension``, slack ones shrunk
    into the taut window); Radau stages on the same path at their collocation times; thrust =
    what that path needs (plus the arm tension, outward, in the taut phase), clipped."""
    a = problem.approach
    T = 0.5 * (Tlo + Thi)
    t = np.linspace(0.0, T, N + 1)
    n = problem.orbit.mean_motion_rad_s
    tgt = target_track(problem, t, n)
    hub0 = x0[model.slices["node_pos"]].reshape(model.nodes, 3)
    h0 = hub0[model.hub] if model.tethered else hub0[: model.robots].mean(axis=0) - 0.0
    if not model.tethered:
        h0 = np.asarray(problem.target.position_m, float) + np.asarray(a.start_position_m, float)
    v0 = x0[model.slices["node_vel"]][:3]
    h1 = tgt[-1, :3] - a.standoff_m * d
    v1 = tgt[-1, 3:6] + a.capture_speed_m_s * d
    shrink = 1.0 - 0.5 * a.taut_tolerance

    def states_at(tt, ten):
        """Formation states along the cubic hub path at times ``tt`` (``ten``: arm tension there)."""
        s = np.asarray(tt, float) / T
        h00, h10, h01, h11 = 2 * s**3 - 3 * s**2 + 1, s**3 - 2 * s**2 + s, -2 * s**3 + 3 * s**2, s**3 - s**2
        hub = h00[:, None] * h0 + h10[:, None] * T * v0 + h01[:, None] * h1 + h11[:, None] * T * v1
        dh00, dh10, dh01, dh11 = 6 * s**2 - 6 * s, 3 * s**2 - 4 * s + 1, -6 * s**2 + 6 * s, 3 * s**2 - 2 * s
        hubv = (dh00[:, None] * h0 + dh10[:, None] * T * v0 + dh01[:, None] * h1 + dh11[:, None] * T * v1) / T
        tg = target_track(problem, tt, n)
        out = np.zeros((len(s), model.nx))
        for k in range(len(s)):
            xk = model.formation_state(hub[k], hubv[k], d, tg[k, :3], tg[k, 3:6], tg[k, 6:10], tg[k, 10:])
            if model.tethered and ten[k] > 0:  # taut: each element at its tension's length
                xk = tether_at_tension(model, xk, ten[k])
            elif model.tethered:
                pos = xk[model.slices["node_pos"]].reshape(model.nodes, 3)
                pos[:] = hub[k] + (pos - hub[k]) * shrink
                xk[model.slices["node_pos"]] = pos.ravel()
            out[k] = xk
        return out, hub, hubv

    X, hub, hubv = states_at(t, np.concatenate([[tension[0] if N else 0.0], tension]))
    X[0] = x0
    acc = np.diff(hubv, axis=0) / np.diff(t)[:, None]
    m = model.node_mass_kg[0]
    F = np.zeros((N, model.robots, 3))
    off = model.robot_offsets_m @ formation_basis(d)
    out = off / np.maximum(np.linalg.norm(off, axis=1, keepdims=True), 1e-12)
    for k in range(N):
        r, v = hub[k], hubv[k]
        grav = np.array(hcw_acceleration(r, v, n))
        f = m * (acc[k] - grav) + tension[k] * out
        nf = np.linalg.norm(f, axis=1, keepdims=True)
        F[k] = f * np.minimum(1.0, 0.95 * Fmax / np.maximum(nf, 1e-300))
    parts = [nlp.ms.encode(X, xs).ravel(), F.reshape(N, -1).ravel()]
    if nlp.ns:
        parts.append(np.linalg.norm(F, axis=2).ravel() + 1e-3 * Fmax)
    if nlp.ms.nc:  # Radau stages: the same path at the collocation points
        c = RADAU_IIA[model.radau_stages][1][:-1]
        st = np.stack([states_at(t[:-1] + cj * (T / N), tension)[0] for cj in c], axis=1)  # (N, stages-1, nx)
        parts.append(nlp.ms.encode(st, xs).ravel())
    parts.append([T])
    return np.concatenate(parts)


def guess_from_plan(problem, model, nlp, init, x0, xs, d, N, tension) -> np.ndarray:
    """Initial guess of the dynamic tether from a converged quasi-static plan ``init`` of the same
    intervals: the formation's centroid path and the thrust from it, the tether in its rest shape
    about the centroid (hub there, interior nodes on the straight chords) at the length where each
    element carries the interval's ``tension`` (the quasi-static arm tension: its equilibrium), the
    tension states at that tension, Radau stages on the cubic Hermite interpolant of the centroid's
    position and velocity between the nodes. A start at a near-feasible, near-optimal point."""
    R = model.robots
    rob = init.x[:, 0:3 * R].reshape(N + 1, R, 3)
    n3q = 3 * len(init.node_mass_kg)  # (the quasi-static plan's node slots)
    robv = init.x[:, n3q:n3q + 3 * R].reshape(N + 1, R, 3)
    c, cv = rob.mean(axis=1), robv.mean(axis=1)
    t = init.t
    n = problem.orbit.mean_motion_rad_s
    ten = np.concatenate([[tension[0] if N else 0.0], tension])

    def state(pos, vel, tg, T):
        xk = model.formation_state(pos, vel, d, tg[:3], tg[3:6], tg[6:10], tg[10:])
        return tether_at_tension(model, xk, T)

    # the formation's acceleration on each interval (the thrust over the total mass: the tether is internal)
    acc = init.thrust.sum(axis=1) / model.node_mass_kg.sum()
    tg = target_track(problem, t, n)
    X = np.stack([state(c[k], cv[k], tg[k], ten[k]) for k in range(N + 1)])
    for k in range(1, N + 1):
        if ten[k] > 0:
            X[k] = tether_equilibrium(model, X[k], acc[k - 1], hold_tension=ten[k] if nlp.n_pair_rows else None)
    X[0] = x0
    parts = [nlp.ms.encode(X, xs).ravel(), init.thrust.reshape(N, -1).ravel()]
    if nlp.ns:
        parts.append(np.linalg.norm(init.thrust, axis=2).ravel() + 1e-6)
    if nlp.ms.nc:
        cc = RADAU_IIA[model.radau_stages][1][:-1]
        h = np.diff(t)
        st = np.zeros((N, len(cc), model.nx))
        for j, sj in enumerate(cc):
            h00, h10, h01, h11 = 2 * sj**3 - 3 * sj**2 + 1, sj**3 - 2 * sj**2 + sj, -2 * sj**3 + 3 * sj**2, sj**3 - sj**2
            d00, d10, d01, d11 = 6 * sj**2 - 6 * sj, 3 * sj**2 - 4 * sj + 1, -6 * sj**2 + 6 * sj, 3 * sj**2 - 2 * sj
            pj = h00 * c[:-1] + h10 * h[:, None] * cv[:-1] + h01 * c[1:] + h11 * h[:, None] * cv[1:]
            vj = (d00 * c[:-1] + d01 * c[1:]) / h[:, None] + d10 * cv[:-1] + d11 * cv[1:]
            tgj = target_track(problem, t[:-1] + sj * h, n)
            for k in range(N):
                st[k, j] = state(pj[k], vj[k], tgj[k], tension[k])
                if tension[k] > 0:
                    st[k, j] = tether_equilibrium(model, st[k, j], acc[k],
                                                  hold_tension=tension[k] if nlp.n_pair_rows else None)
        parts.append(nlp.ms.encode(st, xs).ravel())
    parts.append([t[-1]])
    return np.concatenate(parts)


@dataclass
class StartingPoint:
    """Where IPOPT starts: the primal point ``w0``, the multipliers (``None``: a cold start), the
    guess a cold predictor started from (``w_guess``, the fallback when IPOPT fails from its
    prediction) and what it took (``info``, into the plan's ``meta``)."""
    w0: np.ndarray
    lam_g0: np.ndarray | None
    lam_x0: np.ndarray | None
    w_guess: np.ndarray | None = None
    info: dict = field(default_factory=dict)


def starting_point(problem, st, model, nlp, num, d, warm_start=None, quasi_static_plan=None) -> StartingPoint:
    """The starting point of a solve of ``nlp`` with the numbers ``num``
    (:class:`~tetheropt.plan.approach_nlp.ApproachNumbers`) and solver settings ``st``:

    - ``warm_start`` (a Plan of the same structure): its primal point and multipliers, moved by the
      first-order predictor (``MultipleShooting.predict``; ``transcription.warm_predictor``, not on
      the dynamic tether), the start state replaced by this problem's;
    - else the dynamic tether (``dynamic_init = "quasi-static"``): :func:`guess_from_plan` of the plan
      ``quasi_static_plan()`` returns; otherwise :func:`cubic_guess`; then, on the quasi-static
      energy problem of fixed duration (``transcription.cold_predictor``), the predictor's step from
      that guess with no multipliers."""
    a = problem.approach
    ms = nlp.ms
    N, nx = ms.N, model.nx
    x0, xs, P = num.x0, num.xs, num.P
    bounds = dict(lbx=num.lbx, ubx=num.ubx, lbg=num.lbg, ubg=num.ubg)
    info = {}
    if warm_start is not None:
        w0, lam_g0, lam_x0 = warm_start_point(warm_start, ms.nw, ms.ng)
        if st.warm_predictor and not model.tethered:  # first-order parametric-sensitivity predictor
            # (MultipleShooting.predict). Not on the dynamic tether: there (stiff nonlinear stage rows)
            # IPOPT took 142 iterations from the prediction against 2 from the plain warm start
            # (N = 50, M = 0)
            t_pred = time.perf_counter()
            w0, lam_g0, lam_x0 = ms.predict(w0=w0, lam_g0=lam_g0, lam_x0=lam_x0, P=P, **bounds)
            info = {"predictor_s": time.perf_counter() - t_pred}
        w0[0:nx] = ms.encode(x0, xs)
        return StartingPoint(w0, lam_g0, lam_x0, info=info)
    geo = num.tension * (corner_factor(model) if model.tethered and nlp.taut_all else 1.0)
    if model.tethered and st.dynamic_init == "quasi-static":
        t_init = time.perf_counter()
        init = quasi_static_plan()
        info = {"init_plan_s": time.perf_counter() - t_init, "init_plan_iterations": init.iterations,
                "init_plan_status": init.status}
        w0 = guess_from_plan(problem, model, nlp, init, x0, xs, d, N, geo)
    else:
        w0 = cubic_guess(problem, model, nlp, x0, xs, d, num.t_lo, num.t_hi, N, num.f_max, geo)
    lam_g0 = lam_x0 = w_guess = None
    if st.cold_predictor and not model.tethered and a.objective == "energy" and not isinstance(a.duration_s, tuple):
        # the predictor's Newton step from the guess with no multipliers: the equality-constrained
        # optimum (the LTI step and ∫|F|² make it a QP) with the violated rows made active; IPOPT
        # then starts at a converged point's barrier level (0 iterations on the shipped problems,
        # where the cold solve took 9-14, and 115 at N = 200 for 14.5 m/s)
        t_pred = time.perf_counter()
        w_guess = w0
        w0, lam_g0, lam_x0 = ms.predict(w0=w0, lam_g0=np.zeros(ms.ng), lam_x0=np.zeros(ms.nw), P=P, **bounds)
        info = {**info, "cold_predictor_s": time.perf_counter() - t_pred}
    return StartingPoint(w0, lam_g0, lam_x0, w_guess=w_guess, info=info)


__all__ = ["CORNER_TENSION_FACTOR", "StartingPoint", "corner_factor", "cubic_guess", "guess_from_plan",
           "starting_point", "tether_at_tension", "tether_equilibrium"]
