"""The crawl: docked robots move over the target's surface one at a time, the others anchored
(paper §5: the robots "crawl onto the satellite's surface with each robot moving one by one").

Model (target body frame, the hub held still by the anchored arms)
------------------------------------------------------------------
- The moving robot's centre (its grip anchor) follows a **surface path** from where it grips to
  its goal: the central projection of the chord between the two anchors onto the surface offset
  by the anchor's standoff (straight on each face, a circular arc of the standoff's radius around
  each edge, as the simulator's rolling gripper goes). ``s`` is the arc length along it,
  ``0 ≤ ṡ ≤ robots.roll_speed_m_s``, ``|s̈| ≤ accel_m_s2``.
- Its arm lies on the surface from the hub: the shortest it can be at ``s`` is ``d(s)``, the
  taut length over the faces of the docked network's own arm path
  (``tetheropt.capture.docked.surface_path``, the central projection of the chord hub → robot
  onto the face planes): the shortest line from the hub over the edges that path crosses to the
  robot's centre (``_arm_distance``; a taut arm takes the shortest route, the projected path
  itself is up to 4 cm longer over an edge); sampled along the robot's path (``DISTANCE_SAMPLES``) and interpolated by
  a cubic B-spline. The deployed length ``l`` keeps ``d(s) ≤ l ≤ d(s) + slack_m`` (taut, not
  stretched) at the nodes and mid-interval, ``|l̇| ≤ reels.max_rate_m_s``,
  ``|l̈| ≤ reels.max_accel_m_s2``.
- Objective: minimum time plus ``EFFORT_WEIGHT ∫ (s̈²/a_max² + l̇²/v_reel²) dt``.

Transcription: ``N`` intervals of ``T/N`` (``T`` free), ``s̈`` and ``l̇`` piecewise constant,
exact double-integrator steps; solved by IPOPT (``casadi.nlpsol``, the solver file's ``[ipopt]``
options). ``MultipleShooting`` is not used: it shoots a ``FormationModel`` in LVLH, while the
crawl's states are a path coordinate and a reel length.

Order of moves: greedy, one robot at a time. Among the robots still to move, those whose arm's
pull on the hub (along the arm's first surface segment, at the start and at the goal of its move)
the anchored arms can balance with tensions ≥ 0 (non-negative least squares in the hub's tangent
plane) come first; among them the shortest move. Balanced first because the hub is a free node
held only by the arms: an unbalanced pull drags it, and the other arms' paths with it; shortest
first because a short move returns a robot to the anchored set soonest (on the 'x' every move is
balanced, so the order is by length, ties by robot index).

Limits: the hub is held where the plan starts (the anchored arms' stretch and the mover's pull
move it by centimetres); the arm's friction over an edge, which can hold it off the taut path, is
not modelled (the controller's tension loop and clutch take the difference); moves do not
overlap, so a ``min_anchored`` below R − 1 changes nothing; a goal opposite its robot (chord
through the centre of mass) needs an intermediate goal.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import casadi as ca
import numpy as np
from scipy.optimize import nnls

from ..errors import PlanFailed, ProblemError
from ..problem import Problem
from ..sim import kernels as K
from ..sim.gjk import point_query
from .solver import load_solver

__all__ = ["CrawlMove", "CrawlPlan", "crawl", "anchor_path"]

DEFAULT_INTERVALS = 40
DEFAULT_SLACK_M = 0.02  # l ≤ d(s) + this: the arm stays taut
DEFAULT_ACCEL_M_S2 = 0.5  # |s̈|: the roll speed (0.1-0.2 m/s) in 0.2-0.4 s
EFFORT_WEIGHT = 1e-3
DISTANCE_SAMPLES = 41  # d(s) samples along a move
PATH_SAMPLES = 400  # samples of a move's anchor path
BALANCE_TOL = 1e-3  # relative NNLS residual below which the anchored arms balance the mover's pull
CRAWL_MAX_ITER = 500
CENTRE_CLEARANCE = 0.2  # a move's chord nearer the centre of mass than this × the inradius is refused


@dataclass
class CrawlMove:
    """One robot's planned move (target body frame, SI; times from the move's start).

    ``t`` (N+1,); ``s``, ``speed`` (N+1,) arc length along the path and its rate; ``anchor``
    (N+1, 3) the robot's centre; ``contact`` (N+1, 3) the surface point below it (the edge itself
    on an edge's arc); ``arm_length`` (N+1,) the planned deployed length; ``distance`` (N+1,) the
    taut length over the surface hub → robot ``d(s)``; ``reel_rate`` (N,) m/s on each interval,
    positive reels in (as ``Command.reel_rate``: −l̇); ``accel`` (N,); ``path_s``, ``path_anchor``,
    ``path_contact``: the dense path (``PATH_SAMPLES``), ``path_roll`` the surface point to roll
    toward from each sample (what ``Command.roll_to`` takes; past an edge's arc:
    ``_roll_targets``); ``goal`` (3,) the goal's surface point; ``stats``: IPOPT's status,
    iterations, solve time."""

    robot: int
    t: np.ndarray
    s: np.ndarray
    speed: np.ndarray
    accel: np.ndarray
    anchor: np.ndarray
    contact: np.ndarray
    arm_length: np.ndarray
    distance: np.ndarray
    reel_rate: np.ndarray
    path_s: np.ndarray
    path_anchor: np.ndarray
    path_contact: np.ndarray
    path_roll: np.ndarray
    goal: np.ndarray
    stats: dict = field(default_factory=dict)

    @property
    def duration_s(self) -> float:
        return float(self.t[-1])

    @property
    def length_m(self) -> float:
        return float(self.path_s[-1])

    def contact_at(self, s: float) -> np.ndarray:
        """The path's surface point at arc length ``s`` (clipped to the path)."""
        s = float(np.clip(s, 0.0, self.path_s[-1]))
        return np.array([np.interp(s, self.path_s, self.path_contact[:, a]) for a in range(3)])

    def roll_target(self, s: float) -> np.ndarray:
        """The surface point to roll toward from arc length ``s`` (``path_roll``)."""
        i = int(np.clip(np.searchsorted(self.path_s, s), 0, self.path_s.size - 1))
        return self.path_roll[i]

    def s_at(self, t: float) -> float:
        return float(np.interp(t, self.t, self.s))

    def reel_rate_at(self, t: float) -> float:
        """The planned reel rate (positive reels in) at move time ``t``; 0 outside the move."""
        if t < 0.0 or t >= self.t[-1]:
            return 0.0
        return float(self.reel_rate[min(int(np.searchsorted(self.t, t, side="right")) - 1, self.reel_rate.size - 1)])


