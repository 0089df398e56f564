"""The tracker's predicted warm start: the QP's solution with no thrust or keep-out row active,
an affine function of the initial deviation ``(x, y) = (x0, y0) + W δy`` from the KKT system of the
equality rows, once per linearisation (:meth:`Predictor.kkt`), laid out for the compiled per-step
product and its checks (:class:`Prediction`, :func:`.kernels.predict`): when it satisfies every
thrust and keep-out row it is the QP's optimum (up to the defects), and OSQP confirms it in one
iteration. :func:`stage_form` (a stationary window: the LQR recursion stage by stage) and
:func:`decoupled_blocks` (free robots: one small product per distinct block) are the product's
cheaper forms.
"""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp

from . import kernels


class Prediction:
    """The predicted warm start of one linearisation laid out for :func:`.kernels.predict`:
    ``x = x0 + Wx δy`` and ``y = y0 + Wy δy`` on the rows that depend on ``δy`` (written into the
    persistent buffer ``xy``; the other rows are constants: the slacks, their rows' duals, the
    inactive rows' zero duals), as one small matrix per distinct decoupled block of ``W`` (free
    robots, identical blocks) or one dense block, packed flat; the keep-out rows
    ``A_ko (x0 + W δy)`` with their row norms; the thrust rows' view on ``δu``."""

    def __init__(self, qp, solver, rep, w0, W):
        nz, nE, r_in, r_sb, m = qp.nz, qp.nE, qp.r_in, qp.r_sb, qp.m
        self.rep = rep

        # x and y in one buffer (views), y in the QP's row order: the equality rows' duals from
        # the KKT solution, 0 on the inactive rows
        xy0, Wxy = np.zeros(nz + m), np.zeros((nz + m, W.shape[1]))
        xy0[:nz], Wxy[:nz] = w0[:nz], W[:nz]
        xy0[nz:nz + r_in], Wxy[nz:nz + r_in] = w0[nz:nz + r_in], W[nz:nz + r_in]
        xy0[nz + r_sb:], Wxy[nz + r_sb:] = w0[nz + r_in:nz + nE], W[nz + r_in:nz + nE]
        self.xy = xy0
        self.x, self.y = xy0[:nz], xy0[nz:]
        rows = np.nonzero(np.any(Wxy != 0, axis=1))[0]  # the rows that depend on δy
        stages, ric_flat, rest = stage_form(qp, xy0, Wxy, rows)
        blocks = decoupled_blocks(Wxy, rows)
        # the stage recursion multiplies dense matrices (N (2 nx² + nx nu) products) but reads
        # no large W; decoupled blocks of W (free robots) need far fewer products: they are used
        # when they cost less than half (8 free robots, N = 30: 7 against 15 µs)
        N, nx, nu = qp.N, qp.nxr, qp.nu
        if stages[0] and blocks is not None and \
                N * (2 * nx * nx + nx * nu) > 2 * sum(W_t.size * c.shape[1] for W_t, c in blocks[0]):
            stages, ric_flat, rest = np.zeros(5, dtype=np.int64), np.zeros(0), rows
        self.stages, self.ric_flat, rows = stages, ric_flat, rest
        self.blocks = blocks if rest is rows else decoupled_blocks(Wxy, rest)
        if self.blocks is not None:
            types, dst = self.blocks
        elif rows.size:  # one dense block: every dependent row on the whole δy
            types, dst = [(Wxy[rows], np.arange(W.shape[1])[:, None])], rows
        else:  # the stage recursion covers every row
            types, dst = [], rows
        meta, o_w, o_c, o_d = [], 0, 0, 0
        for W_t, cols in types:
            meta.append((W_t.shape[0], W_t.shape[1], cols.shape[1], o_w, o_c, o_d))
            o_w, o_c, o_d = o_w + W_t.size, o_c + cols.size, o_d + W_t.shape[0] * cols.shape[1]
        self.meta = np.array(meta, dtype=np.int64).reshape(-1, 6)
        self.W_flat = np.concatenate([np.ascontiguousarray(W_t).ravel() for W_t, _ in types] + [np.zeros(0)])
        self.cols_flat = np.concatenate([np.ascontiguousarray(c).ravel() for _, c in types]
                                        + [np.zeros(0)]).astype(np.int64)
        self.dst_flat = np.ascontiguousarray(dst, dtype=np.int64)
        self.w0_flat = xy0[self.dst_flat].copy()
        self.gathered = np.empty(max([W_t.shape[1] * c.shape[1] for W_t, c in types], default=0))
        self.acc = np.empty(max([W_t.shape[0] * c.shape[1] for W_t, c in types], default=0))
        du = qp.cols["du"]
        self.du_lo, self.du_hi = du.start, du.stop
        self.du = self.x[du].reshape(-1, 3)  # (N·R, 3) view: robot by robot, stage by stage
        self.warm_point = (self.x, self.y, True)
        self.load_warm_start = solver.warm_starter(self.x, self.y)  # OSQP's warm start from its buffers
        self.set_keep_out(qp, w0, W)

    @property
    def kernel_args(self) -> tuple:
        """The arrays of :func:`.kernels.predict` after its step's bounds, in its order."""
        return (self.Wko, self.w0ko, self.stages, self.ric_flat, self.meta, self.W_flat, self.cols_flat,
                self.dst_flat, self.w0_flat, self.gathered, self.acc, self.xy, self.du_lo, self.du_hi)

    def set_keep_out(self, qp, w0, W):
        """The keep-out rows' part (``A_ko`` holds the window's normals: redone when they change;
        the rest depends on the linearisation only)."""
        nz = qp.nz
        Ako = qp.A.tocsr()[qp.r_ko:qp.r_sb]
        self.Wko = np.ascontiguousarray(Ako @ W[:nz])
        self.w0ko = Ako @ w0[:nz]
        self.ko_norm = np.linalg.norm(self.Wko, axis=1)
        self.tau2, self.tau2_key = None, None


