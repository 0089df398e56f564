"""One reusable direct multiple-shooting transcription.

Decision vector ``w = [X̃ (N+1)·nx, U N·nu, S N·ns, C N·nc, T]``: scaled states (the first fixed to
the start state through ``lbx = ubx``) at the shooting nodes (``x = X̃ ∘ xscale``, or
``x = Cm (X̃ ∘ xscale)`` in given linear coordinates, e.g. the formation's: offsets from the robots'
centroid), piecewise-constant controls, optional per-interval slacks (e.g. the fuel objective's
``s ≥ |F|``), the collocation stages of an implicit defect, and the final time ``T`` (a fixed time is
``lbx = ubx``; IPOPT then treats it as a parameter), so fixed and free final time share one
compiled NLP. Fixed variables (``lbx = ubx``) are removed by IPOPT (``make_parameter``).

Continuity (the "dynamics" group) is the defect of the model's discrete step over each interval
``dt = T/N``, mapped over the intervals with ``casadi.Function.map``:

- ``"rk4"``:  ``x_{k+1} − step(x_k, u_k, p, dt)``
- ``"radau"``: the model's Radau IIA collocation equations (``FormationModel.collocation``) with
  the stages before ``x_{k+1}`` as extra variables ``C`` (``(stages − 1)·nx`` per interval): an
  implicit, L-stable step of order ``2·stages − 1`` for the dynamic tether (its axial modes,
  10³-10⁴ rad/s, are damped by the step instead of resolved);
- ``"imex"``: ``x_{k+1} − step_imex(x_k, u_k, p, dt, x_{k+1})``: RK4 for orbit, thrust and target;
  the tether's acceleration is taken at the interval's end state. The reduced tether's axial
  modes (10³-10⁴ rad/s) are far faster than any shooting interval; explicit RK4 would need
  thousands of substeps per interval. Evaluating the stiff force at the end of the interval
  (backward-Euler in the tether, which the NLP solves as part of its constraints at no extra
  cost) is stable for any ``dt`` and damps those modes, while the slow dynamics keep RK4
  accuracy. It is first order in the tether force, which a planned approach keeps small.

Per-interval model parameters: the last ``stage_params`` entries of the model's ``p`` (e.g. the
quasi-static arms' tension, ``FormationModel`` ``p[1]``) take their value on interval ``k`` from a
block ``Z (stage_params × N)`` at the end of ``P`` (numbers at solve time, like all of ``P``).

Path constraints ``c(x_{k+1}, u_k, s_k, P)`` (groups named by the builder) are applied on each
interval (mapped); terminal ``c_N(x_N, P)``. All bounds (``lbg/ubg/lbx/ubx``), the parameter
vector ``P`` and the initial guess are numbers given at solve time: a built
:class:`MultipleShooting` is reused for every solve of the same structure.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import casadi as ca
import numpy as np

from ..errors import PlanFailed, ProblemError


@dataclass
class Group:
    """A named block of constraint rows (for reporting which constraints a failed solve violates)."""
    name: str
    start: int
    stop: int


@dataclass
class SolveResult:
    w: np.ndarray
    lam_g: np.ndarray
    lam_x: np.ndarray
    g: np.ndarray
    f: float
    status: str
    success: bool
    iterations: int
    solve_s: float
    warm: bool


PREDICT_ORDERING = "COLAMD"  # SuperLU column ordering of the predictor's KKT matrix (its factorisation at N = 200: COLAMD 0.08 s, MMD_AT_PLUS_A 50 s, NATURAL 25 s)


class MultipleShooting:
    """Direct multiple shooting over a :class:`~tetheropt.symbolic.FormationModel`.

    Parameters
    ----------
    model : FormationModel
    N : int, shooting intervals
    np_extra : int, length of the problem's own parameter vector ``P`` (besides ``p`` and ``x0``)
    stage_params : int, trailing model parameters given per interval: ``P`` ends with their
        ``(stage_params, N)`` block, column ``k`` replacing ``p[np − stage_params:]`` on interval ``k``
    ns : int, slacks per interval
    path : casadi.Function ``(x_next, u, s, P) -> g`` and its group names/sizes ``path_groups``
    terminal : casadi.Function ``(x_N, P) -> g`` and ``terminal_groups``
    stage_cost : casadi.Function ``(x, u, s, dt) -> l`` (summed over intervals), plus
    time_weight : float, objective ``+= time_weight · T``
    defect : "rk4" | "imex"
    ipopt : dict of IPOPT options; warm : dict of IPOPT options for warm starts (merged)
    expand : "structured" (the default: constraint Jacobian and Lagrangian Hessian assembled from
        one interval's SX derivatives, :meth:`structured_derivatives`), True (the whole NLP
        expanded to SX and differentiated), False (MX graph over mapped SX Functions, MX
        derivatives) or "auto" (MX for the first solve of the structure, SX from the second on)
    coordinates : optional ``(nx, nx)`` matrix ``C``: the decision variables are ``x̃`` with
        ``x = C (x̃ ∘ xscale)`` (e.g. ``FormationModel.formation_coordinates``)

    Attributes a builder reads to set its bounds: ``offsets`` (where ``X, U, S, C, T`` start in
    ``w``), ``path_block = (first row, rows per interval)`` of the path constraints in ``g``
    (interval ``k``'s rows start at ``first + k · rows``; the terminal rows follow the last
    interval's), ``defect_rows`` (continuity rows per interval), ``groups``, ``nw``, ``ng``, ``nc``;
    ``derivatives``: the structured ``jac_g``/``hess_lag`` Functions (``expand = "structured"``) or
    ``None``.
    """

    def __init__(self, model, N: int, *, np_extra: int, ns: int, path, path_groups, terminal, terminal_groups,
                 stage_cost, time_weight: float, defect: str = "rk4", ipopt: dict | None = None,
                 warm: dict | None = None, expand: bool | str = "structured", map_mode: str = "serial", stage_params: int = 0,
                 coordinates: np.ndarray | None = None, known_states=None):
        t0 = time.perf_counter()
        self.model, self.N, self.ns = model, int(N), int(ns)
        nx, nu = model.nx, model.nu
        self.nx, self.nu = nx, nu
        self.defect_kind = defect
        self.ipopt_options = dict(ipopt or {})
        self.warm_options = dict(warm or {})
        self.expand = expand

        # parameter vector: [p_model, xscale, defect scale, P_extra, Z]; the initial state is fixed
        # through lbx = ubx
        nz = int(stage_params)
        if not 0 <= nz <= model.np:
            raise ValueError(f"stage_params must be in [0, {model.np}] (got {stage_params})")
        self.stage_params = nz
        self.np_model = model.np
        self.n_par = model.np + 2 * nx + np_extra + nz * N
        P = ca.MX.sym("P", self.n_par)
        pm = P[0:model.np]
        xs = P[model.np:model.np + nx]
        ds = P[model.np + nx:model.np + 2 * nx]  # defect row scale (mass-weighted, see defect_scale)
        o_e = model.np + 2 * nx
        Pe = P[o_e:o_e + np_extra]
        PM = ca.repmat(pm, 1, N)
        if nz:
            Z = ca.reshape(P[o_e + np_extra:], nz, N)
            PM = ca.vertcat(ca.repmat(pm[0:model.np - nz], 1, N), Z)

        # states known in advance (e.g. the uncontrolled target at a fixed final time): the caller
        # fixes them through lbx = ubx at every node (IPOPT removes fixed variables) and their
        # continuity rows are left out; explicit defects only
        known = sorted(set(int(i) for i in (known_states if known_states is not None else [])))
        if known and defect == "radau":
            raise ValueError("known_states needs an explicit defect ('rk4' or 'imex')")
        self.known_states = known
        self._keep = [i for i in range(nx) if i not in set(known)]
        # implicit (Radau IIA) defects carry the collocation stages before x_{k+1} as variables
        self.nc = (model.radau_stages - 1) * nx if defect == "radau" else 0
        nc = self.nc
        nw = (N + 1) * nx + N * nu + N * ns + N * nc + 1
        self.nw = nw
        w = ca.MX.sym("w", nw)
        # decision variables in (scaled) coordinates x̃ with x = C x̃ (identity: the state itself)
        self.coordinates = None if coordinates is None else np.asarray(coordinates, float)
        self._Cinv = None if coordinates is None else np.linalg.inv(self.coordinates)
        Cm = None if coordinates is None else ca.sparsify(ca.DM(self.coordinates))
        Xs = ca.reshape(w[0:(N + 1) * nx], nx, N + 1)
        X = Xs * ca.repmat(xs, 1, N + 1)
        if Cm is not None:
            X = ca.mtimes(Cm, X)
        o = (N + 1) * nx
        U = ca.reshape(w[o:o + N * nu], nu, N)
        o += N * nu
        S = ca.reshape(w[o:o + N * ns], ns, N) if ns else ca.MX(0, N)
        o += N * ns
        C = ca.reshape(w[o:o + N * nc], nc, N) * ca.repmat(xs, nc // nx, N) if nc else None
        if nc and Cm is not None:
            C = ca.mtimes(ca.diagcat(*([Cm] * (nc // nx))), C)
        T = w[nw - 1]
        dt = T / N
        self.offsets = {"X": 0, "U": (N + 1) * nx, "S": (N + 1) * nx + N * nu, "C": o, "T": nw - 1}

        # continuity, mapped over the intervals
        xk, uk, xk1 = ca.MX.sym("xk", nx), ca.MX.sym("uk", nu), ca.MX.sym("xk1", nx)
        pp, hh, sc = ca.MX.sym("p", model.np), ca.MX.sym("dt"), ca.MX.sym("xs", nx)
        if defect == "radau":
            ck = ca.MX.sym("ck", nc)
            stages = model.radau_stages
            res = model.collocation(xk, ck, xk1, uk, pp, hh) / ca.repmat(sc, stages, 1)
            dfun = ca.Function("defect", [xk, uk, xk1, pp, hh, sc, ck], [res]).expand()
            dmap = dfun.map(N, map_mode)
            g_dyn = dmap(X[:, :N], U, X[:, 1:], PM, ca.repmat(dt, 1, N), ca.repmat(ds, 1, N),
                         C if nc else ca.MX(0, N))
            nrow = stages * nx
        else:
            if defect == "rk4":
                pred = model.step(xk, uk, pp, hh)
            elif defect == "imex":
                pred = model.step_imex(xk, uk, pp, hh, xk1)
            else:
                raise ValueError(f"defect must be 'rk4', 'imex' or 'radau' (got {defect!r})")
            dfun = ca.Function("defect", [xk, uk, xk1, pp, hh, sc], [((xk1 - pred) / sc)[self._keep]]).expand()
            dmap = dfun.map(N, map_mode)
            g_dyn = dmap(X[:, :N], U, X[:, 1:], PM, ca.repmat(dt, 1, N), ca.repmat(ds, 1, N))
            nrow = len(self._keep)
        g_parts = [ca.vec(g_dyn)]
        groups = [Group("dynamics (continuity)", 0, N * nrow)]
        row = N * nrow
        self.defect_rows = nrow

        # path constraints on each interval (mapped), groups interleaved per interval
        self.path_rows = 0
        if path is not None and path.size1_out(0) > 0:
            pmap = path.map(N, map_mode)
            gp = pmap(X[:, 1:], U, S if ns else ca.MX.zeros(0, N), ca.repmat(Pe, 1, N))
            npath = path.size1_out(0)
            self.path_rows = npath
            g_parts.append(ca.vec(gp))
            # group rows: within each interval's block, the groups occupy fixed offsets
            off = 0
            for name, size in path_groups:
                groups.append(Group(name, -(row + off), size))  # marker: strided group, decoded below
                off += size
            self.path_block = (row, npath)
            row += N * npath
        else:
            self.path_block = (row, 0)
        if terminal is not None and terminal.size1_out(0) > 0:
            gt = terminal(X[:, N], Pe)
            g_parts.append(gt)
            off = 0
            for name, size in terminal_groups:
                groups.append(Group(name, row + off, row + off + size))
                off += size
            row += terminal.size1_out(0)
        self.groups = groups
        self.ng = row
        g = ca.vertcat(*g_parts)

        cmap = stage_cost.map(N, map_mode)
        J = ca.sum2(cmap(X[:, :N], U, S if ns else ca.MX.zeros(0, N), ca.repmat(dt, 1, N))) + time_weight * T
        self._nlp = {"x": w, "p": P, "f": J, "g": g}
        self._parts = dict(path=path if (path is not None and path.size1_out(0) > 0) else None,
                           terminal=terminal if (terminal is not None and terminal.size1_out(0) > 0) else None,
                           stage_cost=stage_cost, time_weight=float(time_weight), np_extra=int(np_extra), Cm=Cm)
        self._solvers: dict[tuple, ca.Function] = {}
        self.solver_build_s: dict[tuple, float] = {}  # wall s of each nlpsol's construction
        self.n_solves = 0
        self.derivatives = None
        self.nlpsol(False)
        self.build_s = time.perf_counter() - t0

    def encode(self, x, xs) -> np.ndarray:
        """States ``(..., nx)`` -> their decision-variable values (coordinates, scaled)."""
        x = np.asarray(x, float)
        if self._Cinv is not None:
            x = x @ self._Cinv.T
        return x / xs

    def decode(self, w_x, xs) -> np.ndarray:
        """Decision-variable values ``(..., nx)`` -> states."""
        x = np.asarray(w_x, float) * xs
        return x @ self.coordinates.T if self.coordinates is not None else x

    @staticmethod
    def defect_scale(model, xs):
        """Row scale of the continuity defects: the state scale divided by the node's mass
        relative to a robot's, so that a light tether node's rows read as a force balance
        (``m Δv − dt ΣF``) rather than as accelerations of ``1/m`` size (the stiff, light nodes
        would otherwise dominate IPOPT's Jacobian by 10³)."""
        ds = np.array(xs, float)
        m = model.node_mass_kg
        w = m / m.max()
        for kind in ("node_pos", "node_vel"):
            sl = model.slices[kind]
            ds[sl] = ds[sl] / np.repeat(w, 3)
        return ds

    def structured_derivatives(self) -> dict:
        """The constraint Jacobian and the Hessian of the Lagrangian assembled from one interval's
        derivatives (``jac_g``, ``hess_lag`` for nlpsol). Interval ``k`` sees only
        ``z_k = [x̃_k, u_k, s_k, c_k, x̃_{k+1}, T]``: its defect and path rows and its stage cost are
        differentiated once, symbolically (SX, a few thousand instructions), mapped over the
        intervals, and placed with a constant selection matrix ``E`` (``z = E w``):
        ``J = blkdiag(J_k) E``, ``H = Eᵀ blkdiag(H_k) E`` (+ the terminal block). The build no longer
        differentiates the whole NLP (superlinear in N), and the evaluation runs SX code."""
        N, nx, nu, ns, nc = self.N, self.nx, self.nu, self.ns, self.nc
        model, parts = self.model, self._parts
        npm, nz, ne = self.np_model, self.stage_params, parts["np_extra"]
        Cm = parts["Cm"]
        o = self.offsets
        nzl = 2 * nx + nu + ns + nc + 1
        zk = ca.SX.sym("z", nzl)
        xs_, ds_ = ca.SX.sym("xs", nx), ca.SX.sym("ds", nx)
        pk, pe = ca.SX.sym("p", npm), ca.SX.sym("pe", ne)
        sig = ca.SX.sym("sigma")

        def unscale(v):
            v = v * xs_
            return ca.mtimes(ca.SX(Cm), v) if Cm is not None else v

        xk = unscale(zk[0:nx])
        uk = zk[nx:nx + nu]
        sk = zk[nx + nu:nx + nu + ns]
        ck_s = zk[nx + nu + ns:nx + nu + ns + nc]
        xk1 = unscale(zk[nx + nu + ns + nc:2 * nx + nu + ns + nc])
        T = zk[nzl - 1]
        dt = T / N
        if self.defect_kind == "radau":
            ck = ca.vertcat(*[unscale(ck_s[j * nx:(j + 1) * nx]) for j in range(nc // nx)]) if nc else ca.SX(0, 1)
            dres = model.collocation(xk, ck, xk1, uk, pk, dt) / ca.repmat(ds_, model.radau_stages, 1)
        elif self.defect_kind == "imex":
            dres = ((xk1 - model.step_imex(xk, uk, pk, dt, xk1)) / ds_)[self._keep]
        else:
            dres = ((xk1 - model.step(xk, uk, pk, dt)) / ds_)[self._keep]
        rows = [dres]
        npath = self.path_block[1]
        if parts["path"] is not None:
            rows.append(parts["path"](xk1, uk, sk, pe))
        lam = ca.SX.sym("lam", self.defect_rows + npath)
        gk = ca.vertcat(*rows)
        lk = sig * parts["stage_cost"](xk, uk, sk, dt) + ca.dot(lam, gk)
        Hk, _ = ca.hessian(lk, zk)
        fj = ca.Function("interval_jacobian", [zk, pk, xs_, ds_, pe], [ca.jacobian(gk, zk)])
        fh = ca.Function("interval_hessian", [zk, pk, xs_, ds_, pe, sig, lam], [Hk])
        # where z_k sits in w
        idx = [np.r_[k * nx:(k + 1) * nx, o["U"] + k * nu:o["U"] + (k + 1) * nu,
                     o["S"] + k * ns:o["S"] + (k + 1) * ns, o["C"] + k * nc:o["C"] + (k + 1) * nc,
                     (k + 1) * nx:(k + 2) * nx, [self.nw - 1]].astype(int) for k in range(N)]
        Zsel = np.concatenate(idx)

        w = ca.MX.sym("w", self.nw)
        P = ca.MX.sym("P", self.n_par)
        lam_f, lam_g = ca.MX.sym("lam_f"), ca.MX.sym("lam_g", self.ng)
        Zl = ca.reshape(w[Zsel.tolist()], nzl, N)
        pm = P[0:npm]
        PM = ca.repmat(pm, 1, N)
        if nz:
            PM = ca.vertcat(ca.repmat(pm[0:npm - nz], 1, N), ca.reshape(P[npm + 2 * nx + ne:], nz, N))
        xsP, dsP = P[npm:npm + nx], P[npm + nx:npm + 2 * nx]
        PeP = P[npm + 2 * nx:npm + 2 * nx + ne]
        nd = self.defect_rows
        base = N * nd
        L = ca.vertcat(ca.reshape(lam_g[0:base], nd, N), ca.reshape(lam_g[base:base + N * npath], npath, N))
        rep = (Zl, PM, ca.repmat(xsP, 1, N), ca.repmat(dsP, 1, N), ca.repmat(PeP, 1, N))
        Jm = fj.map(N, "serial")(*rep)
        Hm = fh.map(N, "serial")(*rep, lam_f, L)
        # place the interval blocks' nonzeros: the Jacobian's are a permutation of them, the
        # Hessian's (upper triangle) sums where consecutive intervals share x̃_{k+1} and T
        jr, jc = (np.asarray(v, int) for v in fj.sparsity_out(0).get_triplet())
        hr, hc = (np.asarray(v, int) for v in fh.sparsity_out(0).get_triplet())
        Jrows, Jcols, Hrows, Hcols, Hsrc = [], [], [], [], []
        for k in range(N):
            Jrows.append(np.where(jr < nd, k * nd + jr, base + k * npath + (jr - nd)))
            Jcols.append(idx[k][jc])
            gr, gc = idx[k][hr], idx[k][hc]
            up = gr <= gc
            Hrows.append(gr[up]); Hcols.append(gc[up]); Hsrc.append(k * len(hr) + np.nonzero(up)[0])  # noqa: E702
        J_nz = [Jm.nz[list(range(N * len(jr)))]]
        H_nz = [Hm.nz[list(range(N * len(hr)))]]
        nHloc = N * len(hr)
        if parts["terminal"] is not None:
            xN_s = ca.SX.sym("xN", nx)
            tg = parts["terminal"](unscale(xN_s), pe)
            lt = ca.SX.sym("lt", tg.shape[0])
            ftj = ca.Function("terminal_jacobian", [xN_s, xs_, pe], [ca.jacobian(tg, xN_s)])
            fth = ca.Function("terminal_hessian", [xN_s, xs_, pe, lt], [ca.hessian(ca.dot(lt, tg), xN_s)[0]])
            nt = tg.shape[0]
            Jt = ftj(w[N * nx:(N + 1) * nx], xsP, PeP)
            Ht = fth(w[N * nx:(N + 1) * nx], xsP, PeP, lam_g[self.ng - nt:])
            tr, tc = (np.asarray(v, int) for v in ftj.sparsity_out(0).get_triplet())
            Jrows.append(self.ng - nt + tr)
            Jcols.append(N * nx + tc)
            J_nz.append(Jt.nz[list(range(len(tr)))])
            thr, thc = (np.asarray(v, int) for v in fth.sparsity_out(0).get_triplet())
            up = thr <= thc
            Hrows.append(N * nx + thr[up]); Hcols.append(N * nx + thc[up]); Hsrc.append(nHloc + np.nonzero(up)[0])  # noqa: E702
            H_nz.append(Ht.nz[list(range(len(thr)))])
            nHloc += len(thr)
        Jrows, Jcols = np.concatenate(Jrows), np.concatenate(Jcols)
        spJ, mJ = ca.Sparsity.triplet(self.ng, self.nw, Jrows.tolist(), Jcols.tolist(), True)
        inv = np.empty(spJ.nnz(), int)
        inv[np.asarray(mJ, int)] = np.arange(len(Jrows))  # (no duplicates in the Jacobian)
        J = ca.MX(spJ, ca.vertcat(*J_nz)[inv.tolist()])
        Hrows, Hcols, Hsrc = np.concatenate(Hrows), np.concatenate(Hcols), np.concatenate(Hsrc)
        spH, mH = ca.Sparsity.triplet(self.nw, self.nw, Hrows.tolist(), Hcols.tolist(), True)
        S = ca.DM.triplet(list(map(int, mH)), Hsrc.tolist(), ca.DM.ones(len(Hsrc)), spH.nnz(), nHloc)
        H = ca.MX(spH, ca.mtimes(S, ca.vertcat(*H_nz)))
        g_fun = ca.Function("g", [self._nlp["x"], self._nlp["p"]], [self._nlp["g"]])
        jac = ca.Function("nlp_jac_g", [w, P], [g_fun(w, P), J], ["x", "p"], ["g", "jac_g_x"])
        hess = ca.Function("nlp_hess_l", [w, P, lam_f, lam_g], [H], ["x", "p", "lam_f", "lam_g"],
                           ["triu_hess_gamma_x_x"])
        return {"jac_g": jac, "hess_lag": hess}

    def _expanded(self) -> bool:
        """Whether the next solve uses the NLP expanded to SX. ``expand = "auto"``: the first solve
        of a structure runs on the MX graph (its derivatives are mapped SX Functions of one
        interval: a build of ~0.3 s at N = 50 instead of ~1.2 s for the expanded NLP, at a few
        times the evaluation cost per iteration); from the second solve on (a warm start, a study
        case, a re-plan) the expanded NLP is built once and used (evaluations ~7x faster)."""
        if self.expand == "auto":
            return self.n_solves >= 1
        if self.expand == "structured":
            return False
        return bool(self.expand)

    def nlpsol(self, warm: bool, expanded: bool | None = None) -> ca.Function:
        """The cold (``warm=False``) or warm-start nlpsol, on the expanded (SX) or MX NLP. Cold and
        warm are the same NLP with other IPOPT options: the warm one reuses the cold one's
        derivative Functions (gradient, constraint Jacobian, Hessian of the Lagrangian) instead of
        differentiating the NLP again, so that it costs no second build."""
        expanded = self._expanded() if expanded is None else expanded
        key = (warm, expanded)
        if key not in self._solvers:
            t0 = time.perf_counter()
            opts = dict(self.ipopt_options)
            extra = {}
            if self.expand == "structured":
                if self.derivatives is None:
                    self.derivatives = self.structured_derivatives()
                extra = dict(self.derivatives)
            if warm:
                opts.update(self.warm_options)
                opts["warm_start_init_point"] = "yes"
                cold = self.nlpsol(False, expanded)
                extra = {"grad_f": cold.get_function("nlp_grad_f"), "jac_g": cold.get_function("nlp_jac_g")}
                if opts.get("hessian_approximation", "exact") == "exact":
                    extra["hess_lag"] = cold.get_function("nlp_hess_l")
            name = ("approach_warm" if warm else "approach") + ("" if expanded else "_mx")
            self._solvers[key] = ca.nlpsol(name, "ipopt", self._nlp,
                                           {"ipopt": opts, "print_time": False, "expand": expanded,
                                            "error_on_fail": False, "calc_lam_p": False, **extra})
            self.solver_build_s[key] = time.perf_counter() - t0
        return self._solvers[key]

    def predict(self, *, w0, lam_g0, lam_x0, P, lbx, ubx, lbg, ubg, active_tol: float = 1e-6):
        """First-order predictor of the solution of a perturbed problem from a solution of a nearby
        one: one Newton step on the KKT conditions of the *new* problem (parameters ``P``, bounds)
        at the old primal-dual point, with the old active set (equality rows, rows and bounds
        whose multipliers are non-zero (relative 1e-6: IPOPT's inactive ones are ~mu/slack), put on
        their bounds; fixed variables at their new values; inactive rows are left out and keep
        their multipliers). To first order in the parameter change this is the
        parametric sensitivity ``dz = −K⁻¹ ∂F/∂p Δp`` of the solution (Fiacco); on an NLP that is
        a QP in its active part (the quasi-static approach: LTI steps, quadratic energy, the
        capture speed entering linearly) it is the new solution. Returns ``(w, lam_g, lam_x)``.
        The sparse KKT system is solved with SuperLU (scipy). It reads ``self.nlpsol(False)`` and
        ``self.derivatives`` only, so that another transcription with those (the reel-in's
        :class:`~tetheropt.plan.reel_in.ReelInNLP`) calls it as ``MultipleShooting.predict(nlp, …)``."""
        import scipy.sparse as sp
        from scipy.sparse.linalg import splu

        cold = self.nlpsol(False)
        w0 = np.asarray(w0, float)
        lam_g0 = np.asarray(lam_g0, float)
        lam_x0 = np.asarray(lam_x0, float)
        lbx, ubx, lbg, ubg = (np.asarray(v, float) for v in (lbx, ubx, lbg, ubg))
        fixed = lbx == ubx
        scale = max(1.0, float(np.abs(lam_g0).max(initial=0.0)), float(np.abs(lam_x0).max(initial=0.0)))
        bound_act = ~fixed & (np.abs(lam_x0) > active_tol * scale)
        w = w0.copy()
        w[fixed] = lbx[fixed]
        w[bound_act] = np.where(lam_x0[bound_act] < 0, lbx[bound_act], ubx[bound_act])
        jac = self.derivatives["jac_g"] if self.derivatives else cold.get_function("nlp_jac_g")
        hes = self.derivatives["hess_lag"] if self.derivatives else cold.get_function("nlp_hess_l")
        def csc(M):  # casadi DM -> scipy CSC from its own column storage (DM.sparse() is slow)
            spy = M.sparsity()
            return sp.csc_matrix((np.asarray(M.nonzeros()), np.asarray(spy.row()), np.asarray(spy.colind())),
                                 shape=M.shape)

        g, J = jac(w0, P)
        g = np.asarray(g).ravel()
        J = csc(J)
        Hu = csc(hes(w0, P, 1.0, lam_g0))
        H = Hu + sp.triu(Hu, 1).T
        gf = np.asarray(cold.get_function("nlp_grad_f")(w0, P)[1]).ravel()
        eq = lbg == ubg
        act = eq | (np.abs(lam_g0) > active_tol * scale)
        upper = lam_g0 > 0  # (casadi: lam_g > 0 at an active upper bound, < 0 at a lower one)
        free = np.nonzero(~fixed & ~bound_act)[0]
        dfix = (w - w0)  # the moved fixed/active variables
        Hff = H[free][:, free]
        grad = gf[free] + (H @ dfix)[free]
        g_lin0 = g + J @ dfix
        for it in range(6):  # primal-dual active-set corrections (a row leaving or joining the active set)
            target = np.where(eq, lbg, np.where(upper, ubg, lbg))
            rows = np.nonzero(act)[0]
            Ja = J[rows, :]
            Jf = Ja[:, free]
            K = sp.bmat([[Hff, Jf.T], [Jf, None]], format="csc")
            rhs = -np.concatenate([grad, g_lin0[rows] - target[rows]])
            try:
                sol = splu(K, permc_spec=PREDICT_ORDERING).solve(rhs)
            except RuntimeError:  # singular (degenerate active set): no prediction
                return w0, lam_g0, lam_x0
            dw = np.zeros_like(w0)
            dw[free] = sol[:len(free)]
            lam = np.zeros(len(w0) * 0 + len(lbg))
            lam[rows] = sol[len(free):]
            gl = g_lin0 + J @ dw
            wrong = act & ~eq & ((upper & (lam < 0)) | (~upper & (lam > 0)))  # a multiplier of the wrong sign
            tol_g = 1e-9 * np.maximum(1.0, np.abs(gl))
            viol_lo = ~act & (gl < lbg - tol_g)
            viol_up = ~act & (gl > ubg + tol_g)
            if not (wrong.any() or viol_lo.any() or viol_up.any()):
                self.predict_passes = it + 1
                break
            act = (act & ~wrong) | viol_lo | viol_up
            upper = np.where(viol_up, True, np.where(viol_lo, False, upper))
        else:
            return w0, lam_g0, lam_x0
        w[free] += sol[:len(free)]
        lam_g = np.where(act, lam, np.where(np.abs(lam_g0) > active_tol * scale, 0.0, lam_g0))
        # (inactive rows keep their tiny, barrier-consistent multipliers; rows that left the set: 0)
        lam_x = lam_x0.copy()
        # the bound multipliers of the fixed/active variables: stationarity there
        res = gf + H @ (w - w0) + J.T @ lam_g
        lam_x[fixed | bound_act] = -res[fixed | bound_act]
        return w, lam_g, lam_x

    def group_rows(self, grp: Group) -> np.ndarray:
        if grp.start >= 0:
            return np.arange(grp.start, grp.stop)
        base, npath = self.path_block
        off = -grp.start - base
        return (base + np.arange(self.N)[:, None] * npath + off + np.arange(grp.stop)[None, :]).ravel()

    def violations(self, g, lbg, ubg) -> list[tuple[str, float]]:
        """Largest bound violation of each constraint group, largest first."""
        g, lbg, ubg = map(np.asarray, (g, lbg, ubg))
        viol = np.maximum(0, np.maximum(lbg - g, g - ubg))
        out = [(grp.name, float(viol[self.group_rows(grp)].max(initial=0.0))) for grp in self.groups]
        return sorted(out, key=lambda kv: -kv[1])

    def solve(self, *, P, w0, lbx, ubx, lbg, ubg, lam_g0=None, lam_x0=None) -> SolveResult:
        warm = lam_g0 is not None and lam_x0 is not None
        solver = self.nlpsol(warm)
        args = dict(x0=w0, p=P, lbx=lbx, ubx=ubx, lbg=lbg, ubg=ubg)
        if warm:
            args.update(lam_g0=lam_g0, lam_x0=lam_x0)
        t0 = time.perf_counter()
        sol = solver(**args)
        solve_s = time.perf_counter() - t0
        self.n_solves += 1
        st = solver.stats()
        return SolveResult(np.array(sol["x"]).ravel(), np.array(sol["lam_g"]).ravel(),
                           np.array(sol["lam_x"]).ravel(), np.array(sol["g"]).ravel(), float(sol["f"]),
                           str(st.get("return_status", "")), bool(st.get("success", False)),
                           int(st.get("iter_count", -1)), solve_s, warm)


class TranscriptionCache:
    """Built transcriptions keyed by structure; a solve with a known key only changes numbers."""

    def __init__(self):
        self._items: dict = {}

    def __len__(self) -> int:
        return len(self._items)

    def values(self) -> list:
        """The built transcriptions (each with ``cached_hits``: the gets that found it built)."""
        return list(self._items.values())

    def get(self, key, build):
        if key not in self._items:
            self._items[key] = build()
            self._items[key].cached_hits = 0
        else:
            self._items[key].cached_hits += 1
        return self._items[key]

    def clear(self):
        self._items.clear()


CACHE = TranscriptionCache()


def raise_failed(ms: MultipleShooting, res: SolveResult, lbg, ubg, plan, hint: str = "") -> None:
    viol = ms.violations(res.g, lbg, ubg)
    worst = [f"{name} (max violation {v:.3g})" for name, v in viol if v > 1e-6][:3]
    msg = f"IPOPT: {res.status} after {res.iterations} iterations"
    msg += "; violated: " + ", ".join(worst) if worst else "; no constraint group violated"
    if hint:
        msg += f"; {hint}"
    raise PlanFailed(msg, res.status, plan)


__all__ = ["CACHE", "Group", "MultipleShooting", "SolveResult", "TranscriptionCache", "raise_failed"]


def warm_start_point(warm_start, nw: int, ng: int):
    """The warm start's ``(w (copy), lam_g, lam_x)`` for an NLP of ``nw`` variables and ``ng``
    constraint rows; a plan of another structure is refused (key ``warm_start``)."""
    if warm_start.w.shape != (nw,) or warm_start.lam_g.shape != (ng,):
        raise ProblemError("warm_start", f"plan has another structure ({warm_start.w.shape[0]} variables,"
                                         f" this problem {nw})")
    return warm_start.w.copy(), warm_start.lam_g, warm_start.lam_x