@dataclass
class CrawlPlan:
    """The moves in the order they are flown (``order``: robot indices), the goals (R, 3; NaN:
    the robot stays), ``min_anchored``, the hub's body-frame position, the solver stats per move,
    the planner's ``settings`` and ``duration_s`` (the moves' durations summed: they run one
    after the other)."""

    moves: list
    order: list
    goals: np.ndarray
    min_anchored: int
    hub: np.ndarray
    stats: list
    settings: dict = field(default_factory=dict)
    order_rule: str = "balanced, then shortest move first"

    @property
    def duration_s(self) -> float:
        return float(sum(m.duration_s for m in self.moves))


def _rotation(quat) -> np.ndarray:
    Rm = np.zeros((3, 3))
    K.quat_to_matrix(np.asarray(quat, float), Rm)
    return Rm


def _query(model, p):
    return point_query(float(p[0]), float(p[1]), float(p[2]), model.verts, model.face_n, model.face_h,
                       np.zeros(5, np.int64))


def _offset_point(model, u, standoff):
    """The point along the unit ray ``u`` from the centre of mass at distance ``standoff`` from the
    contact core (bisection: the distance grows along a ray leaving a convex body)."""
    lo = 0.0
    hi = 1.0
    while _query(model, hi * u)[0] < standoff:
        hi *= 2.0
    for _ in range(60):
        mid = 0.5 * (lo + hi)
        if _query(model, mid * u)[0] < standoff:
            lo = mid
        else:
            hi = mid
    return 0.5 * (lo + hi) * u