def stage_form(qp, xy0, Wxy, rows, rtol=1e-12):
    """When the window is stationary (one linearisation, terminal cost at the DARE's fixed
    point), the unconstrained optimum is the LQR: stage ``k``'s ``δy_k = A_clᵏ δy``,
    ``δu_k = M_u δy_k`` and the dynamics duals ``ν_k = M_ν δy_k``, with ``A_cl, M_u, M_ν``
    read off stage 0 and 1 of ``W`` and the recursion checked against every stage of ``W``
    (to ``rtol`` of each part's largest entry; the KKT solution is refined to ~1e-14).
    Returns ``(stages, matrices flat, the rows it does not cover)`` for
    :func:`.kernels.predict`; ``stages[0] = 0`` when the recursion does not hold."""
    N, nx, nu, nz = qp.N, qp.nxr, qp.nu, qp.nz
    cy, cu, ri, rd = qp.cols["dy"], qp.cols["du"], qp.rows["init"], qp.rows["dyn"]
    ry = np.arange(cy.start, cy.start + (N + 1) * nx)
    rdu = np.arange(cu.start, cu.start + N * nu)
    rI = nz + np.arange(ri.start, ri.stop)
    rV = nz + np.arange(rd.start, rd.start + N * nx)
    covered = np.r_[ry, rdu, rI, rV]
    off = (np.zeros(5, dtype=np.int64), np.zeros(0))
    if cu.stop - cu.start != N * nu or rd.stop - rd.start != N * nx or np.any(xy0[covered] != 0):
        return (*off, rows)
    Y, U = Wxy[ry].reshape(N + 1, nx, nx), Wxy[rdu].reshape(N, nu, nx)
    V, M_0 = Wxy[rV].reshape(N, nx, nx), Wxy[rI]
    A_cl, M_u, M_nu = Y[1], U[0], V[0]
    P = np.eye(nx)
    for k in range(N + 1):
        if np.abs(Y[k] - P).max() > rtol * np.abs(Y).max():
            return (*off, rows)
        if k < N and (np.abs(U[k] - M_u @ P).max() > rtol * np.abs(U).max()
                      or np.abs(V[k] - M_nu @ P).max() > rtol * np.abs(V).max()):
            return (*off, rows)
        P = A_cl @ P
    stages = np.array([1, N, ry[0], rI[0], rV[0]], dtype=np.int64)
    flat = np.concatenate([A_cl.ravel(), M_u.T.ravel(), M_nu.T.ravel(), M_0.ravel()])
    return stages, flat, np.setdiff1d(rows, covered)


