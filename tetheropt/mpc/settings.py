"""MPC tracker settings (``solvers/osqp_mpc.toml``): the *how* of tracking, apart from the problem.

File layout (every key optional; defaults below; unknown keys are errors naming the key)::

    [mpc]
    horizon = 30              # stages of 1/rate_hz each
    rate_hz = 50.0            # MPC sample rate; sim.control_rate_hz must be an integer multiple of it
    position_weight = 1.0     # Q on the robots' position deviation (relative to the target), per m²
    velocity_weight = 10.0    # Q on the velocity deviation, per (m/s)²
    thrust_weight = 10.0      # R on the thrust deviation from the plan's feed-forward, per N²
    thrust_facets = 14        # facets of the polyhedral inner approximation of each robot's thrust ball
    thrust_margin = 1e-3      # the polytope is scaled to (1 − margin)·max_thrust_n (OSQP's tolerance)
    keep_out_penalty = 1e2    # exact L1 penalty on the keep-out slack, per m (exact above the multiplier)
    tension_weight = 1.0      # reel-in plans: R on the arms' tension deviation from the plan's, per N²
    reel_penalty = 1e3        # reel-in plans: exact L1 penalty on the reel rows' slacks (reel rate
                              # beyond reels.max_rate_m_s, per m/s; arm below reels.min_length_m, per m)
    merge_rtol = 1e-11        # plan intervals whose linearisations (and soft rows' slopes) agree to this
                              # (× the largest entry) share them: the QP's matrices change only where the
                              # model does (each change refactors OSQP's KKT matrix)
    grip_arm_distance_m = 0.05  # reel-in plans: a robot's gripper is armed within this of its
                              # docking point (and slower over the surface than robots.grip_max_speed_m_s)
    accept_inaccurate = false # accept OSQP's "solved inaccurate" (else: fall back to the LQR)
    warm_start = "predict"    # "predict" (the no-active-row solution when it satisfies every row,
                              # else "shift"), "shift" (previous solution moved one stage),
                              # "previous" (OSQP's last iterate) or "none" (cold)
    predicted_check_termination = 1  # OSQP's check_termination for a solve warm-started from the
                              # prediction (an optimum: accepted after one iteration); the others
                              # use osqp.check_termination
    osqp_binding = "auto"     # "c": OSQP's C API through ctypes (checked against the library: no
                              # per-step copies); "python": osqp.OSQP; "auto": "c" where it checks

    [osqp]                    # passed to OSQP's setup(); names checked against OSQP itself
    eps_abs = 1e-4
    ...

    [reel_in]                 # [mpc] keys for reel-in plans, over REEL_IN_MPC (below) over [mpc]
    position_weight = 1e4
    ...

A reel-in lasts seconds and docks within centimetres on a robot of 1 N thrust: it is tracked
with stiffer weights and a shorter horizon than a 600 s approach (:data:`REEL_IN_MPC`, measured on
the tests' single robot reeled over a cube's edge: docking 1.7 mm from a +5 cm/s lateral kick
against 4.7 cm under the approach's weights), its plan intervals' linearisations merged to 3 %
(3 distinct ones in 40 intervals, 6 matrix updates a flight instead of 80, the same dockings to
0.2 mm) and OSQP's own warm start (50 iterations median against 80 from the shifted solution);
:meth:`MPCSettings.for_plan` applies them.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path
from typing import Any, Literal, Mapping

from pydantic import BaseModel, ConfigDict, Field, ValidationError, field_validator
from pydantic.dataclasses import dataclass

from ..errors import ProblemError
from ..problem import format_validation_error, read_toml, unknown_key_error

DEFAULT_FILE = "solvers/osqp_mpc.toml"
REEL_IN_MPC = {"horizon": 15, "position_weight": 1e4, "velocity_weight": 1e3, "thrust_weight": 1.0,
               "tension_weight": 1.0, "merge_rtol": 0.03, "warm_start": "previous"}
FACET_FAMILIES = (6, 8, 14, 26)  # cube, octahedron, cube+octahedron, +edges; other counts: spherical lattice
WARM_STARTS = ("predict", "shift", "previous", "none")
OSQP_BINDINGS = ("auto", "c", "python")

DEFAULT_OSQP = {"eps_abs": 1e-4, "eps_rel": 1e-4, "max_iter": 4000, "polishing": False, "warm_starting": True,
                "adaptive_rho": True, "check_termination": 10, "verbose": False}

# the settings are checked as problem files are: unknown keys and a bad value name the key path
# and the reason ("mpc.horizon: must be >= 1 (got 0)"); numbers are numbers (not booleans), finite
_CONFIG = ConfigDict(extra="forbid", strict=True, allow_inf_nan=False)


class SettingsError(ProblemError):
    """A bad MPC settings file or value: names the key path."""


@dataclass(frozen=True, config=_CONFIG)
class MPCSettings:
    """The ``[mpc]`` keys (module docstring), the ``[osqp]`` options (``osqp``, OSQP's defaults of
    :data:`DEFAULT_OSQP` under the file's) and the file they came from (``source``). Validated on
    construction (also by ``dataclasses.replace`` and :meth:`with_values`)."""

    horizon: int = Field(30, ge=1)
    rate_hz: float = Field(50.0, gt=0)
    position_weight: float = Field(1.0, gt=0)
    velocity_weight: float = Field(10.0, gt=0)
    thrust_weight: float = Field(10.0, gt=0)
    thrust_facets: int = 14
    thrust_margin: float = Field(1e-3, ge=0, lt=0.5)
    keep_out_penalty: float = Field(1e2, gt=0)
    tension_weight: float = Field(1.0, gt=0)
    reel_penalty: float = Field(1e3, gt=0)
    grip_arm_distance_m: float = Field(0.05, gt=0)
    merge_rtol: float = Field(1e-11, ge=0, lt=1)
    accept_inaccurate: bool = False
    warm_start: Literal["predict", "shift", "previous", "none"] = "predict"
    predicted_check_termination: int = Field(1, ge=1)
    osqp_binding: Literal["auto", "c", "python"] = "auto"
    osqp: dict[str, Any] = Field(default_factory=lambda: dict(DEFAULT_OSQP))
    reel_in: dict[str, Any] = Field(default_factory=lambda: dict(REEL_IN_MPC))
    source: str = "defaults"

    @field_validator("thrust_facets")
    @classmethod
    def _facets(cls, v: int) -> int:
        if v not in FACET_FAMILIES and v < 12:
            raise ValueError(f"must be one of {list(FACET_FAMILIES)} or an integer >= 12 (got {v!r})")
        return v

    @field_validator("osqp_binding")
    @classmethod
    def _binding(cls, v: str) -> str:
        if v == "c":
            from .qp import c_api

            why = c_api()
            if isinstance(why, str):
                raise ValueError(f'"c" is not available here: {why} (use "auto" or "python")')
        return v

    @field_validator("osqp")
    @classmethod
    def _osqp(cls, v: dict) -> dict:
        _check_osqp(v)
        return v

    @property
    def dt_s(self) -> float:
        return 1.0 / self.rate_hz

    def with_values(self, **kw) -> "MPCSettings":
        """A copy with ``mpc`` keys changed (``osqp={...}`` merges into the OSQP options,
        ``reel_in={...}`` into the reel-in's keys), validated."""
        osqp = dict(self.osqp)
        osqp.update(kw.pop("osqp", {}) or {})
        reel = dict(self.reel_in)
        reel.update(kw.pop("reel_in", {}) or {})
        return _validated({**self.to_dict()["mpc"], **kw}, osqp, self.source, reel)

    def for_plan(self, kind: str) -> "MPCSettings":
        """The settings a plan of ``kind`` is tracked with: these, with the ``reel_in`` keys for a
        reel-in."""
        return self.with_values(**self.reel_in) if kind == "reel-in" else self

    def to_dict(self) -> dict:
        d = {f.name: getattr(self, f.name) for f in dataclasses.fields(self) if f.name not in _NOT_MPC}
        return {"mpc": d, "osqp": dict(self.osqp), "reel_in": dict(self.reel_in), "source": self.source}


_NOT_MPC = ("osqp", "reel_in", "source")
MPC_KEYS = sorted(f.name for f in dataclasses.fields(MPCSettings) if f.name not in _NOT_MPC)


class SettingsFile(BaseModel):
    """The layout of an MPC settings file: the ``[mpc]`` and ``[osqp]`` sections."""

    model_config = ConfigDict(extra="forbid")
    mpc: dict[str, Any] = {}  # the keys of MPCSettings
    osqp: dict[str, Any] = {}  # OSQP's own options, judged by OSQP
    reel_in: dict[str, Any] = {}  # [mpc] keys for reel-in plans (over REEL_IN_MPC)


def _validated(mpc: Mapping[str, Any], osqp: dict, source: str, reel_in: Mapping[str, Any] | None = None) -> MPCSettings:
    """:class:`MPCSettings` from the ``[mpc]`` keys, the OSQP options, the source and the
    ``[reel_in]`` keys (default :data:`REEL_IN_MPC`), or the first error as :class:`SettingsError`
    (``mpc.<key>`` for the ``[mpc]`` keys, ``reel_in.<key>`` for the reel-in's)."""
    for key in mpc:
        if key not in MPC_KEYS:
            raise SettingsError(f"mpc.{key}", f"unknown key (allowed here: {', '.join(MPC_KEYS)})")
    reel = dict(REEL_IN_MPC if reel_in is None else reel_in)
    for key in reel:
        if key not in MPC_KEYS:
            raise SettingsError(f"reel_in.{key}", f"unknown key (allowed here: {', '.join(MPC_KEYS)})")
    try:
        out = MPCSettings(**mpc, osqp=osqp, reel_in=reel, source=source)
    except ValidationError as exc:
        err = max(exc.errors(), key=lambda e: len(e["loc"]))
        prefix = "" if err["loc"] and err["loc"][0] in ("osqp", "source") else "mpc."
        raise format_validation_error(err, SettingsError, prefix) from None
    try:  # the reel-in's values, judged as [mpc] keys
        MPCSettings(**{**mpc, **reel}, osqp=osqp, source=source)
    except ValidationError as exc:
        err = max(exc.errors(), key=lambda e: len(e["loc"]))
        raise format_validation_error(err, SettingsError, "reel_in.") from None
    return out


def _check_osqp(options: Mapping[str, Any]) -> None:
    """Let OSQP itself judge the option names and values (on a 1×1 QP), naming the key on error."""
    import numpy as np
    import osqp
    import scipy.sparse as sp

    for key, value in options.items():
        probe = osqp.OSQP()
        try:
            probe.setup(sp.csc_matrix(np.eye(1)), np.zeros(1), sp.csc_matrix(np.eye(1)), -np.ones(1), np.ones(1),
                        **{**DEFAULT_OSQP, key: value})
        except (ValueError, TypeError) as exc:
            if "Unrecognized" in str(exc):
                raise SettingsError(f"osqp.{key}", "unknown OSQP setting") from None
            why = str(exc).strip().splitlines()[0] if str(exc).strip() else type(exc).__name__
            raise SettingsError(f"osqp.{key}", f"rejected by OSQP: {why} (got {value!r})") from None
        except osqp.OSQPException as exc:  # OSQP's own settings check (it prints the reason)
            raise SettingsError(f"osqp.{key}", f"rejected by OSQP's settings check, error {exc} (got {value!r})") from None


def _resolve(path: str | Path) -> Path:
    from ..resources import resolve  # a file given by the user, else a shipped name (solvers/osqp_mpc.toml)

    return resolve("solvers", path, error=SettingsError, what="MPC settings file")


def load_settings(source: str | Path | Mapping | MPCSettings | None = DEFAULT_FILE) -> MPCSettings:
    """Read and validate MPC settings (a TOML path or shipped name, a mapping of the same shape,
    or settings). Raises :class:`SettingsError` naming the key path and the reason."""
    if isinstance(source, MPCSettings):
        return source
    if source is None:
        return MPCSettings()
    if isinstance(source, Mapping):
        data, name = dict(source), "mapping"
    else:
        path = _resolve(source)
        data = read_toml(path, "settings file", SettingsError)
        name = str(path)
    unknown = unknown_key_error(data, SettingsFile, error=SettingsError)
    if unknown is not None:
        raise unknown
    try:
        file = SettingsFile.model_validate(data)
    except ValidationError as exc:
        raise format_validation_error(exc, SettingsError) from None
    return _validated(file.mpc, {**DEFAULT_OSQP, **file.osqp}, name, {**REEL_IN_MPC, **file.reel_in})
