"""Solver settings files (``solvers/*.toml``): *how* a plan is computed, apart from *what*.

Sections::

    [transcription]   intervals (optional: overrides approach.intervals), tether_nodes_per_arm,
                      substeps ("auto" or int), tether_model ("quasi-static" | "dynamic"),
                      integrator ("auto" | "rk4" | "imex" | "radau"), radau_stages (1-3),
                      smoothing_m, norm_eps_m, expand, map_mode, tether_form ("compliant" |
                      "force"), dynamic_init ("quasi-static" | "cubic")
    [ipopt]           IPOPT options (names checked against a list of known options)
    [warm_start]      IPOPT options used instead of/in addition to [ipopt] for warm starts

Unknown sections and keys are errors naming the key (``ProblemError``).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

from ..errors import ProblemError
from ..problem import read_toml

_TRANSCRIPTION = {
    "intervals": (int, type(None)),
    "tether_nodes_per_arm": (int,),
    "substeps": (int, str),
    "integrator": (str,),
    "radau_stages": (int,),
    "tether_model": (str,),
    "smoothing_m": (float, int),
    "norm_eps_m": (float, int),
    "expand": (bool, str),
    "map_mode": (str,),
    "tether_form": (str,),
    "dynamic_init": (str,),
    "warm_predictor": (bool,),
    "cold_predictor": (bool,),
}

# IPOPT options accepted in [ipopt] / [warm_start] (a deliberately explicit list: a misspelt
# option must fail here, not be ignored)
_IPOPT = {
    "tol": float, "acceptable_tol": float, "acceptable_iter": int, "constr_viol_tol": float,
    "acceptable_constr_viol_tol": float, "dual_inf_tol": float, "compl_inf_tol": float,
    "max_iter": int, "max_wall_time": float, "max_cpu_time": float, "print_level": int, "sb": str,
    "linear_solver": str, "mu_strategy": str, "mu_init": float, "mu_oracle": str,
    "hessian_approximation": str, "limited_memory_max_history": int, "nlp_scaling_method": str,
    "obj_scaling_factor": float, "bound_push": float, "bound_frac": float, "bound_relax_factor": float,
    "warm_start_init_point": str, "warm_start_bound_push": float, "warm_start_bound_frac": float,
    "warm_start_slack_bound_push": float, "warm_start_slack_bound_frac": float,
    "warm_start_mult_bound_push": float, "fixed_variable_treatment": str, "expect_infeasible_problem": str,
    "required_infeasibility_reduction": float, "max_soc": int, "line_search_method": str,
    "print_timing_statistics": str, "mu_target": float, "nlp_lower_bound_inf": float,
    "nlp_upper_bound_inf": float, "honor_original_bounds": str, "check_derivatives_for_naninf": str,
    "theta_max_fact": float, "theta_min_fact": float, "watchdog_shortened_iter_trigger": int,
    "mumps_pivot_order": int, "mumps_permuting_scaling": int, "mumps_scaling": int, "mumps_mem_percent": int,
    "mumps_pivtol": float, "linear_system_scaling": str, "neg_curv_test_tol": float, "alpha_for_y": str, "constr_mult_init_max": float, "bound_mult_init_method": str, "nlp_scaling_max_gradient": float,
}

DEFAULT_IPOPT = {"tol": 1e-8, "max_iter": 1000, "print_level": 0, "sb": "yes", "linear_solver": "mumps",
                 "mu_strategy": "adaptive", "fixed_variable_treatment": "make_parameter"}
# dynamic tether: its cold solve starts at the converged quasi-static plan (near-optimal), where
# the adaptive barrier update re-centres far from it: measured at N = 200, M = 3, adaptive (mu_init
# 0.1 or 1e-5) stalls at inf_pr 5e-2 (line-search steps 2^-11), monotone from 1e-5 converges in 7
# iterations; [ipopt] keys given in the file win
DYNAMIC_IPOPT = {"mu_strategy": "monotone", "mu_init": 1e-5}
DEFAULT_WARM = {"mu_init": 1e-9, "warm_start_bound_push": 1e-12, "warm_start_bound_frac": 1e-12,
                "warm_start_slack_bound_push": 1e-12, "warm_start_slack_bound_frac": 1e-12,
                "warm_start_mult_bound_push": 1e-12}


@dataclass(frozen=True)
class SolverSettings:
    intervals: int | None = None
    tether_nodes_per_arm: int = 0
    substeps: int | str = "auto"
    integrator: str = "auto"
    radau_stages: int = 2
    tether_model: str = "quasi-static"
    smoothing_m: float = 1e-3
    norm_eps_m: float = 1e-6
    expand: bool | str = "structured"
    map_mode: str = "serial"
    tether_form: str = "slaved"
    dynamic_init: str = "quasi-static"
    warm_predictor: bool = True
    cold_predictor: bool = True
    ipopt: dict = field(default_factory=lambda: dict(DEFAULT_IPOPT))
    warm_start: dict = field(default_factory=lambda: dict(DEFAULT_WARM))
    source: str = "defaults"

    def ipopt_key(self) -> tuple:
        return (tuple(sorted(self.ipopt.items())), tuple(sorted(self.warm_start.items())))


def _check_ipopt(section: str, data: dict) -> dict:
    out = {}
    for k, v in data.items():
        if k not in _IPOPT:
            raise ProblemError(f"{section}.{k}", "unknown IPOPT option (known here: " + ", ".join(sorted(_IPOPT)) + ")")
        typ = _IPOPT[k]
        if typ is float and isinstance(v, int) and not isinstance(v, bool):
            v = float(v)
        if not isinstance(v, typ) or isinstance(v, bool):
            raise ProblemError(f"{section}.{k}", f"must be {typ.__name__} (got {v!r})")
        out[k] = v
    return out


def load_solver(source: str | Path | dict | None) -> SolverSettings:
    """Read a solver file (or a mapping of the same shape; ``None``: defaults)."""
    if source is None:
        return SolverSettings()
    if isinstance(source, SolverSettings):
        return source
    name = "mapping"
    if isinstance(source, dict):
        data = source
    else:
        name = str(source)
        from ..resources import resolve  # a file given by the user, else a shipped name (ipopt_fast)

        data = read_toml(resolve("solvers", source), "solver file")
    for sec in data:
        if sec not in ("transcription", "ipopt", "warm_start"):
            raise ProblemError(sec, "unknown section (allowed: transcription, ipopt, warm_start)")
    tr = {}
    for k, v in data.get("transcription", {}).items():
        if k not in _TRANSCRIPTION:
            raise ProblemError(f"transcription.{k}", "unknown key (allowed here: " + ", ".join(sorted(_TRANSCRIPTION)) + ")")
        if not isinstance(v, _TRANSCRIPTION[k]) or (isinstance(v, bool) and bool not in _TRANSCRIPTION[k]):
            raise ProblemError(f"transcription.{k}", f"wrong type (got {v!r})")
        tr[k] = v
    if isinstance(tr.get("substeps"), str) and tr["substeps"] != "auto":
        raise ProblemError("transcription.substeps", f"must be 'auto' or an integer >= 1 (got {tr['substeps']!r})")
    if isinstance(tr.get("substeps"), int) and tr["substeps"] < 1:
        raise ProblemError("transcription.substeps", f"must be >= 1 (got {tr['substeps']})")
    if tr.get("integrator", "auto") not in ("auto", "rk4", "imex", "radau"):
        raise ProblemError("transcription.integrator",
                           f"must be one of 'auto', 'rk4', 'imex', 'radau' (got {tr['integrator']!r})")
    if tr.get("radau_stages", 2) not in (1, 2, 3):
        raise ProblemError("transcription.radau_stages", f"must be 1, 2 or 3 (got {tr['radau_stages']})")
    if tr.get("tether_model", "quasi-static") not in ("quasi-static", "dynamic"):
        raise ProblemError("transcription.tether_model", f"must be 'quasi-static' or 'dynamic' (got {tr['tether_model']!r})")
    if isinstance(tr.get("expand"), str) and tr["expand"] not in ("auto", "structured"):
        raise ProblemError("transcription.expand",
                           f"must be true, false, 'auto' or 'structured' (got {tr['expand']!r})")
    if tr.get("tether_form", "slaved") not in ("compliant", "slaved", "force"):
        raise ProblemError("transcription.tether_form",
                           f"must be 'compliant', 'slaved' or 'force' (got {tr['tether_form']!r})")
    if tr.get("dynamic_init", "quasi-static") not in ("quasi-static", "cubic"):
        raise ProblemError("transcription.dynamic_init", f"must be 'quasi-static' or 'cubic' (got {tr['dynamic_init']!r})")
    if tr.get("map_mode", "serial") not in ("serial", "unroll", "thread", "openmp"):
        raise ProblemError("transcription.map_mode", f"must be serial, unroll, thread or openmp (got {tr['map_mode']!r})")
    if tr.get("intervals") is not None and not 2 <= tr["intervals"] <= 5000:
        raise ProblemError("transcription.intervals", f"must be in [2, 5000] (got {tr['intervals']})")
    if tr.get("tether_nodes_per_arm", 0) < 0:
        raise ProblemError("transcription.tether_nodes_per_arm", f"must be >= 0 (got {tr['tether_nodes_per_arm']})")
    for k in ("smoothing_m", "norm_eps_m"):
        if k in tr:
            tr[k] = float(tr[k])
            if tr[k] <= 0:
                raise ProblemError(f"transcription.{k}", f"must be > 0 (got {tr[k]})")
    ip = dict(DEFAULT_IPOPT)
    if tr.get("tether_model") == "dynamic":
        ip.update(DYNAMIC_IPOPT)
    ip.update(_check_ipopt("ipopt", data.get("ipopt", {})))
    ws = dict(DEFAULT_WARM)
    ws.update(_check_ipopt("warm_start", data.get("warm_start", {})))
    return SolverSettings(**tr, ipopt=ip, warm_start=ws, source=name)