def decoupled_blocks(Wxy, rows, max_types=4):
    """When no row mixes the deviation's entries of different groups (free robots: each
    robot's in-plane and out-of-plane deviations drive only their own solution), and the
    groups' blocks of ``W`` come in at most ``max_types`` distinct values (identical robots:
    one in-plane and one out-of-plane block), the product as one small matrix product per
    distinct block, all its groups' deviations as columns: ``(types, dst)`` with
    ``types = [(W_t (rows, cols), column indices (cols, groups))]`` and ``dst`` the positions
    in ``xy`` of each type's ``(rows, groups)`` products, row-major, type after type; None
    when the deviation is coupled or the blocks differ."""
    from scipy.sparse.csgraph import connected_components

    if not rows.size:
        return None
    Wr = Wxy[rows]
    nzm = Wr != 0
    M = sp.csr_matrix(nzm.astype(float))
    nb, lab = connected_components(M.T @ M, directed=False)
    if nb < 2:
        return None
    rowlab = lab[np.argmax(nzm, axis=1)]
    groups = []  # (rows, cols, W block) of each group of deviation entries
    for g in range(nb):
        c, r = np.nonzero(lab == g)[0], np.nonzero(rowlab == g)[0]
        if r.size:
            groups.append((r, c, Wr[np.ix_(r, c)]))
    kinds: list[list] = []  # [W, [groups]] of each distinct block
    for grp in groups:
        for kind in kinds:
            if kind[0].shape == grp[2].shape and np.array_equal(kind[0], grp[2]):
                kind[1].append(grp)
                break
        else:
            if len(kinds) == max_types:
                return None
            kinds.append([grp[2], [grp]])
    types = [(np.ascontiguousarray(W), np.stack([g[1] for g in grps], axis=1)) for W, grps in kinds]
    dst = np.concatenate([rows[np.stack([g[0] for g in grps], axis=1)].ravel() for _, grps in kinds])
    return types, dst


