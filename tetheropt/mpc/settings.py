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
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, fields, replace
from pathlib import Path
from typing import Any, Mapping

from ..errors import ProblemError
from ..problem import read_toml

DEFAULT_FILE = "solvers/osqp_mpc.toml"
FACET_FAMILIES = (6, 8, 14, 26)
WARM_STARTS = ("predict", "shift", "previous", "none")
OSQP_BINDINGS = ("auto", "c", "python")  # cube, octahedron, cube+octahedron, +edges; other counts: spherical lattice

DEFAULT_OSQP = {"eps_abs": 1e-4, "eps_rel": 1e-4, "max_iter": 4000, "polishing": False, "warm_starting": True,
                "adaptive_rho": True, "check_termination": 10, "verbose": False}


class SettingsError(ProblemError):
    """A bad MPC settings file or value: names the key path."""


@dataclass(frozen=True)
class MPCSettings:
    horizon: int = 30
    rate_hz: float = 50.0
    position_weight: float = 1.0
    velocity_weight: float = 10.0
    thrust_weight: float = 10.0
    thrust_facets: int = 14
    thrust_margin: float = 1e-3
    keep_out_penalty: float = 1e2
    accept_inaccurate: bool = False
    warm_start: str = "predict"
    predicted_check_termination: int = 1
    osqp_binding: str = "auto"
    osqp: dict = field(default_factory=lambda: dict(DEFAULT_OSQP))
    source: str = "defaults"

    @property
    def dt_s(self) -> float:
        return 1.0 / self.rate_hz

    def with_values(self, **kw) -> "MPCSettings":
        """A copy with ``mpc`` keys changed (``osqp={...}`` merges into the OSQP options), validated."""
        osqp = dict(self.osqp)
        osqp.update(kw.pop("osqp", {}) or {})
        return _validated(replace(self, osqp=osqp, **kw))

    def to_dict(self) -> dict:
        d = {f.name: getattr(self, f.name) for f in fields(self) if f.name not in ("osqp", "source")}
        return {"mpc": d, "osqp": dict(self.osqp), "source": self.source}


_MPC_KEYS = [f.name for f in fields(MPCSettings) if f.name not in ("osqp", "source")]


def _validated(s: MPCSettings) -> MPCSettings:
    def bad(key, why):
        raise SettingsError(f"mpc.{key}", why)

    if not isinstance(s.horizon, int) or isinstance(s.horizon, bool) or s.horizon < 1:
        bad("horizon", f"must be an integer >= 1 (got {s.horizon!r})")
    for key in ("rate_hz", "position_weight", "velocity_weight", "thrust_weight", "keep_out_penalty"):
        v = getattr(s, key)
        if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v) or v <= 0:
            bad(key, f"must be a number > 0 (got {v!r})")
    if not isinstance(s.thrust_facets, int) or isinstance(s.thrust_facets, bool) or \
            (s.thrust_facets not in FACET_FAMILIES and s.thrust_facets < 12):
        bad("thrust_facets", f"must be one of {list(FACET_FAMILIES)} or an integer >= 12 (got {s.thrust_facets!r})")
    if not isinstance(s.thrust_margin, (int, float)) or not 0 <= s.thrust_margin < 0.5:
        bad("thrust_margin", f"must be in [0, 0.5) (got {s.thrust_margin!r})")
    if not isinstance(s.accept_inaccurate, bool):
        bad("accept_inaccurate", f"must be true or false (got {s.accept_inaccurate!r})")
    v = s.predicted_check_termination
    if not isinstance(v, int) or isinstance(v, bool) or v < 1:
        bad("predicted_check_termination", f"must be an integer >= 1 (got {v!r})")
    if s.warm_start not in WARM_STARTS:
        bad("warm_start", f"must be one of {list(WARM_STARTS)} (got {s.warm_start!r})")
    if s.osqp_binding not in OSQP_BINDINGS:
        bad("osqp_binding", f"must be one of {list(OSQP_BINDINGS)} (got {s.osqp_binding!r})")
    if s.osqp_binding == "c":
        from .qp import c_api

        why = c_api()
        if isinstance(why, str):
            bad("osqp_binding", f'"c" is not available here: {why} (use "auto" or "python")')
    _check_osqp(s.osqp)
    return s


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
            raise SettingsError(f"osqp.{key}", f"rejected by OSQP: {exc} (got {value!r})") from None


def _resolve(path: str | Path) -> Path:
    from ..resources import resolve  # a file given by the user, else a shipped name (solvers/osqp_mpc.toml)

    return resolve("solvers", path, error=SettingsError, what="MPC settings file")


def load_settings(source: str | Path | Mapping | MPCSettings | None = DEFAULT_FILE) -> MPCSettings:
    """Read and validate MPC settings (a TOML path, a mapping of the same shape, or settings)."""
    if isinstance(source, MPCSettings):
        return _validated(source)
    if source is None:
        return _validated(MPCSettings())
    if isinstance(source, Mapping):
        data, name = dict(source), "mapping"
    else:
        path = _resolve(source)
        data = read_toml(path, "settings file", SettingsError)
        name = str(path)
    for key in data:
        if key not in ("mpc", "osqp"):
            raise SettingsError(key, "unknown section (allowed: mpc, osqp)")
    mpc = dict(data.get("mpc", {}))
    for key in mpc:
        if key not in _MPC_KEYS:
            raise SettingsError(f"mpc.{key}", f"unknown key (allowed here: {', '.join(sorted(_MPC_KEYS))})")
    osqp = dict(DEFAULT_OSQP)
    osqp.update(data.get("osqp", {}))
    return _validated(MPCSettings(**mpc, osqp=osqp, source=name))
