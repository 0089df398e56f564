"""The tracker's QP: its layout, matrices and bounds, built once per plan (:class:`TrackingQP`),
and the keep-out rows' linearisation (:class:`KeepOut`).

Variables ``z = [δy_0 … δy_N, δu_0 … δu_{N−1}, s_1 … s_N]``; rows: initial state, dynamics,
thrust polytope (one two-sided row per pair of opposite facets), keep-out half-spaces, slacks
(:mod:`.tracker` states the QP). The matrices' sparsity pattern is fixed; the entries that
depend on the window (``−A_k``, ``−B_k``, the keep-out normals, the terminal cost ``S``) come
from per-interval tables, and :meth:`TrackingQP.fill_window` puts a window's values in place,
changed entries only, returning them for OSQP's ``update``.
"""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp

from .polytope import inner_polytope, paired_normals

# lower bound of a keep-out row past the plan's end: no deviation reaches it (the row cannot bind),
# but it is finite, so the row stays an inequality for OSQP, whose rho vector (and KKT factorisation)
# would otherwise change at every step as the horizon slides past arrival (measured: ~0.9 ms a step)
KEEP_OUT_OFF_M = 1e9


class KeepOut:
    """Keep-out points (robots, + the hub ≈ robots' centroid for tethered formations), their unit
    normals at each plan node, and the rows' lower bounds along the grid.

    Attributes: ``centroid`` (a hub row), ``nk`` rows per stage, ``normal`` (J+1, nk, 3) at each
    plan node, ``points`` (n, nk, 3) the reference points relative to the target, ``active`` (n,)
    (before arrival), ``radius`` (m)."""

    def __init__(self, plan, problem, relative, y_ref: np.ndarray, t_grid: np.ndarray, jk: np.ndarray, N: int):
        R = plan.robots
        J = plan.intervals
        self.jk, self.N = jk, N
        self.centroid = problem.tether.topology != "none"
        self.nk = R + (1 if self.centroid else 0)
        radius = float(problem.approach.keep_out_radius_m)
        Y = relative(np.concatenate([plan.x[:J], plan.x[-1:]]))  # (J+1, 6R)
        pos = Y[:, :3 * R].reshape(-1, R, 3)
        pts = np.concatenate([pos, pos.mean(axis=1, keepdims=True)], axis=1) if self.centroid else pos
        self.normal = pts / np.maximum(np.linalg.norm(pts, axis=2, keepdims=True), 1e-12)  # (J+1, nk, 3)
        yr = y_ref[:, :3 * R].reshape(-1, R, 3)
        self.points = np.concatenate([yr, yr.mean(axis=1, keepdims=True)], axis=1) if self.centroid else yr
        self.active = (t_grid < plan.duration_s - 1e-9) & (radius > 0)  # before arrival only
        self.radius = radius
        self._cache = (None, None, None)
        # the rows' coefficients on δy (6R) per plan node and their fixed pattern: a robot's row
        # is n on its position, the hub's n/R on every robot's
        nxr = 6 * R
        self.pattern = np.zeros((self.nk, nxr), bool)
        self.coef = np.zeros((J + 1, self.nk, nxr))
        for i in range(R):
            self.pattern[i, 3 * i:3 * i + 3] = True
            self.coef[:, i, 3 * i:3 * i + 3] = self.normal[:, i]
        if self.centroid:
            self.pattern[R, :3 * R] = True
            self.coef[:, R, :3 * R] = np.tile(self.normal[:, R] / R, (1, R))

    def node_table(self, k: int) -> tuple[int, int, np.ndarray]:
        """``(j, k_first, table)``: the plan node ``j`` of ``k``, the first grid index of that
        node, and the lower bounds of every window starting at that node (the normal is the
        window start's) as one flat table; kept until a window of another node is asked for."""
        j = self.jk[k]
        if self._cache[0] != j:
            k_first = int(np.searchsorted(self.jk, j))
            k_last = int(np.searchsorted(self.jk, j, side="right"))  # windows starting in [k_first, k_last)
            sl = slice(k_first + 1, min(k_last + self.N, len(self.jk)))
            lb = self.radius - np.einsum("kia,ia->ki", self.points[sl], self.normal[j])
            lb[~self.active[sl]] = -KEEP_OUT_OFF_M
            self._cache = (j, k_first, lb.ravel())
        return self._cache

    def table(self, k: int) -> tuple[np.ndarray, int]:
        """The flat table of :meth:`node_table` and the offset of ``k``'s window in it."""
        c = self._cache
        if c[0] != self.jk[k]:
            c = self.node_table(k)
        return c[2], (k - c[1]) * self.nk

    def window_lower(self, k: int) -> np.ndarray:
        """:meth:`lower` read from the per-plan-node table."""
        lb, o = self.table(k)
        return lb[o:o + self.N * self.nk]

    def lower(self, k: int) -> np.ndarray:
        """Lower bounds of the keep-out rows of stages k+1..k+N, ``R − n·p_ref`` (−KEEP_OUT_OFF_M
        when inactive: past the plan's end)."""
        sl = slice(k + 1, k + self.N + 1)
        lb = self.radius - np.einsum("kia,ia->ki", self.points[sl], self.normal[self.jk[k]])
        lb[~self.active[sl]] = -KEEP_OUT_OFF_M
        return lb.ravel()