def anchor_path(model, a_b, b_b, standoff, key: str = "goals") -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(arc length (S,), anchor points (S, 3), surface points (S, 3)) of the path between the
    anchors ``a_b`` and ``b_b`` (body frame) at ``standoff`` from the contact core: each chord
    point's ray from the centre of mass meets the offset surface (module docstring); ``key`` names
    the goal in the error for a chord through the centre of mass."""
    edge_r = model.prm[K.P_EDGE_R]
    w = np.linspace(0.0, 1.0, PATH_SAMPLES)[:, None]
    chord = (1.0 - w) * np.asarray(a_b, float) + w * np.asarray(b_b, float)
    a, b = np.asarray(a_b, float), np.asarray(b_b, float)
    w_c = float(np.clip(-(a @ (b - a)) / max(float((b - a) @ (b - a)), 1e-300), 0.0, 1.0))
    if np.linalg.norm(a + w_c * (b - a)) < CENTRE_CLEARANCE * float(model.face_h.min() + model.prm[K.P_EDGE_R]):
        raise ProblemError(key, "the move's chord passes by the target's centre of mass (the goal is about"
                                " opposite the robot): give an intermediate goal")
    norms = np.linalg.norm(chord, axis=1)
    anchors = np.array([_offset_point(model, c / n, standoff) for c, n in zip(chord, norms)])
    contacts = np.empty_like(anchors)
    for i, p in enumerate(anchors):
        d, nx, ny, nz, cx, cy, cz = _query(model, p)
        contacts[i] = (cx + edge_r * nx, cy + edge_r * ny, cz + edge_r * nz)
    s = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(anchors, axis=0), axis=1))])
    return s, anchors, contacts


def _clear(model, a, b, tether_r):
    """(S,) whether the segments a → b (rows; a or b may be one point) clear the target (sampled)."""
    lam = np.linspace(0.0, 1.0, 17)[1:-1]
    a, b = np.broadcast_arrays(np.atleast_2d(a), np.atleast_2d(b))
    pts = a[:, None, :] + lam[None, :, None] * (b - a)[:, None, :]
    height = (pts @ model.face_n.T - model.face_h).max(axis=2)  # distance outside the core's face planes
    return (height >= model.prm[K.P_EDGE_R] + 0.5 * tether_r).all(axis=1)


def _edge(model, fa, fb):
    """The core's edge shared by faces ``fa`` and ``fb`` as (A, B, outward unit bisector), or None."""
    v = model.verts
    scale = max(float(np.abs(v).max()), 1e-9)
    on = np.abs(v @ model.face_n[[fa, fb]].T - model.face_h[[fa, fb]]) <= 1e-9 * scale
    both = np.flatnonzero(on.all(axis=1))
    if both.size != 2:
        return None
    n = model.face_n[fa] + model.face_n[fb]
    return v[both[0]], v[both[1]], n / np.linalg.norm(n)


