"""Capture metrics of a trajectory (``tetheropt.assess``): a flat dict of numbers and flags.

Definition (``docs/capture_metric.md``). At a sample the target is **held** when (1 or 1') and 2:

1. *Enclosed and closed.* The target's centre of mass lies inside the convex hull of the
   network's nodes (robots included), and the net is closed around it: for each of
   ``CLOSURE_DIRECTIONS`` escape directions ``d`` (a Fibonacci sphere fixed in the target's body
   axes) the target's *core*, the ball of radius ``CORE_SHARE`` × its inscribed radius about the
   centre of mass, swept along ``d`` out to the reach distance, meets a node or a tether segment.
   The core lies inside the target, so a blocked direction is one along which the target cannot
   move without running into the net; the 10 % margin keeps tethers that merely lie along a face
   parallel to ``d`` (or sit a few centimetres into it under contact) from counting. A net that
   covers one side only, or whose tethers run only along the target's edges, leaves directions
   open. ``closure`` is the share of blocked directions; held needs all of them.
1'. *Or docked.* Every robot's gripper holds the target and a tether joins the robots: the
   network is fastened to the target at every robot (``held_by`` says which of 1, 1' held).
2. *Moving with it.* The network's kinetic energy relative to the target's rigid motion,
   ``½ Σ m_i |v_i − (v_t + ω × (r_i − r_t))|²``, is below ``½ M CO_MOTION_M_S²`` (``M`` the
   network's mass): its mass-weighted RMS speed relative to the target's surface is below
   ``CO_MOTION_M_S`` (0.2 m/s: at most ~0.1 m of sliding over the hold window). ``ω`` is the
   target's angular velocity relative to the LVLH frame, in LVLH axes: the trajectory's
   ``target_omega`` (relative to LVLH, body axes) turned by the attitude; the LVLH frame's own
   turn at the orbital rate is already out of it. And no robot is farther from the centre of
   mass than the reach distance, ``TETHER_REACH`` arm lengths plus the target's bounding radius.

``captured``: held at every sample of the final ``HOLD_S`` seconds (and the run lasts that long);
``capture_time_s`` is the start of the held interval that lasts to the end (NaN if not captured).
``robots_docked`` counts the robots whose gripper holds at the end, separately from capture (a
robot may be docked on a target the net does not hold); ``robots_gripping`` is the same count.
``enclosure`` is the share of the target's vertices inside the network's hull (1: the net passes
outside every corner), ``closure`` the share of blocked escape directions; both at the last
sample, with their maxima over the run. ``relative_speed_m_s`` and ``relative_kinetic_energy_j``
are the co-motion measure at the last sample.

Tangle (:mod:`tetheropt.sim.tangle`): ``tangle_wraps`` is how many times a tether loop (a robot
pair's path closed by the chord between the robots, or a cycle of the graph) winds round a body
axis of the target at the last sample, ``tangle_links`` the largest linking number between
tether loops; ``tangle_wraps_max`` and ``tangle_links_max`` their maxima over the run.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
from numba import njit
from scipy.spatial import ConvexHull, QhullError

from ..orbit import quat_matrix
from .tangle import tangle_series
from .trajectory import Trajectory

CLOSURE_DIRECTIONS = 96  # escape directions tested (a Fibonacci sphere in body axes)
CORE_SHARE = 0.9  # core ball radius / the target's inscribed radius about its centre of mass
CO_MOTION_M_S = 0.2  # mass-weighted RMS speed of the network relative to the target's rigid motion
TETHER_REACH = 1.5  # robot reach bound, arm lengths beyond the target's bounding radius
HOLD_S = 0.5  # the target must be held over this final window
_CHUNK = 64  # samples per block of the closure test (bounds its temporary arrays)


def fibonacci_directions(count: int = CLOSURE_DIRECTIONS) -> np.ndarray:
    """(count, 3) unit vectors spread evenly over the sphere (golden-angle spiral), deterministic."""
    k = np.arange(count) + 0.5
    z = 1.0 - 2.0 * k / count
    r = np.sqrt(1.0 - z * z)
    phi = np.pi * (3.0 - np.sqrt(5.0)) * k
    return np.stack([r * np.cos(phi), r * np.sin(phi), z], axis=1)


def _arm_length(traj: Trajectory) -> float:
    return float(traj.problem.get("tether", {}).get("arm_length_m", 2.0))


def _target_radius(traj: Trajectory) -> float:
    """Bounding radius of the target about its centre of mass (0 without a target)."""
    return float(np.linalg.norm(traj.target_vertices, axis=1).max()) if traj.target_vertices.size else 0.0


def _inscribed_radius(traj: Trajectory) -> float:
    """Distance from the centre of mass to the nearest face plane of the target's hull (0 if none)."""
    v = np.asarray(traj.target_vertices, float).reshape(-1, 3)
    if len(v) < 4:
        return 0.0
    try:
        eq = ConvexHull(v).equations  # n·x + b <= 0 inside, |n| = 1
    except QhullError:
        return 0.0
    return float(max(-eq[:, 3].max(), 0.0))