class _Entries:
    """Sparse matrix entries with a source each: a constant, or a per-interval table value of a
    horizon stage (so that the matrix can be refilled for any window from the tables)."""

    def __init__(self):
        self.r, self.c, self.v, self.stage, self.local = [], [], [], [], []

    def const(self, rows, cols, vals):
        self.r.append(np.asarray(rows).ravel()), self.c.append(np.asarray(cols).ravel())
        vals = np.broadcast_to(np.asarray(vals, float), np.asarray(rows).shape).ravel()
        self.v.append(vals), self.stage.append(np.full(vals.size, -1)), self.local.append(np.full(vals.size, -1))

    def var(self, rows, cols, stage, local):
        n = np.asarray(rows).size
        self.r.append(np.asarray(rows).ravel()), self.c.append(np.asarray(cols).ravel())
        self.v.append(np.zeros(n)), self.stage.append(np.full(n, stage)), self.local.append(np.asarray(local).ravel())

    def build(self, shape, upper=False):
        r, c = np.concatenate(self.r).astype(np.int64), np.concatenate(self.c).astype(np.int64)
        v = np.concatenate(self.v)
        stage, local = np.concatenate(self.stage), np.concatenate(self.local)
        if upper and np.any(r > c):
            raise AssertionError("P entries must be upper triangular")
        order = sp.coo_matrix((np.arange(1, r.size + 1, dtype=float), (r, c)), shape=shape).tocsc()
        order.sort_indices()
        if order.nnz != r.size:
            raise AssertionError("duplicate QP matrix entries")
        perm = order.data.astype(np.int64) - 1
        mat = sp.csc_matrix((v[perm], order.indices.copy(), order.indptr.copy()), shape=shape)
        return mat, stage[perm], local[perm]