def _arm_distance(model, hub_b, contact, anchor, tether_r):
    """The taut arm's length from the hub to a robot whose centre is ``anchor`` over ``contact``.

    The docked network's arm path (``surface_path`` hub → contact, the central projection onto
    the face planes) gives the faces the arm lies on and so the edges it crosses; the taut arm is
    the shortest line hub → edge crossings → robot's centre with each crossing on its edge (stood
    off by the edge radius and the tether's): a convex problem in the crossings' positions along
    their edges. The straight line hub → centre where it clears the target (both stand off it)."""
    from ..capture.docked import surface_path

    hub_b, anchor = np.asarray(hub_b, float), np.asarray(anchor, float)
    if _clear(model, hub_b, anchor, tether_r)[0]:
        return float(np.linalg.norm(anchor - hub_b))
    q = surface_path(model, hub_b, contact, tether_r)
    face = np.argmax(q @ model.face_n.T - model.face_h, axis=1)
    seq = [int(face[0])] + [int(f) for f, g in zip(face[1:], face[:-1]) if f != g]
    edges = [_edge(model, a, b) for a, b in zip(seq[:-1], seq[1:])]
    if not edges or any(e is None for e in edges):  # through a vertex: along the projected path itself
        path = np.vstack([hub_b, q, anchor])
        return float(np.linalg.norm(np.diff(path, axis=0), axis=1).sum())
    off = model.prm[K.P_EDGE_R] + tether_r
    A = np.array([e[0] + off * e[2] for e in edges])
    D = np.array([e[1] - e[0] for e in edges])

    def length(x):
        seg = np.diff(np.vstack([hub_b, A + x[:, None] * D, anchor]), axis=0)
        return float(np.linalg.norm(seg, axis=1).sum()), seg

    # start at the projected path's crossings; projected Newton on the box 0 <= x <= 1 (the length
    # is convex in x: a sum of norms of affine maps), its Hessian tridiagonal
    x = []
    for (a, b), e, Dk in zip(zip(seq[:-1], seq[1:]), edges, D):
        i = int(np.flatnonzero((face[:-1] == a) & (face[1:] == b))[0])
        x.append(float(np.clip((q[i] - e[0]) @ Dk / (Dk @ Dk), 0.0, 1.0)))
    x = np.array(x)
    f, seg = length(x)
    for _ in range(50):
        n = np.maximum(np.linalg.norm(seg, axis=1), 1e-12)
        u = seg / n[:, None]
        g = np.einsum("ij,ij->i", u[:-1] - u[1:], D)
        P = (np.eye(3)[None] - u[:, :, None] * u[:, None, :]) / n[:, None, None]  # segment Hessians
        H = np.diag(np.einsum("ki,kij,kj->k", D, P[:-1] + P[1:], D))
        off = -np.einsum("ki,kij,kj->k", D[:-1], P[1:-1], D[1:])
        H += np.diag(off, 1) + np.diag(off, -1)
        free = ~(((x <= 0.0) & (g > 0)) | ((x >= 1.0) & (g < 0)))  # bounds not holding the step
        step = np.zeros_like(x)
        if free.any():
            Hf = H[np.ix_(free, free)] + 1e-12 * np.eye(int(free.sum()))
            step[free] = -np.linalg.solve(Hf, g[free])
        lam = 1.0
        while True:
            xn = np.clip(x + lam * step, 0.0, 1.0)
            fn, segn = length(xn)
            if fn <= f or lam < 1e-6:
                break
            lam *= 0.5
        done = f - fn < 1e-13
        x, f, seg = xn, min(f, fn), segn
        if done:
            break
    return f


def _roll_targets(model, anchors, contacts):
    """Per path sample, the surface point to roll toward: its own, or over an edge's arc (where the
    surface point is the edge itself, whose normal is ambiguous) the first one past the arc."""
    n = anchors - contacts
    n /= np.maximum(np.linalg.norm(n, axis=1, keepdims=True), 1e-12)
    on_face = (n @ model.face_n.T).max(axis=1) > 1.0 - 1e-9
    out = contacts.copy()
    nxt = len(contacts) - 1
    for i in range(len(contacts) - 1, -1, -1):
        if on_face[i]:
            nxt = i
        else:
            out[i] = contacts[nxt]
    return out


def _hub_pull(model, hub_b, contact, tether_r):
    """Unit direction (body frame) in which an arm to ``contact`` leaves the hub."""
    from ..capture.docked import surface_path

    path = surface_path(model, hub_b, contact, tether_r)
    d = path[min(8, len(path) - 1)] - path[0]
    n = np.linalg.norm(d)
    return d / n if n > 0 else d


def _balance_residual(pull, anchored_pulls, normal):
    """Relative residual of balancing ``pull`` at the hub by the anchored arms (tensions ≥ 0), in
    the hub's tangent plane (the surface takes the normal part)."""
    if not anchored_pulls:
        return 1.0
    P = np.eye(3) - np.outer(normal, normal)
    A = (P @ np.array(anchored_pulls).T)
    b = -(P @ pull)
    if np.linalg.norm(b) < 1e-12:
        return 0.0
    _, res = nnls(A, b)
    return float(res / np.linalg.norm(b))


