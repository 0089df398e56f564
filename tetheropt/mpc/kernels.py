"""Numba kernels of the tracker's per-step work: the deviation, the step's bounds and the
predicted warm start with its checks in one compiled call before OSQP, the solution's check and
copy with the command in one after it, so that the step around OSQP's own calls costs a few
microseconds rather than the tens a chain of NumPy calls costs in Python.

The layouts are :class:`~tetheropt.mpc.tracker.Tracker`'s (its module docstring): ``l, u`` are the
QP's bounds, rows ``[0, nx)`` the initial state, ``[nx, r_in)`` the dynamics (defects),
``[r_in, r_ko)`` the thrust rows (``nf`` per robot and stage), ``[r_ko, r_sb)`` the keep-out rows.
Nothing here allocates.
"""

from __future__ import annotations

import numba as nb
import numpy as np

PREDICTED, NOT_FINITE, REFUSED_KEEP_OUT, REFUSED_THRUST, NOT_PREDICTED = 1, 0, 2, 3, 4  # (the last: Tracker)


@nb.njit(cache=True)
def deviation(pos, vel, tpos, tvel, y_ref_k, dy) -> bool:
    """``δy = [r_i − c, v_i − ċ] − y_ref[k]`` into ``dy`` (6R,); False when not finite."""
    R = pos.shape[0]
    n3 = 3 * R
    finite = True
    for i in range(R):
        for a in range(3):
            p = (pos[i, a] - tpos[a]) - y_ref_k[3 * i + a]
            v = (vel[i, a] - tvel[a]) - y_ref_k[n3 + 3 * i + a]
            dy[3 * i + a] = p
            dy[n3 + 3 * i + a] = v
            finite &= (p - p == 0.0) & (v - v == 0.0)  # False for NaN and ±inf
    return finite


