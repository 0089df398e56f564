"""The tracker's OSQP solver: one small interface over OSQP's C API (``osqp_api_functions.h``
of the library inside the ``osqp`` wheel, called through ctypes) or, where that binding cannot be
verified, over OSQP's Python interface.

Why the C API: the tracker's step is one OSQP iteration (its warm start is the optimum when no
row binds), ~0.05-0.25 ms, and the Python interface adds per step tens of microseconds that are
not OSQP's work: ``update`` clips ``l, u`` into new arrays, ``solve`` copies the solution, both
certificates and every info field into new objects. Here the bounds are passed as pointers, the
solution and the info are views on OSQP's own memory, and nothing is allocated per step.

The binding is checked before use: the library must be OSQP 1.x (the API these structs are
copied from) and the ctypes layout of ``OSQPSettings`` must reproduce, field by field, the
defaults that OSQP's own Python interface reports (:func:`c_api`). Otherwise (or with ``binding="python"``) the same
interface runs on ``osqp.OSQP``.
"""

from __future__ import annotations

import ctypes as C
import functools
import weakref

import numpy as np

SOLVED, SOLVED_INACCURATE = 1, 2


@functools.lru_cache(maxsize=1)
def c_api():
    """``(library, Int, Settings, Solver, Info, Csc)`` of the verified ctypes binding, or a string
    saying why there is none."""
    try:
        import osqp
        from osqp import ext_builtin as ext
    except ImportError as exc:  # pragma: no cover - osqp is a dependency
        return f"osqp not importable: {exc}"
    if ext.OSQP_USE_FLOAT:
        return "OSQP built with single-precision floats"
    Int = C.c_longlong if ext.OSQP_USE_LONG else C.c_int
    Float, Enum, FP = C.c_double, C.c_int, C.POINTER(C.c_double)

    class Settings(C.Structure):  # osqp_api_types.h, OSQPSettings (not packed)
        _fields_ = [("device", Int), ("linsys_solver", Enum), ("allocate_solution", Int), ("verbose", Int),
                    ("profiler_level", Int), ("warm_starting", Int), ("scaling", Int), ("polishing", Int),
                    ("rho", Float), ("rho_is_vec", Int), ("sigma", Float), ("alpha", Float),
                    ("cg_max_iter", Int), ("cg_tol_reduction", Int), ("cg_tol_fraction", Float),
                    ("cg_precond", Enum), ("adaptive_rho", Int), ("adaptive_rho_interval", Int),
                    ("adaptive_rho_fraction", Float), ("adaptive_rho_tolerance", Float), ("max_iter", Int),
                    ("eps_abs", Float), ("eps_rel", Float), ("eps_prim_inf", Float), ("eps_dual_inf", Float),
                    ("scaled_termination", Int), ("check_termination", Int), ("check_dualgap", Int),
                    ("time_limit", Float), ("delta", Float), ("polish_refine_iter", Int)]

    class Info(C.Structure):  # OSQPInfo
        _fields_ = [("status", C.c_char * 32), ("status_val", Int), ("status_polish", Int), ("obj_val", Float),
                    ("dual_obj_val", Float), ("prim_res", Float), ("dual_res", Float), ("duality_gap", Float),
                    ("iter", Int), ("rho_updates", Int), ("rho_estimate", Float), ("setup_time", Float),
                    ("solve_time", Float), ("update_time", Float), ("polish_time", Float), ("run_time", Float),
                    ("primdual_int", Float), ("rel_kkt_error", Float)]

    class Solution(C.Structure):  # OSQPSolution
        _fields_ = [("x", FP), ("y", FP), ("prim_inf_cert", FP), ("dual_inf_cert", FP)]

    class Solver(C.Structure):  # OSQPSolver
        _fields_ = [("settings", C.POINTER(Settings)), ("solution", C.POINTER(Solution)),
                    ("info", C.POINTER(Info)), ("work", C.c_void_p)]

    class Csc(C.Structure):  # OSQPCscMatrix
        _fields_ = [("m", Int), ("n", Int), ("p", C.c_void_p), ("i", C.c_void_p), ("x", C.c_void_p),
                    ("nzmax", Int), ("nz", Int), ("owned", Int)]

    try:
        lib = C.CDLL(ext.__file__)
        P, V = C.c_void_p, C.c_void_p  # pointers are passed as integer addresses
        sig = {"osqp_set_default_settings": (None, [P]), "osqp_version": (C.c_char_p, []),
               "osqp_setup": (Int, [P, P, P, P, P, P, Int, Int, P]), "osqp_solve": (Int, [V]),
               "osqp_cleanup": (Int, [V]), "osqp_warm_start": (Int, [V, P, P]),
               "osqp_update_data_vec": (Int, [V, P, P, P]),
               "osqp_update_data_mat": (Int, [V, P, P, Int, P, P, Int]), "osqp_update_settings": (Int, [V, P])}
        for name, (res, args) in sig.items():
            f = getattr(lib, name)
            f.restype, f.argtypes = res, args
    except (OSError, AttributeError) as exc:
        return f"OSQP's C API not found in {ext.__file__}: {exc}"
    version = lib.osqp_version().decode()
    if version.split(".")[0] != "1":
        return f"OSQP library version {version} (osqp {osqp.__version__}): the binding is written for the 1.x API"
    mine, theirs = Settings(), ext.OSQPSettings()
    lib.osqp_set_default_settings(C.addressof(mine))
    ext.osqp_set_default_settings(theirs)
    for name, _ in Settings._fields_:
        if hasattr(theirs, name):
            value = getattr(theirs, name)
            value = int(value) if hasattr(value, "__int__") and not isinstance(value, float) else value
            if getattr(mine, name) != value:
                return f"ctypes layout of OSQPSettings does not match the library's (field {name})"
    return lib, Int, Settings, Solver, Info, Csc