def _solve_move(problem, r, s_grid, dist, l0, *, N, slack, accel, ipopt) -> dict:
    """Minimum-time profile of one move (module docstring): returns t, s, v, a, l, w, stats."""
    S = float(s_grid[-1])
    vmax = problem.robots.roll_speed_m_s
    wmax = problem.reels.max_rate_m_s
    jmax = problem.reels.max_accel_m_s2
    dfun = ca.interpolant(f"d{r}", "bspline", [s_grid.tolist()], dist.tolist())
    T = ca.SX.sym("T")
    s = ca.SX.sym("s", N + 1)
    v = ca.SX.sym("v", N + 1)
    l = ca.SX.sym("l", N + 1)  # noqa: E741
    a = ca.SX.sym("a", N)
    w = ca.SX.sym("w", N)  # l̇
    dt = T / N
    g, lbg, ubg = [], [], []

    def row(expr, lo, hi):
        g.append(expr)
        lbg.append(lo)
        ubg.append(hi)

    J = T
    for k in range(N):
        row(s[k + 1] - s[k] - v[k] * dt - 0.5 * a[k] * dt**2, 0.0, 0.0)
        row(v[k + 1] - v[k] - a[k] * dt, 0.0, 0.0)
        row(l[k + 1] - l[k] - w[k] * dt, 0.0, 0.0)
        J = J + EFFORT_WEIGHT * dt * ((a[k] / accel) ** 2 + (w[k] / wmax) ** 2)
        if k + 1 < N:
            row(w[k + 1] - w[k] - jmax * dt, -np.inf, 0.0)  # the winch's slew limit
            row(w[k + 1] - w[k] + jmax * dt, 0.0, np.inf)
    # the arm taut along the whole move, at the nodes and mid-interval (d is evaluated on s clipped to the path)
    sx = ca.SX.sym("sx")
    d_of = ca.Function("d_of", [sx], [dfun(ca.fmin(ca.fmax(sx, 0.0), S))])
    for k in range(N + 1):
        row(l[k] - d_of(s[k]), 0.0, slack)
    for k in range(N):
        sm = s[k] + 0.5 * v[k] * dt + 0.125 * a[k] * dt**2
        row(0.5 * (l[k] + l[k + 1]) - d_of(sm), 0.0, slack)
    x = ca.vertcat(T, s, v, l, a, w)
    nlp = {"x": x, "f": J, "g": ca.vertcat(*g)}
    opts = {k: v_ for k, v_ in ipopt.items()}
    opts.setdefault("max_iter", CRAWL_MAX_ITER)
    solver = ca.nlpsol(f"crawl{r}", "ipopt", nlp, {"ipopt": opts, "print_time": False, "error_on_fail": False})
    inf = np.inf
    T_lo = S / vmax
    lbx = np.concatenate([[0.5 * T_lo], np.full(N + 1, 0.0), np.full(N + 1, 0.0), np.full(N + 1, -inf),
                          np.full(N, -accel), np.full(N, -wmax)])
    ubx = np.concatenate([[20.0 * T_lo + 10.0], np.full(N + 1, S), np.full(N + 1, vmax), np.full(N + 1, inf),
                          np.full(N, accel), np.full(N, wmax)])
    o_s, o_v, o_l = 1, 2 + N, 3 + 2 * N
    for o, k, val in ((o_s, 0, 0.0), (o_s, N, S), (o_v, 0, 0.0), (o_v, N, 0.0), (o_l, 0, l0)):
        lbx[o + k] = ubx[o + k] = val
    # guess: a trapezoidal speed profile, the arm at the middle of its band
    T0 = S / vmax + vmax / accel
    tg = np.linspace(0.0, T0, N + 1)
    ramp = vmax / accel
    vg = np.minimum(vmax, np.minimum(tg, T0 - tg) / ramp * vmax).clip(0.0)
    sg = np.concatenate([[0.0], np.cumsum(0.5 * (vg[1:] + vg[:-1]) * np.diff(tg))])
    sg *= S / sg[-1]
    lg = np.interp(sg, s_grid, dist) + 0.5 * slack
    lg[0] = l0
    ag = np.diff(vg) / np.diff(tg)
    wg = np.diff(lg) / np.diff(tg)
    x0 = np.concatenate([[T0], sg, vg, lg, ag.clip(-accel, accel), wg.clip(-wmax, wmax)])
    t0 = time.perf_counter()
    sol = solver(x0=x0, lbx=lbx, ubx=ubx, lbg=np.array(lbg), ubg=np.array(ubg))
    wall = time.perf_counter() - t0
    st = solver.stats()
    xs = np.asarray(sol["x"]).ravel()
    stats = {"status": st.get("return_status", ""), "success": bool(st.get("success", False)),
             "iterations": int(st.get("iter_count", -1)), "solve_s": wall}
    Tf = float(xs[0])
    d_k = np.array([float(dfun(min(max(x, 0.0), S))) for x in xs[o_s:o_s + N + 1]])  # the B-spline the rows use
    return {"d": d_k, "t": np.linspace(0.0, Tf, N + 1), "s": xs[o_s:o_s + N + 1], "v": xs[o_v:o_v + N + 1],
            "l": xs[o_l:o_l + N + 1], "a": xs[4 + 3 * N:4 + 4 * N], "w": xs[4 + 4 * N:4 + 5 * N], "stats": stats}