@nb.njit(cache=True)
def take_solution(x, y, x_buf, y_buf, s_lo, s_hi, du_lo, u_ref_k, cmd, n_thrust=-1):
    """An OSQP solution's check and copy: ``x, y`` into ``x_buf, y_buf``, the command
    ``u_ref_k + δu_0`` (``δu_0`` at ``x[du_lo:]``) into ``cmd``; returns ``(largest keep-out slack
    max(0, x[s_lo:s_hi]), largest robot thrust norm² of the command)`` when every entry of ``x``
    is finite, else ``(NaN, NaN)`` (the buffers are then partly written). The thrusts are the
    command's first ``n_thrust`` entries (−1: all of it), any others (a reel-in's tensions) follow."""
    for i in range(x.size):
        v = x[i]
        if not v - v == 0.0:  # NaN or ±inf
            return np.nan, np.nan
        x_buf[i] = v
    for i in range(y.size):
        y_buf[i] = y[i]
    m = 0.0
    for i in range(s_lo, s_hi):
        m = max(m, x[i])
    f2 = 0.0
    nt = cmd.size if n_thrust < 0 else n_thrust
    for r in range(nt // 3):
        n2 = 0.0
        for a in range(3):
            c = u_ref_k[3 * r + a] + x[du_lo + 3 * r + a]
            cmd[3 * r + a] = c
            n2 += c * c
        f2 = max(f2, n2)
    for i in range(3 * (nt // 3), cmd.size):
        cmd[i] = u_ref_k[i] + x[du_lo + i]
    return m, f2


@nb.njit(cache=True)
def load_bounds(dy, l, u, defect_flat, k, N, ko_table, ko_offset, r_ko, n_ko) -> None:
    """The step's varying bounds: initial state ``δy_0 = dy``, the defect window ``c_k..c_{k+N−1}``
    (equality rows) and the keep-out lower bounds (``n_ko`` entries of the plan node's table
    from ``ko_offset``). The thrust bounds change only across plan nodes (loaded by the caller)."""
    nx = dy.size
    for i in range(nx):
        l[i] = dy[i]
        u[i] = dy[i]
    o = k * nx
    for i in range(N * nx):
        c = defect_flat[o + i]
        l[nx + i] = c
        u[nx + i] = c
    for i in range(n_ko):
        l[r_ko + i] = ko_table[ko_offset + i]


@nb.njit(cache=True, fastmath={"contract", "reassoc"})
def _closed_loop_states(A_cl, Y, N) -> None:
    """``Y[k+1] = A_cl Y[k]`` for k < N (small matrices: loops the compiler vectorises beat a
    BLAS call per stage, 4.2 against 7.9 µs at N = 60; reassociation only, in the row sums)."""
    n = A_cl.shape[0]
    for k in range(N):
        for i in range(n):
            acc = 0.0
            for j in range(n):
                acc += A_cl[i, j] * Y[k, j]
            Y[k + 1, i] = acc


@nb.njit(cache=True)
def _stage_recursion(dy, ric_flat, stages, xy, du_lo, du_hi) -> None:
    """The prediction of a stationary window (every stage one linearisation, the terminal cost
    the DARE's fixed point: the unconstrained optimum is the LQR): ``δy_0 = δy``,
    ``δy_{k+1} = A_cl δy_k``, ``δu_k = M_u δy_k``, the dynamics rows' duals ``ν_k = M_ν δy_k`` and
    the initial rows' ``M_0 δy``, with the four matrices (``A_cl``, ``M_uᵀ``, ``M_νᵀ``, ``M_0``)
    flat in ``ric_flat`` and ``stages = (1, N, δy_0's position, initial duals', dynamics
    duals')`` in ``xy``: 2N small BLAS products instead of one over all the rows."""
    nx = dy.size
    N, y_lo, yi_lo, yd_lo = stages[1], stages[2], stages[3], stages[4]
    nu = (du_hi - du_lo) // N
    a, b, c = nx * nx, nx * nx + nx * nu, 2 * nx * nx + nx * nu
    A_cl = ric_flat[0:a].reshape((nx, nx))
    M_uT = ric_flat[a:b].reshape((nx, nu))
    M_nuT = ric_flat[b:c].reshape((nx, nx))
    M_0 = ric_flat[c:c + nx * nx].reshape((nx, nx))
    Y = xy[y_lo:y_lo + (N + 1) * nx].reshape((N + 1, nx))
    for i in range(nx):
        Y[0, i] = dy[i]
    _closed_loop_states(A_cl, Y, N)
    np.dot(Y[:N], M_uT, xy[du_lo:du_hi].reshape((N, nu)))
    np.dot(Y[:N], M_nuT, xy[yd_lo:yd_lo + N * nx].reshape((N, nx)))
    np.dot(M_0, dy, xy[yi_lo:yi_lo + nx])


@nb.njit(cache=True)
def predict(dy, l, u, r_in, r_ko, tau2, G_T, thrust_room, W_ko, w0_ko, stages, ric_flat, meta, W_flat,
            cols_flat, dst_flat, w0_flat, gathered, acc, xy, du_lo, du_hi) -> int:
    """The warm start with no thrust or keep-out row active, ``xy = xy0 + W δy`` (only the rows
    that depend on ``δy``, one small product per distinct decoupled block: block ``t`` of
    ``meta[t] = (rows, cols, groups, W offset, cols offset, dst offset)`` multiplies its
    ``rows × cols`` matrix into each group's entries of ``δy``, gathered as columns; ``acc`` holds
    the ``rows × groups`` products; or, when ``stages[0] == 1``, by :func:`_stage_recursion`
    and the blocks, if any, for the rest), when it satisfies every
    keep-out row (skipped when ``‖δy‖² <= tau2``, a bound below which none can be violated) and
    every thrust row ``lo <= G δu <= hi`` (skipped when ``max|δu| <= thrust_room``). Returns
    PREDICTED, or REFUSED_KEEP_OUT / REFUSED_THRUST (``xy`` then partly written)."""
    n = dy.size
    s = 0.0
    for i in range(n):
        s += dy[i] * dy[i]
    if not s <= tau2:  # keep-out rows A_ko (x0 + W δy) >= lower bound, exactly
        for r in range(W_ko.shape[0]):
            a = 0.0
            for c in range(n):
                a += W_ko[r, c] * dy[c]
            if a + w0_ko[r] < l[r_ko + r]:
                return REFUSED_KEEP_OUT
    if stages[0] == 1:
        _stage_recursion(dy, ric_flat, stages, xy, du_lo, du_hi)
    for t in range(meta.shape[0]):
        rows, ncol, groups, wo, co, do = meta[t, 0], meta[t, 1], meta[t, 2], meta[t, 3], meta[t, 4], meta[t, 5]
        D = gathered[:ncol * groups].reshape((ncol, groups))
        for c in range(ncol):
            for g in range(groups):
                D[c, g] = dy[cols_flat[co + c * groups + g]]
        out = acc[:rows * groups].reshape((rows, groups))
        np.dot(W_flat[wo:wo + rows * ncol].reshape((rows, ncol)), D, out)  # BLAS, into out
        for j in range(rows * groups):
            xy[dst_flat[do + j]] = acc[j] + w0_flat[do + j]
    big = 0.0
    for i in range(du_lo, du_hi):
        big = max(big, abs(xy[i]))
    if big > thrust_room:  # thrust rows on each robot's δu at each stage, exactly
        nf = G_T.shape[1]
        for i in range((du_hi - du_lo) // 3):
            d0, d1, d2 = xy[du_lo + 3 * i], xy[du_lo + 3 * i + 1], xy[du_lo + 3 * i + 2]
            for f in range(nf):
                v = d0 * G_T[0, f] + d1 * G_T[1, f] + d2 * G_T[2, f]
                j = r_in + i * nf + f
                if v > u[j] or v < l[j]:
                    return REFUSED_THRUST
    return PREDICTED


@nb.njit(cache=True)
def prepare_step(pos, vel, tpos, tvel, y_ref_k, dy, l, u, defect_flat, k, N, ko_table, ko_offset, r_ko,
                 n_ko, r_in, tau2, G_T, thrust_room, W_ko, w0_ko, stages, ric_flat, meta,
                 W_flat, cols_flat, dst_flat, w0_flat, gathered, acc, xy, du_lo, du_hi) -> int:
    """One predicted step's work before OSQP: :func:`deviation`, :func:`load_bounds` and
    :func:`predict`. Returns NOT_FINITE (nothing loaded), PREDICTED or a REFUSED code."""
    if not deviation(pos, vel, tpos, tvel, y_ref_k, dy):
        return NOT_FINITE
    load_bounds(dy, l, u, defect_flat, k, N, ko_table, ko_offset, r_ko, n_ko)
    return predict(dy, l, u, r_in, r_ko, tau2, G_T, thrust_room, W_ko, w0_ko, stages, ric_flat, meta, W_flat,
                   cols_flat, dst_flat, w0_flat, gathered, acc, xy, du_lo, du_hi)