def osqp_settings(options: dict):
    """OSQP's settings object with ``options`` applied by OSQP's own Python interface (names and
    values judged by it)."""
    import osqp

    pub = osqp.OSQP()
    pub.settings = pub.ext.OSQPSettings()
    pub.ext.osqp_set_default_settings(pub.settings)
    pub.update_settings(**options)
    return pub.settings


class CSolver:
    """OSQP through its C API. ``x, y``: views on OSQP's solution (valid until the next solve)."""

    def __init__(self, P, q, A, l, u, options: dict):
        api = c_api()
        if isinstance(api, str):
            raise RuntimeError(api)
        lib, Int, Settings, Solver, _, Csc = api
        self._lib = lib
        itype = np.int64 if C.sizeof(Int) == 8 else np.int32
        self._itype = itype
        self._keep = []  # arrays whose addresses OSQP reads during setup

        def csc(M):
            Mc = M.tocsc()
            p, i, x = (np.ascontiguousarray(Mc.indptr, itype), np.ascontiguousarray(Mc.indices, itype),
                       np.ascontiguousarray(Mc.data, np.float64))
            self._keep += [p, i, x]
            return Csc(Mc.shape[0], Mc.shape[1], p.ctypes.data, i.ctypes.data, x.ctypes.data, x.size, -1, 0)

        self.m, self.n = A.shape
        self._settings = Settings()
        lib.osqp_set_default_settings(C.addressof(self._settings))
        theirs = osqp_settings(options)
        for name, _ in Settings._fields_:
            if hasattr(theirs, name):
                v = getattr(theirs, name)
                setattr(self._settings, name, v if isinstance(v, float) else int(v))
        Pc, Ac = csc(P), csc(A)
        q, l, u = (np.ascontiguousarray(v, np.float64) for v in (q, l, u))
        handle = C.c_void_p()
        flag = lib.osqp_setup(C.addressof(handle), C.addressof(Pc), q.ctypes.data, C.addressof(Ac), l.ctypes.data,
                              u.ctypes.data, self.m, self.n, C.addressof(self._settings))
        self._keep = []
        if flag or not handle.value:
            raise RuntimeError(f"osqp_setup failed (exit flag {flag})")
        self._handle = handle.value
        self._finalizer = weakref.finalize(self, lib.osqp_cleanup, self._handle)
        solver = Solver.from_address(self._handle)
        sol = solver.solution.contents
        self.x = np.ctypeslib.as_array(sol.x, shape=(self.n,))
        self.y = np.ctypeslib.as_array(sol.y, shape=(self.m,))
        self._info = solver.info.contents
        self._solve = functools.partial(lib.osqp_solve, self._handle)
        self._vec = lib.osqp_update_data_vec
        self._ws = lib.osqp_warm_start

    @property
    def check_termination(self) -> int:
        return int(self._settings.check_termination)

    def set_check_termination(self, every: int) -> None:
        self._settings.check_termination = int(every)
        if self._lib.osqp_update_settings(self._handle, C.addressof(self._settings)):
            raise RuntimeError("osqp_update_settings failed")

    def bounds_updater(self, l: np.ndarray, u: np.ndarray):
        """A call that loads the current contents of the persistent arrays ``l, u`` (OSQP refuses
        ``l > u`` and keeps the old bounds: raised here)."""
        load = functools.partial(self._vec, self._handle, None, l.ctypes.data, u.ctypes.data)

        def update():
            if load():
                raise RuntimeError("osqp_update_data_vec refused the bounds (l > u somewhere)")

        return update

    def warm_start(self, x: np.ndarray, y: np.ndarray) -> None:
        self._ws(self._handle, x.ctypes.data, y.ctypes.data)

    def warm_starter(self, x: np.ndarray, y: np.ndarray):
        """A call that warm-starts from the current contents of the persistent arrays ``x, y``."""
        return functools.partial(self._ws, self._handle, x.ctypes.data, y.ctypes.data)

    def update_matrices(self, Px=None, Px_idx=None, Ax=None, Ax_idx=None) -> None:
        """New values of entries of P (upper triangle) and A, by index into their data."""
        keep = []

        def arr(v, t):
            if v is None:
                return None, 0
            a = np.ascontiguousarray(v, t)
            keep.append(a)
            return a.ctypes.data, a.size

        px, npx = arr(Px, np.float64)
        pi, _ = arr(Px_idx, self._itype)
        ax, nax = arr(Ax, np.float64)
        ai, _ = arr(Ax_idx, self._itype)
        if self._lib.osqp_update_data_mat(self._handle, px, pi, npx, ax, ai, nax):
            raise RuntimeError("osqp_update_data_mat failed")

    def solve(self) -> tuple[int, int]:
        """Solve; ``(status_val, iterations)``."""
        self._solve()
        info = self._info
        return info.status_val, info.iter

    @property
    def status(self) -> str:
        return self._info.status.decode()