def crawl(problem: Problem, state, goals, *, min_anchored: int | None = None, solver=None,
          intervals: int = DEFAULT_INTERVALS, slack_m: float = DEFAULT_SLACK_M,
          accel_m_s2: float = DEFAULT_ACCEL_M_S2, model=None) -> CrawlPlan:
    """Plan the crawl of a docked network (paper §5; module docstring).

    ``state``: a ``SimState`` whose robots grip (e.g. ``docked(...).state``), the ``Simulator``, or
    an ``Observation`` (what the robots see: a controller re-plans from it); ``goals`` (R, 3) m,
    body-frame surface points each robot crawls to (a NaN row: it stays); ``min_anchored``: robots
    gripped and still at every moment, default and at most R − 1 (one moves at a time);
    ``solver``: a solver file or name (its ``[ipopt]`` options), default ``solvers/ipopt.toml``.
    ``intervals``, ``slack_m``, ``accel_m_s2``: the transcription's N, the arm's slack band, the
    bound on s̈; ``model``: the problem's compiled ``SimModel`` (default: compiled here).
    Raises ``ProblemError`` on bad input, ``PlanFailed`` when IPOPT does not converge."""
    from ..capture.docked import surface_point
    from ..sim.model import compile_model

    if hasattr(state, "model") and hasattr(state, "state"):  # a Simulator
        model, state = state.model, state.state
    elif model is None:
        model = compile_model(problem, check_dt=False)
    R = problem.robots.count
    G = np.asarray(goals, float)
    if G.shape != (R, 3):
        raise ProblemError("goals", f"expected ({R}, 3) m, body frame (got shape {G.shape})")
    if min_anchored is None:
        min_anchored = R - 1
    if int(min_anchored) != min_anchored or not 0 <= min_anchored <= R - 1:
        raise ProblemError("min_anchored", f"must be an integer in [0, {R - 1}]: robots move one at a time,"
                                           f" so at most R − 1 = {R - 1} stay anchored (got {min_anchored})")
    grip = np.asarray(state.grip_on if hasattr(state, "grip_on") else state.grip) != 0
    moving = [r for r in range(R) if np.all(np.isfinite(G[r]))]
    for r in range(R):
        if not np.all(np.isfinite(G[r])) and np.any(np.isfinite(G[r])):
            raise ProblemError(f"goals[{r}]", f"must be a point or all NaN (stays) (got {G[r].tolist()})")
    for r in moving:
        if not grip[r]:
            raise ProblemError(f"goals[{r}]", f"robot {r} does not grip: only a gripping robot can crawl")
    for r in moving:
        surface_point(model, G[r], f"goals[{r}]")
    if moving and int(grip.sum()) - 1 < min_anchored:
        raise ProblemError("min_anchored", f"{int(grip.sum())} robots grip: with one moving, {int(grip.sum()) - 1}"
                                           f" stay anchored, fewer than {min_anchored}")
    settings = load_solver("ipopt" if solver is None else solver)
    ipopt = dict(settings.ipopt)

    Rm = _rotation(state.target_quat)
    hub_node = int(model.arm_nodes[0, model.arm_count[0]])
    pos = state.pos if hasattr(state, "pos") else state.node_pos
    hub_b = Rm.T @ (np.asarray(pos[hub_node], float) - np.asarray(state.target_pos, float))
    q = _query(model, hub_b)
    hub_n = np.array(q[1:4])
    tether_r = 0.5 * problem.tether.diameter_m
    edge_r = model.prm[K.P_EDGE_R]

    anchors = np.array(state.grip_anchor, float).copy()
    contacts = np.empty((R, 3))
    for r in range(R):
        d, nx, ny, nz, cx, cy, cz = _query(model, anchors[r])
        contacts[r] = (cx + edge_r * nx, cy + edge_r * ny, cz + edge_r * nz)
    # each move's path (from where the robot grips now: moves are independent of one another)
    paths = {}
    for r in moving:
        standoff = _query(model, anchors[r])[0]
        d, nx, ny, nz, cx, cy, cz = _query(model, G[r])
        goal_anchor = np.array([cx, cy, cz]) + standoff * np.array([nx, ny, nz])
        paths[r] = anchor_path(model, anchors[r], goal_anchor, standoff, f"goals[{r}]")

    todo = [r for r in moving if paths[r][0][-1] > 1e-4]
    order = []
    here = contacts.copy()
    while todo:
        def key(r):
            others = [_hub_pull(model, hub_b, here[o], tether_r) for o in range(R) if o != r and grip[o]]
            res = max(_balance_residual(_hub_pull(model, hub_b, c, tether_r), others, hub_n)
                      for c in (here[r], paths[r][2][-1]))
            return (res > BALANCE_TOL, round(float(paths[r][0][-1]), 3), r)  # lengths to the mm: ties by index
        nxt = min(todo, key=key)
        order.append(nxt)
        todo.remove(nxt)
        here[nxt] = paths[nxt][2][-1]

    moves, stats = [], []
    for r in order:
        ps, pa, pc = paths[r]
        idx = np.linspace(0, PATH_SAMPLES - 1, DISTANCE_SAMPLES).round().astype(int)
        s_grid = ps[idx]
        dist = np.array([_arm_distance(model, hub_b, pc[i], pa[i], tether_r) for i in idx])
        l_now = float(state.arm_length[r])
        l0 = float(np.clip(l_now, dist[0], dist[0] + slack_m))
        sol = _solve_move(problem, r, s_grid, dist, l0, N=int(intervals), slack=float(slack_m),
                          accel=float(accel_m_s2), ipopt=ipopt)
        st = dict(sol["stats"], robot=r)
        stats.append(st)
        s_k = np.clip(sol["s"], 0.0, ps[-1])
        anc = np.array([[np.interp(x, ps, pa[:, a]) for a in range(3)] for x in s_k])
        con = np.array([[np.interp(x, ps, pc[:, a]) for a in range(3)] for x in s_k])
        move = CrawlMove(robot=r, t=sol["t"], s=sol["s"], speed=sol["v"], accel=sol["a"], anchor=anc, contact=con,
                         arm_length=sol["l"], distance=sol["d"], reel_rate=-sol["w"], path_s=ps, path_anchor=pa,
                         path_contact=pc, path_roll=_roll_targets(model, pa, pc), goal=G[r].copy(), stats=st)
        moves.append(move)
        if not st["success"]:
            raise PlanFailed(f"crawl: robot {r}'s move did not converge ({st['status']})", status=st["status"],
                             plan=CrawlPlan(moves, order, G.copy(), int(min_anchored), hub_b, stats))
    return CrawlPlan(moves=moves, order=order, goals=G.copy(), min_anchored=int(min_anchored), hub=hub_b, stats=stats,
                     settings={"intervals": int(intervals), "slack_m": float(slack_m), "accel_m_s2": float(accel_m_s2),
                               "solver": solver})
