"""Solver settings files (``solvers/*.toml``): *how* a plan is computed, apart from *what*.

Sections::

    [transcription]   intervals (optional: overrides approach.intervals), tether_nodes_per_arm,
                      substeps ("auto" or int), tether_model ("quasi-static" | "dynamic"),
                      integrator ("auto" | "rk4" | "imex" | "radau"), radau_stages (1-3),
                      smoothing_m, norm_eps_m, expand, map_mode, tether_form ("compliant" |
                      "force"), dynamic_init ("quasi-static" | "cubic")
    [ipopt]           IPOPT options (names checked against a list of known options)
    [warm_start]      IPOPT options used instead of/in addition to [ipopt] for warm starts

Checked as problem files are (pydantic, the same messages): unknown sections and keys and bad
values are a ``ProblemError`` naming the key path and the reason
(``transcription.radau_stages: must be one of 1, 2 or 3 (got 4)``).
"""

from __future__ import annotations

import dataclasses
from pathlib import Path
from typing import Any, Literal, Optional

from pydantic import BaseModel, ConfigDict, Field, ValidationError, create_model, field_validator
from pydantic.dataclasses import dataclass

from ..errors import ProblemError
from ..problem import format_validation_error, read_toml, unknown_key_error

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


# IPOPT's options as a schema: every option optional, of its type (an integer is accepted where a
# number is); an unknown option is an unknown key
IpoptOptions = create_model("IpoptOptions", __config__=ConfigDict(extra="forbid", strict=True),
                            **{k: (Optional[t], None) for k, t in _IPOPT.items()})


@dataclass(frozen=True, config=ConfigDict(extra="forbid", strict=True, allow_inf_nan=False))
class SolverSettings:
    """The ``[transcription]`` keys (module docstring), the IPOPT options of cold (``ipopt``) and
    warm (``warm_start``) solves and the file they came from (``source``). Validated on
    construction (also by ``dataclasses.replace``)."""

    intervals: Optional[int] = Field(None, ge=2, le=5000)
    tether_nodes_per_arm: int = Field(0, ge=0)
    substeps: Any = "auto"  # "auto" or an integer >= 1
    integrator: Literal["auto", "rk4", "imex", "radau"] = "auto"
    radau_stages: Literal[1, 2, 3] = 2
    tether_model: Literal["quasi-static", "dynamic"] = "quasi-static"
    smoothing_m: float = Field(1e-3, gt=0)
    norm_eps_m: float = Field(1e-6, gt=0)
    expand: Any = "structured"  # true, false, "auto" or "structured"
    map_mode: Literal["serial", "unroll", "thread", "openmp"] = "serial"
    tether_form: Literal["compliant", "slaved", "force"] = "slaved"
    dynamic_init: Literal["quasi-static", "cubic"] = "quasi-static"
    warm_predictor: bool = True
    cold_predictor: bool = True
    ipopt: dict[str, Any] = Field(default_factory=lambda: dict(DEFAULT_IPOPT))
    warm_start: dict[str, Any] = Field(default_factory=lambda: dict(DEFAULT_WARM))
    source: str = "defaults"

    @field_validator("substeps")
    @classmethod
    def _substeps(cls, v):
        if (isinstance(v, str) and v == "auto") or (isinstance(v, int) and not isinstance(v, bool) and v >= 1):
            return v
        raise ValueError(f"must be 'auto' or an integer >= 1 (got {v!r})")

    @field_validator("radau_stages", mode="before")
    @classmethod
    def _stages(cls, v):
        if isinstance(v, bool):  # (True == 1: refused by name)
            raise ValueError(f"must be one of 1, 2 or 3 (got {v!r})")
        return v

    @field_validator("expand")
    @classmethod
    def _expand(cls, v):
        if isinstance(v, bool) or (isinstance(v, str) and v in ("auto", "structured")):
            return v
        raise ValueError(f"must be true, false, 'auto' or 'structured' (got {v!r})")

    def ipopt_key(self) -> tuple:
        return (tuple(sorted(self.ipopt.items())), tuple(sorted(self.warm_start.items())))


TRANSCRIPTION_KEYS = sorted(f.name for f in dataclasses.fields(SolverSettings)
                            if f.name not in ("ipopt", "warm_start", "source"))


class SolverFile(BaseModel):
    """The layout of a solver file: its sections."""

    model_config = ConfigDict(extra="forbid")
    transcription: dict[str, Any] = {}  # the keys of SolverSettings
    ipopt: dict[str, Any] = {}  # IpoptOptions
    warm_start: dict[str, Any] = {}  # IpoptOptions


def _ipopt_options(section: str, data: dict) -> dict:
    """IPOPT options of ``[section]``, validated (:data:`IpoptOptions`), in the file's order."""
    unknown = unknown_key_error(data, IpoptOptions, f"{section}.")
    if unknown is not None:
        raise unknown
    try:
        opts = IpoptOptions.model_validate(data)
    except ValidationError as exc:
        raise format_validation_error(exc, prefix=f"{section}.") from None
    return {k: getattr(opts, k) for k in data}


def load_solver(source: str | Path | dict | None) -> SolverSettings:
    """Read a solver file (a path or a shipped name; or a mapping of the same shape; ``None``:
    defaults). Raises :class:`~tetheropt.errors.ProblemError` naming the key path and the reason."""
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
    unknown = unknown_key_error(data, SolverFile)
    if unknown is not None:
        raise unknown
    try:
        file = SolverFile.model_validate(data)
    except ValidationError as exc:
        raise format_validation_error(exc) from None
    tr = file.transcription
    for key in tr:
        if key not in TRANSCRIPTION_KEYS:
            raise ProblemError(f"transcription.{key}", f"unknown key (allowed here: {', '.join(TRANSCRIPTION_KEYS)})")
    ip = dict(DEFAULT_IPOPT)
    if tr.get("tether_model") == "dynamic":
        ip.update(DYNAMIC_IPOPT)
    ip.update(_ipopt_options("ipopt", file.ipopt))
    ws = dict(DEFAULT_WARM)
    ws.update(_ipopt_options("warm_start", file.warm_start))
    try:
        return SolverSettings(**tr, ipopt=ip, warm_start=ws, source=name)
    except ValidationError as exc:
        raise format_validation_error(exc, prefix="transcription.") from None