class PySolver:
    """The same interface on OSQP's Python interface (``osqp.OSQP``)."""

    def __init__(self, P, q, A, l, u, options: dict):
        import osqp

        self._prob = osqp.OSQP()
        self._prob.setup(P, q, A, l, u, **options)
        self.m, self.n = A.shape
        self.x = self.y = None
        self._res = None

    @property
    def check_termination(self) -> int:
        return int(self._prob.settings.check_termination)

    def set_check_termination(self, every: int) -> None:
        self._prob.update_settings(check_termination=int(every))

    def bounds_updater(self, l: np.ndarray, u: np.ndarray):
        return lambda: self._prob.update(l=l, u=u)

    def warm_start(self, x: np.ndarray, y: np.ndarray) -> None:
        self._prob.warm_start(x=x, y=y)

    def warm_starter(self, x: np.ndarray, y: np.ndarray):
        return lambda: self._prob.warm_start(x=x, y=y)

    def update_matrices(self, Px=None, Px_idx=None, Ax=None, Ax_idx=None) -> None:
        kw = {k: v for k, v in (("Px", Px), ("Px_idx", Px_idx), ("Ax", Ax), ("Ax_idx", Ax_idx)) if v is not None}
        self._prob.update(**kw)

    def solve(self) -> tuple[int, int]:
        res = self._res = self._prob.solve(raise_error=False)
        self.x, self.y = res.x, res.y
        return res.info.status_val, res.info.iter

    @property
    def status(self) -> str:
        return self._res.info.status if self._res is not None else "unsolved"


def make_solver(P, q, A, l, u, options: dict, binding: str = "auto"):
    """OSQP set up on ``(P, q, A, l, u)`` with ``options``: the C binding ("c", or "auto" when it
    is verified), else the Python interface ("python", or "auto" without a verified binding)."""
    if binding == "python" or (binding == "auto" and isinstance(c_api(), str)):
        return PySolver(P, q, A, l, u, options)
    return CSolver(P, q, A, l, u, options)


def osqp_infinity() -> float:
    from osqp import ext_builtin as ext

    return float(ext.OSQP_INFTY)