class TrackingQP:
    """The tracker's QP for one plan, in OSQP's form ``min ½ zᵀPz + qᵀz  s.t.  l <= Az <= u``.

    Built from the settings, the horizon ``N``, the robots' count and thrust bound, the
    linearisations ``A, B`` (J+1, …), the terminal costs ``S``, the weights ``Q, R``, the plan's
    thrust per interval ``u_int``, the grid's plan intervals ``jk`` and linearisation index
    ``lin_index``, the defects and the :class:`KeepOut` rows.

    Attributes: ``P, A`` (CSC; values of window 0), ``q, l, u`` (``l, u``: the bounds loaded for
    OSQP; views ``l_in, u_in`` of the thrust rows), ``nz`` variables, ``m`` rows, ``rows`` and
    ``cols`` (slices by block: "init", "dyn", "thrust", "keep_out", "slack"; "dy", "du", "s"), their
    offsets ``r_in`` (thrust), ``r_ko`` (keep-out), ``r_sb`` (slack), ``n_ko`` keep-out rows,
    ``nE`` equality rows of the predictor (init, dynamics, pinned slacks), ``du0`` (the columns
    of the first move), ``s_cols``; the thrust polytope ``G, h_unit`` and its rows ``G_rows``
    (``two_sided``), ``G_rows_T``, the bounds per interval ``h_int, hl_int`` and per grid point
    ``hu_grid, hl_grid``; along the grid: ``lin_grid`` (linearisation of each point),
    ``uniform`` (the window from k uses one linearisation; ``uniform_list``, ``lin_list``: the
    same as lists), ``fast_keys`` (a uniform window's key, else −1), ``thr_keys`` (the plan
    interval when a window's stages lie in one, else −1), ``thrust_room`` (max |δu| a window may
    use without reaching a thrust row, −1: none known); ``defect_flat``; the warm-start shift
    maps ``xshift, yshift`` (new = old[map])."""

    def __init__(self, settings, N: int, robots: int, fmax: float, A: np.ndarray, B: np.ndarray, S: np.ndarray,
                 Q: np.ndarray, Rw: np.ndarray, u_int: np.ndarray, jk: np.ndarray, lin_index: np.ndarray,
                 defect: np.ndarray, keep_out: KeepOut, tension: tuple | None = None, penalty: float | None = None):
        s, R = settings, robots
        nxr, nu, nk = 6 * R, u_int.shape[1], keep_out.nk
        self.N, self.robots, self.nxr, self.nu, self.nk = N, R, nxr, nu, nk
        self.jk, self.lin_index = jk, lin_index
        G, hunit = inner_polytope(s.thrust_facets)
        self.G, self.h_unit = G, hunit
        # one two-sided row  −cap <= g·F <= cap  per pair of opposite facets (the symmetric
        # families: 14 facets -> 7 rows, the same polytope), else one row per facet
        Grow, self.two_sided = paired_normals(G)
        self.G_rows = Grow
        nf = Grow.shape[0]
        cap = (1.0 - s.thrust_margin) * hunit * fmax
        # per-interval thrust-bound rhs: cap − g u_ref and −cap − g u_ref (J+1, R·nf)
        gu = np.einsum("fa,jra->jrf", Grow, u_int[:, :3 * R].reshape(-1, R, 3))
        hu, hl = cap - gu, (-cap - gu if self.two_sided else np.full_like(gu, -np.inf))
        # inputs beyond the thrusts: one tension per robot (a reel-in), bounded T_min <= T <= T_max
        # by one two-sided row after the robot's thrust rows (a robot ``fixed``: T = 0)
        self.tensions = nu - 3 * R
        if self.tensions:
            t_min, t_max, fixed = tension
            T = u_int[:, 3 * R:]
            lo, hi = np.where(fixed, 0.0, t_min) - T, np.where(fixed, 0.0, t_max) - T
            hu, hl = np.concatenate([hu, hi[:, :, None]], axis=2), np.concatenate([hl, lo[:, :, None]], axis=2)
        self.nfr = nfr = hu.shape[2]  # rows per robot and stage
        self.h_int, self.hl_int = hu.reshape(len(u_int), -1), hl.reshape(len(u_int), -1)

        iy = lambda k: k * nxr  # noqa: E731
        iu = lambda k: (N + 1) * nxr + k * nu  # noqa: E731
        is_ = lambda k: (N + 1) * nxr + N * nu + (k - 1) * nk  # noqa: E731
        nz = (N + 1) * nxr + N * nu + N * nk
        r_dyn = nxr
        r_in = r_dyn + N * nxr
        r_ko = r_in + N * R * nfr
        r_sb = r_ko + N * nk
        m = r_sb + N * nk
        self.nz, self.m = nz, m
        self.rows = {"init": slice(0, nxr), "dyn": slice(r_dyn, r_in), "thrust": slice(r_in, r_ko),
                     "keep_out": slice(r_ko, r_sb), "slack": slice(r_sb, m)}
        self.cols = {"dy": slice(0, (N + 1) * nxr), "du": slice((N + 1) * nxr, (N + 1) * nxr + N * nu),
                     "s": slice((N + 1) * nxr + N * nu, nz)}

        # per-interval tables of the variable entries: −A (pattern), −B (pattern), keep-out normals
        maskA = np.any(A != 0, axis=0)
        maskB = np.any(B != 0, axis=0)
        aI, aJ = np.nonzero(maskA)
        bI, bJ = np.nonzero(maskB)
        nA, nB = aI.size, bI.size
        Jn = A.shape[0]
        # the soft rows' coefficients on δy per plan node, on their fixed pattern (keep-out: n on
        # a robot's position, the hub's n/R on every robot's; the bound uses the same n)
        pat = keep_out.pattern
        self.Atab = np.concatenate([-A[:, aI, aJ], -B[:, bI, bJ], keep_out.coef[:, pat]], axis=1)
        oA, oB, oN = 0, nA, nA + nB
        ko_cols = [np.nonzero(pat[i])[0] for i in range(nk)]
        ko_off = np.r_[0, np.cumsum([c.size for c in ko_cols])]

        E = _Entries()
        E.const(np.arange(nxr), iy(0) + np.arange(nxr), 1.0)
        for k in range(N):
            rb = r_dyn + k * nxr
            E.var(rb + aI, iy(k) + aJ, k, oA + np.arange(nA))
            E.var(rb + bI, iu(k) + bJ, k, oB + np.arange(nB))
            E.const(rb + np.arange(nxr), iy(k + 1) + np.arange(nxr), 1.0)
            for r in range(R):  # thrust polytope of robot r at stage k (then its tension row)
                rr = r_in + k * R * nfr + r * nfr + np.repeat(np.arange(nf), 3)
                cc = iu(k) + 3 * r + np.tile(np.arange(3), nf)
                E.const(rr, cc, Grow.ravel())
                if self.tensions:
                    E.const([r_in + k * R * nfr + r * nfr + nf], [iu(k) + 3 * R + r], 1.0)
        for k in range(1, N + 1):
            rb = r_ko + (k - 1) * nk
            for i in range(nk):
                if ko_cols[i].size:
                    E.var(np.full(ko_cols[i].size, rb + i), iy(k) + ko_cols[i], k,
                          oN + ko_off[i] + np.arange(ko_cols[i].size))
            E.const(rb + np.arange(nk), is_(k) + np.arange(nk), 1.0)
            E.const(r_sb + (k - 1) * nk + np.arange(nk), is_(k) + np.arange(nk), 1.0)
        Amat, self._a_stage, self._a_local = E.build((m, nz))
        self._a_var = np.nonzero(self._a_stage >= 0)[0]
        self._a_ko = self._a_local[self._a_var] >= oN  # keep-out entries (normals) among the variable ones

        # P: Q on δy_0..δy_{N−1}, S (upper triangle, union pattern) on δy_N, R on δu, nothing on s
        Smask = np.triu(np.any(np.abs(S) > 1e-14 * np.abs(S).max(), axis=0))
        sI, sJ = np.nonzero(Smask)
        self.Ptab = S[:, sI, sJ]
        Pe = _Entries()
        qd = np.diag(Q)
        for k in range(N):
            Pe.const(iy(k) + np.arange(nxr), iy(k) + np.arange(nxr), qd)
            Pe.const(iu(k) + np.arange(nu), iu(k) + np.arange(nu), np.diag(Rw))
        Pe.var(iy(N) + sI, iy(N) + sJ, N, np.arange(sI.size))
        Pmat, self._p_stage, self._p_local = Pe.build((nz, nz), upper=True)
        self._p_var = np.nonzero(self._p_stage >= 0)[0]

        self.q = np.zeros(nz)
        self.q[self.cols["s"]] = s.keep_out_penalty if penalty is None else penalty
        self.l = np.full(m, -np.inf)
        self.u = np.full(m, np.inf)
        self.l[self.rows["slack"]] = 0.0
        self.A, self.P = Amat, Pmat
        self._window = self.window_fast = None
        self.lin_grid = lin_index[jk]
        # per-step lookups done in Python (a list index costs a fraction of a numpy scalar's):
        # the window's key when all its stages use one linearisation (its values then depend
        # only on that one and the keep-out node), else −1; the thrust bounds' key when all its
        # stages lie in one plan interval (bounds h_int[j] at every stage), else −1
        changes = np.r_[0, np.cumsum(self.lin_grid[1:] != self.lin_grid[:-1])]
        n = len(jk)
        self.uniform = np.zeros(n, bool)  # window k..k+N uses one linearisation
        self.uniform[:n - N] = changes[N:] == changes[:n - N]
        Jn = len(u_int)
        # the soft rows' coefficients of each plan node: its own, or those it shares (merged)
        self.ko_index = np.asarray(getattr(keep_out, "coef_index", np.arange(Jn)), np.int64)
        self.fast_keys = np.where(self.uniform, self.lin_grid * Jn + self.ko_index[jk], -1).tolist()
        self.fill_window(0, setup=True)
        self.l[self.rows["init"]] = self.u[self.rows["init"]] = 0.0
        self.l[self.rows["dyn"]] = self.u[self.rows["dyn"]] = defect[0:N].ravel()
        self.u[self.rows["thrust"]] = self.h_int[jk[0:N]].ravel()
        self.l[self.rows["thrust"]] = self.hl_int[jk[0:N]].ravel()
        self.l[self.rows["keep_out"]] = keep_out.lower(0)
        # per-step data laid out along the grid, so that a window is a contiguous slice
        self.r_in, self.r_ko, self.r_sb = r_in, r_ko, r_sb
        self.n_ko = r_sb - r_ko
        self.defect_flat = np.ascontiguousarray(defect).ravel()
        self.hu_grid = np.ascontiguousarray(self.h_int[jk])
        self.hl_grid = np.ascontiguousarray(self.hl_int[jk])
        one = np.zeros(n, bool)
        one[:n - N + 1] = jk[:n - N + 1] == jk[N - 1:]
        self.thr_keys = np.where(one, jk, -1).tolist()
        self.uniform_list = self.uniform.tolist()
        self.lin_list = self.lin_grid.tolist()
        self.l_in, self.u_in = self.l[r_in:r_ko], self.u[r_in:r_ko]
        # the predictor's thrust check: the polytope's rows (transposed), and per window the
        # room max |δu| may use without reaching any row: min over its rows of
        # min(hu, −hl)/‖g‖₁ (1e-6 relative margin for the exact check's roundoff)
        self.G_rows_T = np.ascontiguousarray(Grow.T)
        g1 = np.tile(np.r_[np.abs(Grow).sum(axis=1), np.ones(nfr - nf)], R)
        room = (np.minimum(self.hu_grid, -self.hl_grid) / g1).min(axis=1)  # per grid point
        room_k = np.lib.stride_tricks.sliding_window_view(room, N).min(axis=1) * (1 - 1e-6)
        thrust_room = np.full(n, -1.0)
        thrust_room[:room_k.size] = np.where(room_k > 0, room_k, -1.0)
        self.thrust_room = thrust_room.tolist()
        self.nE = r_in + (m - r_sb)  # equality rows of the predictor: init, dynamics, pinned slacks
        self.s_cols = self.cols["s"]
        self.du0 = slice(self.cols["du"].start, self.cols["du"].start + nu)

        # warm-start shift maps (new = old[map])
        def shift(blocks):
            idx = []
            for start, size, count in blocks:
                b = np.arange(count)
                src = np.minimum(b + 1, count - 1)
                idx.append((start + src[:, None] * size + np.arange(size)).ravel())
            return np.concatenate(idx)

        self.xshift = shift([(0, nxr, N + 1), (iu(0), nu, N), (is_(1), nk, N)])
        # duals: init ← dyn[0] (the costate moves down one stage), dyn[k] ← dyn[k+1], …
        yinit = r_dyn + np.arange(nxr)
        self.yshift = np.concatenate([yinit, shift([(r_dyn, nxr, N), (r_in, R * nfr, N), (r_ko, nk, N),
                                                    (r_sb, nk, N)])])

    def clip_bounds(self, big: float) -> None:
        """Keep the bounds within ±``big`` (OSQP's infinity: its Python ``update()`` clips into new
        arrays at every call), in place, so that each step loads them as they are."""
        for v in (self.l, self.u, self.hl_grid, self.hu_grid):
            np.clip(v, -big, big, out=v)

    def fill_window(self, k0: int, setup: bool = False) -> dict:
        """Put the linearisations of stages k0..k0+N into ``A``'s and ``P``'s values (changed
        entries only); returns the changes as OSQP's ``update`` arguments (``Ax, Ax_idx, Px,
        Px_idx``; empty: none)."""
        win_ko = self.ko_index[self.jk[k0]]  # keep-out normals: the plan node at the window's start, for every stage
        # a window of one linearisation: its values depend only on that one and the keep-out node
        fast = self.fast_keys[k0] if not setup else -1
        if fast >= 0 and fast == self.window_fast:
            return {}
        win = self.lin_grid[k0:k0 + self.N + 1].copy()  # (merged intervals' tables are equal)
        key = (win, win_ko)
        self.window_fast = fast
        if self._window is not None and np.array_equal(win, self._window[0]) and win_ko == self._window[1]:
            return {}
        self._window = key
        rows = np.where(self._a_ko, win_ko, win[self._a_stage[self._a_var]])
        av = self.Atab[rows, self._a_local[self._a_var]]
        pv = self.Ptab[win[self._p_stage[self._p_var]], self._p_local[self._p_var]]
        if setup:
            self.A.data[self._a_var] = av
            self.P.data[self._p_var] = pv
            return {}
        kw = {}
        ch = np.nonzero(self.A.data[self._a_var] != av)[0]
        if ch.size:
            self.A.data[self._a_var[ch]] = av[ch]
            kw.update(Ax=av[ch], Ax_idx=self._a_var[ch])
        ch = np.nonzero(self.P.data[self._p_var] != pv)[0]
        if ch.size:
            self.P.data[self._p_var[ch]] = pv[ch]
            kw.update(Px=pv[ch], Px_idx=self._p_var[ch])
        return kw