def reach_m(traj: Trajectory) -> float:
    """Reach distance from the target's centre of mass: TETHER_REACH arm lengths + its bounding radius."""
    return TETHER_REACH * _arm_length(traj) + _target_radius(traj)


def _body_frame(traj: Trajectory, k: np.ndarray | slice = slice(None)) -> tuple[np.ndarray, np.ndarray]:
    """(T,3,3) attitude matrices body -> LVLH and (T,N,3) node positions about the centre, body axes
    (of the samples ``k``)."""
    R = quat_matrix(traj.target_quat[k])
    P = np.einsum("tji,tnj->tni", R, traj.node_pos[k] - traj.target_pos[k][:, None, :])
    return R, P


@njit(cache=True)
def _reach_gap(node_pos, target_pos, edges, out):
    """Per sample, a lower bound of the distance of every node and tether segment to the target's
    centre: the nearest node's distance less half the longest element (every point of a segment
    is within half its length of an end node)."""
    for k in range(node_pos.shape[0]):
        d2 = np.inf
        for i in range(node_pos.shape[1]):
            x = node_pos[k, i, 0] - target_pos[k, 0]
            y = node_pos[k, i, 1] - target_pos[k, 1]
            z = node_pos[k, i, 2] - target_pos[k, 2]
            d2 = min(d2, x * x + y * y + z * z)
        l2 = 0.0
        for e in range(edges.shape[0]):
            i, j = edges[e, 0], edges[e, 1]
            x = node_pos[k, j, 0] - node_pos[k, i, 0]
            y = node_pos[k, j, 1] - node_pos[k, i, 1]
            z = node_pos[k, j, 2] - node_pos[k, i, 2]
            l2 = max(l2, x * x + y * y + z * z)
        out[k] = math.sqrt(d2) - 0.5 * math.sqrt(l2)


@njit(cache=True)
def _box_gap(node_pos, target_pos, out):
    """Per sample, the distance of the target's centre to the nodes' bounding box (LVLH axes; NaN
    with a non-finite node)."""
    for k in range(node_pos.shape[0]):
        g2 = 0.0
        for a in range(3):
            lo, hi = np.inf, -np.inf
            for i in range(node_pos.shape[1]):
                x = node_pos[k, i, a]
                if not math.isfinite(x):
                    lo = hi = math.nan
                    break
                lo, hi = min(lo, x), max(hi, x)
            c = target_pos[k, a]
            d = max(lo - c, 0.0) + max(c - hi, 0.0) if math.isfinite(lo) else math.nan
            g2 += d * d
        out[k] = math.sqrt(g2)


def _near(traj: Trajectory, radius: float) -> np.ndarray:
    """Indices of the samples at which a node or a tether segment may be within ``radius`` of the
    target's centre (:func:`_reach_gap`); a sample with a non-finite node counts as near."""
    d = np.empty(traj.t.size)
    _reach_gap(np.ascontiguousarray(traj.node_pos, float), np.ascontiguousarray(traj.target_pos, float),
               np.asarray(traj.edges, np.int64).reshape(-1, 2), d)
    return np.nonzero(~(d > radius * (1.0 + 1e-9) + 1e-9))[0]