class Predictor:
    """The predicted warm starts of a :class:`~.qp_assembly.TrackingQP` (its ``A, P, q`` and the
    bounds ``l, u`` loaded for the step), its :class:`~.qp_assembly.KeepOut` rows and OSQP
    ``solver`` (whose warm start a prediction binds). ``current``: the :class:`Prediction` of the
    last window asked for (None after :meth:`invalidate`: the QP's matrix values changed)."""

    def __init__(self, qp, keep_out, solver):
        self.qp, self.keep_out, self.solver = qp, keep_out, solver
        self._kkt: dict = {}
        self._rows: dict = {}  # Prediction per linearisation (keep-out part redone per node)
        self.current = None

    def invalidate(self) -> None:
        """Forget the current prediction (the QP's matrix values changed)."""
        self.current = None

    def kkt(self, rep: int):
        """The QP's solution with no thrust or keep-out row active, as an affine function of the
        initial deviation: ``(x, y) = (x0, y0) + Z δy``, from the KKT system of the equality rows
        (initial state, dynamics, slack pinned at 0) of a window whose stages all use the
        linearisation ``rep``. Defects are left out (they are ~1e-8 m; OSQP takes them up)."""
        from scipy.sparse.linalg import splu

        if rep in self._kkt:
            return self._kkt[rep]
        qp = self.qp
        nz, rows = qp.nz, qp.rows
        E = np.r_[np.arange(rows["init"].start, rows["dyn"].stop), np.arange(rows["slack"].start, rows["slack"].stop)]
        AE = qp.A.tocsr()[E]
        P = qp.P
        Pf = (P + P.T - sp.diags(P.diagonal())).tocsc()
        K = sp.bmat([[Pf, AE.T], [AE, None]], format="csc")
        lu = splu(K)
        rhs = np.zeros((nz + E.size, qp.nxr + 1))
        rhs[:nz, 0] = -qp.q
        rhs[nz + np.arange(qp.nxr), 1 + np.arange(qp.nxr)] = 1.0  # init rows come first in E
        sol = lu.solve(rhs)
        for _ in range(2):  # iterative refinement: the LU's error grows along the horizon (2e-12 at N = 30)
            sol += lu.solve(rhs - K @ sol)
        # [x; y of the E rows] = sol[:, 0] + sol[:, 1:] δy  (the y of a pinned slack: −penalty)
        out = (np.ascontiguousarray(sol[:, 0]), np.ascontiguousarray(sol[:, 1:]))
        self._kkt[rep] = out
        return out

    def rows(self, rep: int) -> Prediction:
        """The predictor of :meth:`kkt` laid out for the per-step product (one per
        linearisation, its keep-out part redone when the keep-out normals, i.e. the QP's matrix
        values, change): only the rows of ``x`` and ``y`` that depend on ``δy`` are multiplied
        (the slacks' and their rows' values are constants), the thrust rows are checked on ``δu``
        through the polytope, and the keep-out rows (``A_ko x``) carry their row norms for the
        step's no-product bound."""
        pp = self.current
        if pp is None or pp.rep != rep:
            w0, W = self.kkt(rep)
            pp = self._rows.get(rep)
            if pp is None:
                pp = self._rows[rep] = Prediction(self.qp, self.solver, rep, w0, W)
            else:
                pp.set_keep_out(self.qp, w0, W)
            self.current = pp
        return pp

    def window(self, k: int) -> Prediction:
        """The predictor of the window of ``k`` (one linearisation), its keep-out table loaded."""
        pp = self.current
        if pp is None or pp.rep != self.qp.lin_list[k]:
            pp = self.rows(self.qp.lin_list[k])
        return pp

    def ko_bound(self, pp: Prediction, k: int) -> float:
        """Squared bound on ‖δy‖ below which no keep-out row of the window of ``k`` can be
        violated by the prediction (``|a_i·x| <= ‖a_i W‖ ‖δy‖``, a 1e-6 relative margin for
        the exact check's roundoff); −1 when none is known. One table per plan node."""
        ko = self.keep_out
        j, k_first, table = ko.node_table(k)
        if pp.tau2_key != (j, k_first):
            n = ko.N * ko.nk
            win = np.lib.stride_tricks.sliding_window_view(table, n)[::ko.nk]  # (windows, N·nk)
            s = pp.w0ko - win  # rows' room above their lower bound at dy = 0
            with np.errstate(divide="ignore", invalid="ignore"):
                r = np.where(pp.ko_norm > 0, s / pp.ko_norm, np.where(s >= 0, np.inf, -np.inf))
            tau = r.min(axis=1, initial=np.inf) * (1 - 1e-6)
            pp.tau2 = np.where(tau > 0, tau * tau, -1.0)
            pp.tau2_key = (j, k_first)
        i = k - k_first
        return float(pp.tau2[i]) if i < pp.tau2.size else -1.0

    def predict(self, k: int, dy: np.ndarray):
        """Warm start ``(x, y)``: the solution with no thrust or keep-out row active when it
        satisfies every thrust and keep-out row (then it is the QP's optimum, up to the defects),
        else None (the caller shifts the previous solution). Only for windows of one
        linearisation (``qp.uniform[k]``), after the step's bounds are loaded. The returned
        arrays are the predictor's buffers (overwritten by the next call)."""
        qp = self.qp
        pp = self.window(k)
        code = kernels.predict(dy, qp.l, qp.u, qp.r_in, qp.r_ko, self.ko_bound(pp, k), qp.G_rows_T,
                               qp.thrust_room[k], *pp.kernel_args)
        return (pp.x, pp.y) if code == kernels.PREDICTED else None