def enclosure_series(traj: Trajectory) -> tuple[np.ndarray, np.ndarray]:
    """(T,) share of target vertices inside the network's convex hull, (T,) centre of mass inside it."""
    T = traj.t.size
    share = np.zeros(T)
    com_in = np.zeros(T, bool)
    if traj.target_vertices.size == 0 or traj.node_pos.shape[1] < 4:
        return share, com_in
    # the hull lies in the net's LVLH bounding box: where that misses the target's bounding sphere
    # (every vertex and the centre lie in it), nothing is inside the hull
    r_t = _target_radius(traj) * (1.0 + 1e-9) + 1e-9
    gap = np.empty(T)
    _box_gap(np.ascontiguousarray(traj.node_pos, float), np.ascontiguousarray(traj.target_pos, float), gap)
    near = np.nonzero(~(gap > r_t))[0]
    _, P = _body_frame(traj, near)  # the hull test in body axes: the vertices are fixed there
    verts = np.asarray(traj.target_vertices, float)
    tol = 1e-9
    lo, hi = P.min(axis=1, initial=np.inf) - tol, P.max(axis=1, initial=-np.inf) + tol  # the net's box, body axes
    probes = np.vstack([np.zeros((1, 3)), verts])
    maybe = np.all((probes[None] >= lo[:, None]) & (probes[None] <= hi[:, None]), axis=2).any(axis=1)
    for q in np.nonzero(maybe & np.isfinite(P).all(axis=(1, 2)))[0]:  # nothing outside the box is inside the hull
        k, pts = near[q], P[q]
        try:
            eq = ConvexHull(pts).equations  # a·x + b <= 0 inside
        except QhullError:  # flat or degenerate net: encloses nothing
            continue
        share[k] = np.all(verts @ eq[:, :3].T + eq[:, 3] <= tol, axis=1).mean()
        com_in[k] = bool(np.all(eq[:, 3] <= tol))
    return share, com_in


def closure_series(traj: Trajectory, directions: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
    """(T,) share of escape directions the network blocks and (T, K) the blocked flags per direction.

    Direction ``d`` (body axes) is blocked when the target's core, the ball of radius
    ``ρ = CORE_SHARE × inscribed radius`` about the centre of mass, swept along ``d`` out to the
    reach distance ``L`` (the capsule around the path ``{s d : 0 ≤ s ≤ L}``) meets a node or a
    tether segment of the network: the distance from the element to the path is at most ``ρ``.

    Nodes first (point to path). A segment ``a + u e`` whose endpoints both miss can only reach
    the capsule if ``dist(a) + dist(b) ≤ 2ρ + |e|`` (the distance to a convex set is 1-Lipschitz);
    those candidates get the exact segment-to-path distance: the interior stationary point
    ``u = −B/A`` (``A = |e|² − (e·d)²``, ``B = a·e − (a·d)(e·d)``, squared distance
    ``|a|² − (a·d)² + 2Bu + Au²``) when it falls on both segments, else the ends of the path.
    Nodes and segments that reach into the core itself (a net cutting through the target, which
    a contact law stiff enough for the impact does not allow) are left out."""
    D = fibonacci_directions() if directions is None else np.asarray(directions, float)
    T, K = traj.t.size, len(D)
    blocked = np.zeros((T, K), bool)
    rho = CORE_SHARE * _inscribed_radius(traj)
    N = traj.node_pos.shape[1]
    if rho <= 0.0 or T == 0 or N == 0 or K == 0:
        return blocked.mean(axis=1) if K else np.zeros(T), blocked
    L, r2 = reach_m(traj), rho * rho
    close = _near(traj, L + rho)  # elsewhere no node or segment reaches a path's capsule
    _, P = _body_frame(traj, close)
    P = np.where(np.isfinite(P), P, 1e30)  # a non-finite node blocks nothing
    edges = np.asarray(traj.edges, np.int64).reshape(-1, 2)
    i0, i1 = edges[:, 0], edges[:, 1]
    D32 = D.astype(np.float32)
    for k0 in range(0, len(close), _CHUNK):
        p = P[k0:k0 + _CHUNK]  # (t, N, 3)
        # nodes: squared distance to each path, (t, K, N) in float32 (metres: ~1e-6 m resolution)
        pd = D32 @ p.astype(np.float32).transpose(0, 2, 1)
        s = np.clip(pd, 0.0, L)
        dn2 = 2.0 * pd
        dn2 -= s
        dn2 *= s
        pp = np.einsum("tni,tni->tn", p, p)[:, None, :].astype(np.float32)
        np.subtract(pp, dn2, out=dn2)
        blk = ((dn2 <= r2) & (pp > r2)).any(axis=2)  # (t, K); a node inside the core does not count
        if len(edges):
            a, e = p[:, i0], p[:, i1] - p[:, i0]  # (t, E, 3)
            ee = np.einsum("tei,tei->te", e, e)
            ae = np.einsum("tei,tei->te", a, e)
            aa = np.einsum("tei,tei->te", a, a)
            with np.errstate(invalid="ignore", divide="ignore"):
                u0 = np.clip(np.where(ee > 0, -ae / ee, 0.0), 0.0, 1.0)
            d0 = aa + u0 * (2.0 * ae + u0 * ee)  # squared distance centre -> segment
            near = np.nonzero(((d0 > r2) & (d0 <= (L + rho) ** 2)).any(axis=0))[0]  # may reach a path
            rt, rk = np.nonzero(~blk)  # directions no node blocks: try the segments
            if rt.size and near.size:
                dn = np.sqrt(np.maximum(dn2[rt, rk], 0.0))  # (R, N)
                cand = dn[:, i0[near]] + dn[:, i1[near]] <= 2.0 * rho + np.sqrt(ee[rt][:, near])  # (R, E near)
                cand &= d0[rt][:, near] > r2  # a segment cutting through the core does not count
                ci, ei = np.nonzero(cand)
                ei = near[ei]
                ti, ki = rt[ci], rk[ci]
                ad = np.einsum("ri,ri->r", a[ti, ei], D[ki])
                ed = np.einsum("ri,ri->r", e[ti, ei], D[ki])
                ee_, ae_, aa_ = ee[ti, ei], ae[ti, ei], aa[ti, ei]
                A = ee_ - ed * ed
                B = ae_ - ad * ed
                with np.errstate(invalid="ignore", divide="ignore"):
                    u = np.where(A > 1e-12 * ee_, -B / A, -1.0)
                    sc = ad + u * ed
                    inner = (u >= 0) & (u <= 1) & (sc >= 0) & (sc <= L) & (aa_ - ad * ad + u * (2 * B + u * A) <= r2)
                    uL = np.clip(np.where(ee_ > 0, (L * ed - ae_) / ee_, 0.0), 0.0, 1.0)  # the path's far end
                far = aa_ + uL * (2 * ae_ + uL * ee_) - 2 * L * (ad + uL * ed) + L * L <= r2
                hit = inner | far
                blk[ti[hit], ki[hit]] = True
        blocked[close[k0:k0 + _CHUNK]] = blk
    return blocked.mean(axis=1), blocked


def relative_motion_series(traj: Trajectory) -> tuple[np.ndarray, np.ndarray]:
    """(T,) J kinetic energy of the network relative to the target's rigid motion, and (T, N) m/s
    each node's speed relative to the point of the target's frame it occupies.

    The velocity of a point fixed to the target, seen in LVLH, is ``v_t + ω × (r − r_t)`` with
    ``ω = R(q) target_omega``: the trajectory records the target's rate relative to the LVLH frame
    (body axes), so the frame's own turn at the orbital rate is already taken out."""
    R = quat_matrix(traj.target_quat)
    w = np.einsum("tij,tj->ti", R, traj.target_omega)  # relative to LVLH, LVLH axes
    speed = np.empty(traj.node_pos.shape[:2])
    _relative_speed(np.ascontiguousarray(traj.node_pos, float), np.ascontiguousarray(traj.node_vel, float),
                    np.ascontiguousarray(traj.target_pos, float), np.ascontiguousarray(traj.target_vel, float), w,
                    speed)
    ke = 0.5 * (speed * speed) @ np.asarray(traj.node_mass, float)
    return ke, speed


@njit(cache=True)
def _relative_speed(node_pos, node_vel, target_pos, target_vel, w, out):
    """|v − v_t − ω × (r − r_t)| of every node at every sample into ``out`` (T, N)."""
    for k in range(node_pos.shape[0]):
        for i in range(node_pos.shape[1]):
            rx = node_pos[k, i, 0] - target_pos[k, 0]
            ry = node_pos[k, i, 1] - target_pos[k, 1]
            rz = node_pos[k, i, 2] - target_pos[k, 2]
            vx = node_vel[k, i, 0] - target_vel[k, 0] - (w[k, 1] * rz - w[k, 2] * ry)
            vy = node_vel[k, i, 1] - target_vel[k, 1] - (w[k, 2] * rx - w[k, 0] * rz)
            vz = node_vel[k, i, 2] - target_vel[k, 2] - (w[k, 0] * ry - w[k, 1] * rx)
            out[k, i] = math.sqrt(vx * vx + vy * vy + vz * vz)


def _series(traj: Trajectory) -> dict:
    """Every per-sample quantity of the definition, computed once."""
    share, com_in = enclosure_series(traj)
    closure, _ = closure_series(traj)
    ke, speed = relative_motion_series(traj)
    mass = float(np.sum(traj.node_mass))
    rms = np.sqrt(2.0 * ke / mass) if mass > 0 else np.full(traj.t.size, np.inf)
    robots = np.asarray(traj.robot_nodes, np.int64)
    if robots.size:
        reach = np.linalg.norm(traj.node_pos[:, robots] - traj.target_pos[:, None, :], axis=2).max(axis=1)
        robot_speed = speed[:, robots].max(axis=1)
    else:
        reach = robot_speed = np.zeros(traj.t.size)
    closed = com_in & (closure >= 1.0)
    # or docked: every robot's gripper holds the target, and the tether joins the robots
    docked = (traj.grip.all(axis=1) if robots.size and traj.grip.size else np.zeros(traj.t.size, bool))
    docked &= traj.edges.shape[0] > 0
    moving = (rms < CO_MOTION_M_S) & (reach <= reach_m(traj))
    held = (closed | docked) & moving & np.isfinite(rms)
    return {"share": share, "com_in": com_in, "closure": closure, "ke": ke, "rms": rms, "reach": reach,
            "robot_speed": robot_speed, "held": held, "closed": closed, "docked": docked}


def held_series(traj: Trajectory, arm_length_m: float | None = None) -> tuple[np.ndarray, np.ndarray]:
    """(T,) held flags by the definition above, and (T,) m/s the network's mass-weighted RMS speed
    relative to the target's rigid motion. ``arm_length_m`` overrides the problem's arm length."""
    if arm_length_m is not None:
        traj = _with_arm(traj, arm_length_m)
    s = _series(traj)
    return s["held"], s["rms"]


def _with_arm(traj: Trajectory, arm_length_m: float) -> Trajectory:
    problem = dict(traj.problem)
    problem["tether"] = {**problem.get("tether", {}), "arm_length_m": float(arm_length_m)}
    return dataclasses.replace(traj, problem=problem)


def _nanmax(x: np.ndarray) -> float:
    """The largest finite value (NaN when there is none)."""
    x = x[np.isfinite(x)]
    return float(x.max()) if x.size else float("nan")


def assess(traj: Trajectory) -> dict:
    """Capture metrics (module docstring) of ``traj``; a flat dict of floats, ints and bools."""
    s = _series(traj)
    held = s["held"]
    t = traj.t
    final = t >= t[-1] - HOLD_S
    captured = bool(t[-1] >= HOLD_S and held[final].all())
    capture_time = float("nan")
    if captured:
        k = len(held) - 1
        while k > 0 and held[k - 1]:
            k -= 1
        capture_time = float(t[k])
    max_tension = float(traj.peak_tension.max(initial=0.0))
    E = traj.total_energy()
    work_in = np.abs(traj.energy["work_thrust"]) + np.abs(traj.energy.get("work_reel", 0.0))
    e_scale = max(abs(E[0]), np.max(work_in, initial=0.0), 1e-12)
    spin = np.rad2deg(np.linalg.norm(traj.target_omega[-1]))
    release = sum(1 for e in traj.events if e["kind"] == "release")
    grips = sum(1 for e in traj.events if e["kind"] == "grip")
    docked = int(traj.grip[-1].sum()) if traj.grip.size else 0
    breaks = [e["t"] for e in traj.events if e["kind"] == "break"]
    tangle = tangle_series(traj)
    return {
        "status": traj.status,
        "captured": captured,
        "capture_time_s": capture_time,
        "held_share": float(held[final].mean()),
        "held_by": ("net" if s["closed"][-1] else "grips" if s["docked"][-1] else "") if held[-1] else "",
        "closure": float(s["closure"][-1]),
        "max_closure": float(s["closure"].max(initial=0.0)),
        "centre_enclosed": bool(s["com_in"][-1]),
        "enclosure": float(s["share"][-1]),
        "max_enclosure": float(s["share"].max(initial=0.0)),
        "robots_docked": docked,
        "robots_gripping": docked,
        "grip_events": grips,
        "grip_releases": release,
        "relative_speed_m_s": float(s["rms"][-1]),
        "relative_kinetic_energy_j": float(s["ke"][-1]),
        "robot_relative_speed_m_s": float(s["robot_speed"][-1]),
        "robot_reach_m": float(s["reach"][-1]),
        "tangle_wraps": float(tangle["wraps"][-1]),
        "tangle_wraps_max": _nanmax(tangle["wraps"]),
        "tangle_links": float(tangle["links"][-1]),
        "tangle_links_max": _nanmax(tangle["links"]),
        "max_tension_n": max_tension,
        "breaking_load_n": float(traj.breaking_load_n),
        "tension_margin": float(traj.breaking_load_n / max_tension) if max_tension > 0 else float("inf"),
        "tether_breaks": len(breaks),
        "first_break_s": float(min(breaks)) if breaks else float("nan"),
        "robots_detached": int((traj.attached[-1] == 0).sum()) if traj.attached.size else 0,
        "max_penetration_m": float(traj.peak_penetration.max(initial=0.0)),
        "peak_contact_force_n": float(traj.peak_contact_force.max(initial=0.0)),
        "peak_robot_contact_force_n": _nanmax(traj.peak_robot_contact_force),
        "peak_tether_contact_force_n": _nanmax(traj.peak_tether_contact_force),
        "target_final_speed_m_s": float(np.linalg.norm(traj.target_vel[-1])),
        "target_final_spin_deg_s": float(spin),
        "energy_balance_error": float(np.abs(traj.energy_residual()).max() / e_scale),
        "energy_balance_error_switching_credited": float(np.abs(traj.energy_residual(credit_switching=True)).max()
                                                         / e_scale),
        "energy_switching_j": float(traj.energy["work_switching"][-1]) if "work_switching" in traj.energy else 0.0,
        "energy_dissipated_j": float(sum(traj.energy[k][-1] for k in traj.energy if k.startswith("dissipated"))),
        "duration_s": float(t[-1]),
        "wall_time_s": float(traj.wall_time_s),
        "realtime_factor": float(t[-1] / traj.wall_time_s) if traj.wall_time_s > 0 else float("nan"),
    }
