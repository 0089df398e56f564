"""Problem files: schema, loading, dotted overrides, validation.

``load_problem(source, overrides)`` reads a TOML file (or a mapping of the same shape), applies
dotted-key overrides, validates everything once and returns a frozen :class:`Problem`. Keys that
carry a unit spell it (``altitude_km``, ``angular_velocity_deg_s``); each such section also
offers the SI value as a property (``orbit.altitude_m``, ``target.angular_velocity_rad_s``).
Unknown keys are errors; every error names its key path: ``tether.diameter_m: must be > 0 (got -0.001)``.
"""

from __future__ import annotations

import copy
import math
import tomllib
import typing
from collections.abc import Mapping
from datetime import datetime, timezone
from functools import cached_property
from pathlib import Path
from typing import Annotated, Any, Literal, Union

import numpy as np
from pydantic import BaseModel, ConfigDict, Field, ValidationError, field_validator, model_validator

from . import materials as _materials
from .errors import ProblemError, TetheroptError
from .orbit import MU_EARTH_M3_S2, R_EARTH_M, atmosphere_density_kg_m3, mean_motion_rad_s, orbital_speed_m_s
from .resources import resolve

Pos = Annotated[float, Field(gt=0)]
NonNeg = Annotated[float, Field(ge=0)]
Vec3 = tuple[float, float, float]


class _Section(BaseModel):
    # allow_inf_nan=False: a NaN or an infinity anywhere (TOML's nan, inf; --set key=nan) is refused
    # at load, naming its key ("initial.velocity_m_s[0]: must be finite (got nan)"), not accepted to
    # surface later as a diverged run
    model_config = ConfigDict(extra="forbid", frozen=True, strict=False, allow_inf_nan=False,
                              ignored_types=(cached_property,))

    # equality and hash by the fields only: a cached_property (topology, geometry) lands in the
    # instance __dict__, which pydantic's own __eq__ would compare (arrays: ambiguous truth value)
    def __eq__(self, other):
        if type(other) is not type(self):
            return NotImplemented
        return all(getattr(self, k) == getattr(other, k) for k in type(self).model_fields)

    def __hash__(self):
        return hash(tuple(_hashable(getattr(self, k)) for k in type(self).model_fields))


def _hashable(value):
    if isinstance(value, (list, tuple)):
        return tuple(_hashable(v) for v in value)
    if isinstance(value, dict):
        return tuple(sorted((k, _hashable(v)) for k, v in value.items()))
    return value


# t = 0 of an altitude-only orbit without ``start_utc``: J2000.0 (2000-01-01 12:00 UTC)
DEFAULT_START_UTC = datetime(2000, 1, 1, 12, 0, 0, tzinfo=timezone.utc)
# a TLE (SGP4) or a set of elements (two-body) predicts the orbit within this many days of its epoch
EPOCH_LIMIT_DAYS = 30.0
MIN_PERIGEE_KM = 100.0


def _utc(value: datetime) -> datetime:
    """``value`` as an aware UTC datetime (a time without a zone is UTC)."""
    return value.replace(tzinfo=timezone.utc) if value.tzinfo is None else value.astimezone(timezone.utc)


def tle_checksum(line: str) -> int:
    """The mod-10 checksum of a TLE line: the sum of the digits of columns 1-68, a minus sign
    counting 1."""
    return sum(int(c) if c.isdigit() else (1 if c == "-" else 0) for c in line[:68]) % 10


# (first column, last column (1-based, inclusive), field) of the numbers read from each TLE line
_TLE_FIELDS = {1: ((19, 32, "epoch"), (34, 43, "mean motion derivative")),
               2: ((9, 16, "inclination"), (18, 25, "right ascension of the node"), (27, 33, "eccentricity"),
                   (35, 42, "argument of perigee"), (44, 51, "mean anomaly"), (53, 63, "mean motion"))}


def _check_tle_line(number: int, line: str) -> str:
    """A reason why ``line`` is not TLE line ``number`` (1 or 2), or ""."""
    if len(line) != 69:
        return f"must be 69 characters (got {len(line)})"
    if not line.startswith(f"{number} "):
        return f"must start with '{number} ' (got {line[:2]!r})"
    if not line[68].isdigit():
        return f"column 69 must be the checksum digit (got {line[68]!r})"
    want = tle_checksum(line)
    if int(line[68]) != want:
        return f"checksum of line {number} is {want}, the line says {line[68]}"
    for first, last, what in _TLE_FIELDS[number]:
        text = line[first - 1:last].strip()
        try:
            float(("0" + text) if what == "eccentricity" else text)
        except ValueError:
            return f"unparsable {what} in columns {first}-{last} ({line[first - 1:last]!r})"
    return ""


class Elements(_Section):
    """Osculating Keplerian elements in the inertial frame (GCRS) at ``epoch_utc``; two-body motion."""
    a_km: Pos
    e: Annotated[float, Field(ge=0, lt=1)] = 0.0
    i_deg: Annotated[float, Field(ge=0, le=180)] = 0.0
    raan_deg: float = 0.0
    argp_deg: float = 0.0
    mean_anomaly_deg: float = 0.0
    epoch_utc: datetime

    @field_validator("epoch_utc")
    @classmethod
    def _epoch(cls, v):
        return _utc(v)

    @model_validator(mode="after")
    def _perigee(self):
        perigee_km = self.a_km * (1.0 - self.e) - R_EARTH_M / 1e3
        if perigee_km < MIN_PERIGEE_KM:
            raise ValueError(f"orbit.elements: perigee altitude {perigee_km:.1f} km (a_km (1 - e) - R_earth) is below"
                             f" {MIN_PERIGEE_KM:g} km")
        return self


_ORBIT_KINDS = ("altitude_km", "tle", "elements")
_CIRCULAR_ONLY = ("inclination_deg", "raan_deg", "arg_latitude_deg")


class Orbit(_Section):
    """The reference orbit: one of ``altitude_km`` (circular, in the plane of ``inclination_deg``,
    ``raan_deg``, at argument of latitude ``arg_latitude_deg`` at t = 0; 500 km when none is given),
    ``tle`` (SGP4) or ``elements`` (two-body). ``start_utc`` is t = 0 of the simulation (default: the
    TLE's or the elements' epoch; :data:`DEFAULT_START_UTC` for the circular orbit)."""
    altitude_km: Annotated[float, Field(ge=100, le=100000)] | None = None
    tle: tuple[str, str] | None = None
    elements: Elements | None = None
    start_utc: datetime | None = None
    inclination_deg: Annotated[float, Field(ge=0, le=180)] | None = None
    raan_deg: float | None = None
    arg_latitude_deg: float | None = None
    dynamics: Literal["hcw", "free"] = "hcw"  # "free": no orbital terms (deep space; for tests)

    @model_validator(mode="before")
    @classmethod
    def _one_kind(cls, data):
        if not isinstance(data, Mapping):
            return data
        given = [k for k in _ORBIT_KINDS if data.get(k) is not None]
        if len(given) > 1:
            raise ValueError(f"orbit.{given[1]}: give one of orbit.altitude_km, orbit.tle, orbit.elements"
                             f" (orbit.{given[0]} is given too)")
        if not given:
            data = {**data, "altitude_km": 500.0}
        return data

    @field_validator("start_utc")
    @classmethod
    def _start(cls, v):
        return None if v is None else _utc(v)

    @field_validator("tle")
    @classmethod
    def _tle_lines(cls, v):
        if v is None:
            return v
        lines = tuple(line.rstrip() for line in v)
        for k, line in enumerate(lines):
            reason = _check_tle_line(k + 1, line)
            if reason:
                raise ValueError(f"orbit.tle[{k}]: {reason}")
        if lines[0][2:7] != lines[1][2:7]:
            raise ValueError(f"orbit.tle[1]: catalogue number {lines[1][2:7].strip()!r} differs from line 1's"
                             f" {lines[0][2:7].strip()!r}")
        return lines

    @model_validator(mode="after")
    def _orbit_checks(self):
        if self.altitude_km is None:
            for key in _CIRCULAR_ONLY:
                if getattr(self, key) is not None:
                    raise ValueError(f"orbit.{key}: only for the circular orbit of altitude_km (the"
                                     f" {'TLE gives' if self.kind == 'tle' else 'elements give'} the orbit's plane)")
        if self.tle is not None:
            sat = self.satrec
            if sat.error != 0:
                raise ValueError(f"orbit.tle: unparsable (SGP4 initialisation error {sat.error})")
            if not 0.0 <= sat.ecco < 1.0:
                raise ValueError(f"orbit.tle: eccentricity must be in [0, 1) (got {sat.ecco})")
            perigee_km = self.semi_major_axis_m * (1.0 - sat.ecco) / 1e3 - R_EARTH_M / 1e3
            if perigee_km < MIN_PERIGEE_KM:
                raise ValueError(f"orbit.tle: perigee altitude {perigee_km:.1f} km is below {MIN_PERIGEE_KM:g} km")
        if self.kind != "altitude_km" and self.start_utc is not None:
            days = abs((self.start_utc - self.epoch_utc).total_seconds()) / 86400.0
            if days > EPOCH_LIMIT_DAYS:
                whose = "TLE's" if self.kind == "tle" else "elements'"
                raise ValueError(f"orbit.start_utc: {days:.1f} days from the {whose} epoch"
                                 f" {self.epoch_utc.isoformat()}; SGP4 and two-body predictions are used within"
                                 f" {EPOCH_LIMIT_DAYS:g} days of the epoch")
        return self

    @property
    def kind(self) -> str:
        """Which orbit is given: "altitude_km", "tle" or "elements"."""
        return "tle" if self.tle is not None else "elements" if self.elements is not None else "altitude_km"

    @property
    def satrec(self):
        """The TLE's ``sgp4.api.Satrec`` (WGS72, as TLEs are made; a fresh one each call); None
        without a TLE."""
        if self.tle is None:
            return None
        from sgp4.api import WGS72, Satrec

        return Satrec.twoline2rv(self.tle[0], self.tle[1], WGS72)

    @property
    def epoch_utc(self) -> datetime:
        """The TLE's or the elements' epoch (UTC); the start for the circular orbit."""
        if self.tle is not None:
            from sgp4.conveniences import sat_epoch_datetime

            return _utc(sat_epoch_datetime(self.satrec))
        if self.elements is not None:
            return self.elements.epoch_utc
        return self.start_utc_or_default

    @property
    def start_utc_or_default(self) -> datetime:
        """t = 0 of the simulation (UTC): ``start_utc``, else the epoch (TLE, elements), else
        :data:`DEFAULT_START_UTC`."""
        if self.start_utc is not None:
            return self.start_utc
        return DEFAULT_START_UTC if self.kind == "altitude_km" else self.epoch_utc

    @property
    def inclination_rad(self) -> float:
        """The circular orbit's inclination (``inclination_deg``, default 51.6°)."""
        return math.radians(51.6 if self.inclination_deg is None else self.inclination_deg)

    @property
    def semi_major_axis_m(self) -> float:
        """a: R_EARTH_M + altitude (circular); ``elements.a_km``; for a TLE (μ/n²)^(1/3) of its SGP4
        mean motion n (Satrec.no_kozai), so that the HCW mean motion is the TLE's."""
        if self.tle is not None:
            n = self.satrec.no_kozai / 60.0
            return float((MU_EARTH_M3_S2 / n**2) ** (1.0 / 3.0))
        if self.elements is not None:
            return self.elements.a_km * 1e3
        return R_EARTH_M + self.altitude_km * 1e3

    @property
    def altitude_m(self) -> float:
        """a − R_EARTH_M: the circular altitude, or that of the orbit's semi-major axis."""
        return self.semi_major_axis_m - R_EARTH_M

    @property
    def mean_motion_rad_s(self) -> float:
        """n of HCW; zero when ``dynamics = "free"``."""
        return mean_motion_rad_s(self.altitude_m) if self.dynamics == "hcw" else 0.0

    @property
    def orbital_speed_m_s(self) -> float:
        return orbital_speed_m_s(self.altitude_m)


class Tether(_Section):
    material: Literal["technora", "dyneema", "kevlar", "custom"] = "technora"
    youngs_modulus_pa: Pos | None = None
    density_kg_m3: Pos | None = None
    damping_ratio: NonNeg | None = None
    strength_pa: Pos | None = None
    poisson_ratio: Annotated[float, Field(ge=0, lt=0.5)] | None = None
    diameter_m: Pos = 1e-3
    topology: Literal["x", "star", "line", "none", "payload"] = "x"
    nodes: Annotated[int, Field(ge=1)] | None = 121
    arm_length_m: Pos = 2.0
    # element damping: "paper" eq. 3, d = 2ξ√(m_e k) (fixed per element: the viscosity grows with
    # the element length); "material" the Kelvin-Voigt viscosity η, d = ηA/l (the same at any mesh),
    # η = viscosity_pa_s or, unset, eq. 3's at the paper's element (see element_damping_n_s_m)
    damping_model: Literal["paper", "material"] = "paper"
    viscosity_pa_s: NonNeg | None = None
    # an element whose tension exceeds its breaking load breaks; false: the line never breaks (the
    # paper's model). Each element's load is strength × area times a factor drawn once (sim.seed)
    # from a normal distribution of this relative spread, clipped at ±3σ: a real cord fails at
    # its weakest point, and a line of identical elements would fail everywhere at once
    breakage: bool = True
    strength_scatter: Annotated[float, Field(ge=0, le=0.2)] = 0.05

    @model_validator(mode="after")
    def _custom_needs_values(self):
        if self.material == "custom":
            for key in ("youngs_modulus_pa", "density_kg_m3", "damping_ratio", "strength_pa", "poisson_ratio"):
                if getattr(self, key) is None:
                    raise ValueError(f"tether.{key}: required with material 'custom'")
        if self.viscosity_pa_s is not None and self.damping_model != "material":
            raise ValueError("tether.viscosity_pa_s: only with damping_model 'material' (eq. 3 has no viscosity)")
        return self

    def _value(self, key: str) -> float:
        v = getattr(self, key)
        return float(v) if v is not None else float(getattr(_materials.MATERIALS[self.material], key))

    E_pa = property(lambda self: self._value("youngs_modulus_pa"))
    rho_kg_m3 = property(lambda self: self._value("density_kg_m3"))
    xi = property(lambda self: self._value("damping_ratio"))
    strength = property(lambda self: self._value("strength_pa"))
    nu = property(lambda self: self._value("poisson_ratio"))

    @property
    def area_m2(self) -> float:
        return math.pi * self.diameter_m**2 / 4.0

    @property
    def breaking_load_n(self) -> float:
        return self.strength * self.area_m2

    @property
    def viscosity(self) -> float:
        """η (Pa s) of the material form: ``viscosity_pa_s``, else eq. 3's at the paper's element
        length l_p = 2 m / 30 (§4: 30 elements an arm): η = 2ξ l_p √(ρE), so that both forms give
        the same d on the paper's mesh."""
        if self.viscosity_pa_s is not None:
            return float(self.viscosity_pa_s)
        return 2.0 * self.xi * _materials.PAPER_ELEMENT_LENGTH_M * math.sqrt(self.rho_kg_m3 * self.E_pa)

    @property
    def retardation_s(self) -> float:
        """τ = η/E (s) of the material form, d = τ k for every element; 0 under eq. 3."""
        return self.viscosity / self.E_pa if self.damping_model == "material" else 0.0

    @property
    def damping_law(self) -> tuple:
        """What the element damping depends on (cache keys of the models that use it)."""
        return (self.damping_model, self.xi, self.viscosity if self.damping_model == "material" else None)

    def element_damping_n_s_m(self, length_m):
        """Damping coefficient d (N s/m) of an element of rest length ``length_m`` (an array: each;
        inf: a stowed element) in the Kelvin-Voigt tension T = k (L − l) + d L̇ of eq. 1, k = EA/l.
        "paper": eq. 3, d = 2ξ√(m_e k) with m_e = ρAl, i.e. 2ξA√(ρE) whatever l. "material":
        σ = Eε + ηε̇ over the element, d = ηA/l = (η/E) k (the kernels' d = τ k of
        :attr:`retardation_s` for an element whose rest length a reel changes)."""
        A = self.area_m2
        if self.damping_model == "paper":
            return np.full(np.shape(length_m), 2.0 * self.xi * A * math.sqrt(self.rho_kg_m3 * self.E_pa))[()]
        return self.viscosity * A / np.asarray(length_m, float)


class Robots(_Section):
    count: Annotated[int, Field(ge=1, le=64)] = 4
    mass_kg: Pos = 3.0
    radius_m: Pos = 0.1
    max_thrust_n: Pos = 1.0
    material: Literal["aluminium", "cfrp", "steel"] = "aluminium"
    grip: bool = True
    grip_max_speed_m_s: Pos = 3.0
    grip_strength_n: Pos = 200.0
    grip_stiffness_n_m: Pos = 2.0e3
    grip_damping_ratio: NonNeg = 0.7
    grip_retry_s: NonNeg = 0.2  # after letting go, a gripper may close again after this long
    # a robot that stays in contact slower than grip_max_speed_m_s this long grips too (it came to
    # rest on the surface after a faster landing); a bounce passes through low speed far quicker
    grip_settle_s: Pos = 0.05
    # "held": an attitude controller keeps the robot from turning (a contact's torque goes to its
    # wheels); "free": a solid sphere that rolls under friction
    attitude: Literal["held", "free"] = "held"
    # the shell's drag (tetheropt.aero): c_d (unset: aero.drag_coefficient) and area (unset: the
    # sphere's cross-section π r²)
    drag_coefficient: NonNeg | None = None
    drag_area_m2: NonNeg | None = None
    retroreflectors: bool = False  # laser ranging stations can range to the robots
    # a gripping robot rolls its anchor over the target's surface at up to this speed (Command.roll_to)
    roll_speed_m_s: Pos = 0.1


class Target(_Section):
    shape: Literal["box", "polyhedron", "none"] = "box"
    size_m: Pos | tuple[Pos, Pos, Pos] = 1.15
    vertices_m: list[Vec3] | None = None
    mass_kg: Pos = 200.0
    material: Literal["aluminium", "cfrp", "steel"] = "aluminium"
    angular_velocity_deg_s: Vec3 = (0.0, 0.0, 0.0)
    attitude_quat: tuple[float, float, float, float] = (1.0, 0.0, 0.0, 0.0)
    # edges and corners rounded with this radius (contact only; 0 = sharp): real panels and frames
    # are not knife-edged, and a rounded edge gives a contact normal that turns smoothly
    edge_radius_m: NonNeg = 0.0
    position_m: Vec3 = (0.0, 0.0, 0.0)
    velocity_m_s: Vec3 = (0.0, 0.0, 0.0)
    # drag at the centre of mass, no aerodynamic torque (tetheropt.aero): c_d (unset:
    # aero.drag_coefficient) and area (unset: the mean projected area of the convex shape over all
    # orientations, its surface area / 4 by Cauchy's formula; 1.98 m² for the 1.15 m cube)
    drag_coefficient: NonNeg | None = None
    drag_area_m2: NonNeg | None = None
    retroreflectors: bool = False  # laser ranging stations can range to the target

    @model_validator(mode="after")
    def _shape_keys(self):
        if self.shape == "polyhedron" and self.vertices_m is None:
            raise ValueError("target.vertices_m: required with shape 'polyhedron'")
        if self.shape != "polyhedron" and self.vertices_m is not None:
            raise ValueError(f"target.vertices_m: only used with shape 'polyhedron' (shape is {self.shape!r})")
        q = np.asarray(self.attitude_quat)
        if not np.isclose(np.linalg.norm(q), 1.0, atol=1e-6):
            raise ValueError(f"target.attitude_quat: must be a unit quaternion (norm {np.linalg.norm(q):.6g})")
        return self

    @property
    def angular_velocity_rad_s(self) -> np.ndarray:
        return np.deg2rad(np.asarray(self.angular_velocity_deg_s, float))

    @cached_property
    def polyhedron(self):
        """The target's :class:`~tetheropt.geometry.ConvexPolyhedron` in body axes (None for 'none')."""
        from .geometry import ConvexPolyhedron, box

        if self.shape == "none":
            return None
        if self.shape == "box":
            return box(self.size_m)
        return ConvexPolyhedron(np.asarray(self.vertices_m, float), path="target.vertices_m")


class Contact(_Section):
    stiffness: Pos | Literal["hertz"] = 500.0  # K of eq. 4, N/m^n
    exponent: Annotated[float, Field(ge=1.0, le=2.0)] = 1.5
    restitution: Annotated[float, Field(gt=0, le=1)] = 0.5
    damping_model: Literal["lankarani-nikravesh", "flores", "calibrated"] = "lankarani-nikravesh"
    min_impact_speed_m_s: Pos = 1e-3  # clamp of the remembered ^(-)δ̇ of eq. 8 away from zero
    segments: bool = True  # tether segments (capsules) collide, not only the nodes
    self_contact: bool = True  # non-adjacent tether elements cannot pass through each other (tetheropt.sim.self_contact)


class Friction(_Section):
    static: NonNeg = 0.7
    dynamic: NonNeg = 0.5
    stribeck_velocity_m_s: Pos = 1e-3
    exponent: Pos = 2.0
    slope_s_m: Pos = 1e4

    @model_validator(mode="after")
    def _order(self):
        if self.dynamic > self.static:
            raise ValueError(f"friction.dynamic: must not exceed friction.static = {self.static} (got {self.dynamic})")
        return self


class Aero(_Section):
    drag_coefficient: NonNeg = 2.2
    density_kg_m3: NonNeg | Literal["auto"] = "auto"
    # multi-rate: drag is re-evaluated every this long and held in between (0 = every step)
    update_interval_s: NonNeg = 1e-4
    # the tether's law (tetheropt.aero): "cross-flow" −¼ρc_d dL |w⊥| w⊥ per half element, or
    # "paper" (eq. 10) −¼ρc_d dL |w| w⊥
    tether_drag_law: Literal["cross-flow", "paper"] = "cross-flow"


class Initial(_Section):
    position_m: Vec3 = (0.0, -3.0, 0.0)
    velocity_m_s: Vec3 = (0.0, 15.0, 0.0)
    normal: Vec3 = (0.0, 1.0, 0.0)
    yaw_deg: float = 0.0

    @field_validator("normal")
    @classmethod
    def _nonzero(cls, v):
        if np.linalg.norm(v) < 1e-9:
            raise ValueError("must be a non-zero vector")
        return v


class Sim(_Section):
    dt_s: Pos = 5e-6
    duration_s: Pos = 3.0
    output_rate_hz: Pos = 200.0
    control_rate_hz: Pos = 50.0
    seed: Annotated[int, Field(ge=0)] = 0
    energy_growth_limit: Pos = 10.0  # runaway: total energy above this × (initial + work in) diverges
    # "fast": far from the target the tether is integrated by an L-stable implicit step of
    # milliseconds (tetheropt.sim.free_flight), handed over to the explicit dt_s step before any
    # contact is possible; "full": the explicit step throughout
    free_flight: Literal["fast", "full"] = "fast"
    # the largest free-flight step: the switching test's hand-over tension error grows as h², 1 % near
    # 1.25 ms (docs/free_flight.md: the step measured at 1-5 ms)
    free_flight_step_s: Pos = 1e-3

    @model_validator(mode="after")
    def _rates(self):
        if self.output_rate_hz * self.dt_s > 1.0:
            raise ValueError(f"sim.output_rate_hz: output interval shorter than dt_s ({self.dt_s})")
        if self.control_rate_hz * self.dt_s > 1.0:
            raise ValueError(f"sim.control_rate_hz: control interval shorter than dt_s ({self.dt_s})")
        return self


Direction = Union[Literal["+x", "-x", "+y", "-y", "+z", "-z", "face"], Vec3]


class Approach(_Section):
    """Approach planning: from a deployment point to the capture plane."""
    start_position_m: Vec3 = (0.0, -1000.0, 0.0)
    start_velocity_m_s: Vec3 = (0.0, 0.0, 0.0)
    duration_s: Pos | tuple[Pos, Pos] = 600.0
    intervals: Annotated[int, Field(ge=2, le=5000)] = 100
    standoff_m: Pos = 3.0
    capture_speed_m_s: Pos = 15.0
    direction: Direction = "+y"
    objective: Literal["energy", "fuel", "time"] = "energy"
    keep_out_radius_m: NonNeg = 2.5
    taut_tolerance: Annotated[float, Field(ge=0, lt=1)] = 0.02
    # Taut phase: during the last ``taut_phase_s`` of the approach ("all": the whole approach;
    # rounded up to whole shooting intervals; 0: none) the planner holds the 'x' rigid and open
    # (each robot at its rest corner from the robots' centroid, so each arm at its length L) with
    # every arm carrying ``arm_tension_n``: each robot feels −T û (û from the hub to the robot), so
    # the plan thrusts outward to hold the net open while it accelerates. A slack quasi-static arm
    # pulls nothing, and the real, nearly massless tether's hub then trails behind the robots.
    # Defaults for the 1 mm Technora 'x' of 2 m arms (μ = ρA = 1.09e-3 kg/m, arm mass m_a = 2.2 g):
    # - tension: a massless hub held by 4 arms of tension T against the arms' inertial load μa
    #   (uniform, the robots' acceleration a) trails by δ = m_a a L / (2T); at the largest
    #   acceleration 1 N thrusters give 3 kg robots (0.33 m/s²) T = 0.1 N keeps δ ≈ 7 mm (measured
    #   in the simulator, 400 m / 60 s at the thrust bound: hub lag ≤ 1 cm). The tether's damping
    #   loads are smaller still: the arm's axial damping 2ξ√(m_e k)/30 ≈ 0.09 N·s/m at the cm/s of a
    #   settling arm gives ~1 mN; aero drag at 500 km is ~1e-7 N per arm. 0.1 N is 10 % of a 1 N
    #   thruster's bound.
    # - phase: the slowest arm mode is the transverse fundamental of an arm fixed at the robot and
    #   free at the near-massless hub, ω = (π/2L)√(T/μ) = 7.5 rad/s at 0.1 N (the axial robot-on-arm
    #   mode, √(EA/(L m)) ≈ 57 rad/s, is faster); with ξ = 0.3 it settles to 2 % in 4/(ξω) ≈ 1.8 s:
    #   a taut arm follows the robots within seconds. But a final phase (tried: 10 s of 60 s) comes
    #   too late: during the slack part any acceleration lets the hub trail until the arms are taut
    #   in a cone (1.2 m behind, pulling the open-loop robots inwards to 1.5 m), and taking that up
    #   is a snap (hub whipping ±1 m, ~1 kN), not a 2 s settle: miss_shape 1.22 m against 1.61 m
    #   without the phase, 0.01 m with the whole approach taut. Hence "all": the tether is straight at
    #   rest at the start and the only transient is the 2 s settle as the robots start to accelerate.
    taut_phase_s: NonNeg | Literal["all"] = "all"
    arm_tension_n: NonNeg = 0.1
    # Thrust headroom: the plan may use at most this fraction of robots.max_thrust_n (on each
    # robot's thrust norm), leaving the rest to a tracker (the MPC's inner polytope guarantees
    # 80.7 % of the ball; disturbances need more). 1.0: the whole bound.
    thrust_fraction: Annotated[float, Field(gt=0, le=1)] = 1.0
    # Start the approach when its capture (the arrival and the capture window, sim.duration_s)
    # falls inside a pass of a station that tracks the target, at least pass_margin_s after its
    # rise and before its set (the robots hold at the start point until then): the plan's
    # start_utc (tetheropt.plan.capture_pass)
    capture_in_pass: bool = False
    pass_margin_s: NonNeg = 60.0

    @model_validator(mode="after")
    def _consistent(self):
        shortest = self.duration_s[0] if isinstance(self.duration_s, tuple) else self.duration_s
        if self.taut_phase_s != "all" and self.taut_phase_s > shortest:
            raise ValueError(f"approach.taut_phase_s: must not exceed the approach's (shortest) duration"
                             f" {shortest} s (got {self.taut_phase_s})")
        if isinstance(self.duration_s, tuple) and self.duration_s[0] >= self.duration_s[1]:
            raise ValueError(f"approach.duration_s: [min, max] needs min < max (got {list(self.duration_s)})")
        if self.objective == "time" and not isinstance(self.duration_s, tuple):
            raise ValueError("approach.objective: 'time' needs a free final time, duration_s = [min, max]")
        if self.keep_out_radius_m >= self.standoff_m:
            raise ValueError(f"approach.keep_out_radius_m: must be smaller than approach.standoff_m = {self.standoff_m}"
                             f" (got {self.keep_out_radius_m}): the arrival point would be inside it")
        if not isinstance(self.direction, str) and np.linalg.norm(self.direction) < 1e-9:
            raise ValueError("approach.direction: must be a non-zero vector")
        if self.direction == "face" and isinstance(self.duration_s, tuple):
            raise ValueError("approach.direction: 'face' is predicted at the arrival time and needs a fixed"
                             " duration_s (got a free final time)")
        if np.linalg.norm(self.start_position_m) <= self.keep_out_radius_m:
            raise ValueError(f"approach.start_position_m: starts inside the keep-out sphere"
                             f" (radius {self.keep_out_radius_m} m)")
        return self


class Reels(_Section):
    """A reel in each robot at the end of its arm (paper §5: "the tethers may be rolled up").

    The motor reels in or pays out at a commanded rate up to ``max_rate_m_s`` and cannot reel in
    against more than ``max_tension_n`` (it stalls and holds); a slip clutch pays out whenever the
    tension would exceed ``clutch_tension_n``, dissipating T·Δl. ``stored_length_m`` of spare
    tether is on each reel; no arm is reeled shorter than ``min_length_m``; the motor's rate
    changes by at most ``max_accel_m_s2``. ``enabled = "auto"``: the reels are used when
    ``capture.mode`` is "active" (a passive capture keeps them locked out of the model)."""
    enabled: bool | Literal["auto"] = "auto"
    max_rate_m_s: Pos = 0.5
    max_tension_n: Pos = 150.0
    clutch_tension_n: Pos = 400.0
    stored_length_m: NonNeg = 2.0
    min_length_m: Pos = 0.3
    # the motor changes its rate by at most this much per second (a reel is not a velocity source:
    # a step in rate would snap the tether with the drum's inertia infinite)
    max_accel_m_s2: Pos = 5.0


class Capture(_Section):
    """What the robots do once the net meets the target (``tetheropt.capture``).

    "passive": nothing (the paper's bola: tether, contact and grippers only). "active": the
    capture controller flies every run (see ``tetheropt.capture.CaptureController``)."""
    mode: Literal["passive", "active"] = "passive"
    contact_tension_n: Pos = 20.0  # a reel tension above this, or a touch, is the impact
    pass_clutch_n: Pos = 40.0  # clutch setting while the robots fly on past the target
    pass_time_s: NonNeg = 0.06  # how long after the impact
    brake_clutch_n: Pos = 200.0  # clutch setting that then brakes them, absorbing the impact (at most)
    # "energy": each robot's clutch set to stop it within brake_store_share of its stored tether
    brake: Literal["energy", "fixed"] = "fixed"
    brake_store_share: Annotated[float, Field(gt=0, le=1)] = 0.7
    settle_s: Pos = 0.06  # an arm that paid out nothing for this long has stopped its robot
    cinch_rate_m_s: Pos = 0.5  # reel-in rate that then pulls the robot onto the surface
    dock_speed_m_s: Pos = 2.0  # grippers armed only below this speed over the surface
    hold_clutch_n: Pos = 100.0  # clutch setting of a gripping robot: its grip never carries more
    hold_tension_n: NonNeg = 20.0  # a gripping robot reels in while its arm carries less than this
    # how a stopped robot reaches the surface: "reel" (its reel pulls it in at cinch_rate_m_s) or
    # "thrust" (it flies onto the nearest point of the surface, tetheropt.capture.dock, and again
    # when its grip tears)
    dock: Literal["reel", "thrust"] = "reel"
    dock_omega_rad_s: Pos = 1.0  # "thrust": the PD law's natural frequency (critically damped)
    dock_press_m: NonNeg = 0.03  # its goal lies this far inside the surface (so that the robot touches)
    dock_arrest_m: Pos = 0.3  # its clutch stops a swing that pulls the arm taut within this much tether
    dock_slack_tension_n: NonNeg = 5.0  # its reel takes up slack while the arm carries less than this
    dock_min_arm_m: NonNeg = 1.5  # ... down to this arm length
    # "thrust": a gripping robot thrusts against the target's turn (so that the others can dock,
    # and the held target comes to rest), at full thrust down to this surface speed at its grip,
    # proportionally below it (0: off)
    despin_speed_m_s: NonNeg = 0.0

    @model_validator(mode="after")
    def _order(self):
        if self.pass_clutch_n > self.brake_clutch_n:
            raise ValueError(f"capture.pass_clutch_n: must not exceed capture.brake_clutch_n = {self.brake_clutch_n}"
                             f" (got {self.pass_clutch_n})")
        return self


class Disturbances(_Section):
    """Thruster, navigation and initial-state errors (tracking, tetheropt.nav)."""
    initial_position_sigma_m: NonNeg = 0.0
    initial_velocity_sigma_m_s: NonNeg = 0.0
    thrust_noise_sigma: NonNeg = 0.0
    thrust_bias: NonNeg = 0.0
    thrust_misalignment_deg: NonNeg = 0.0
    nav_position_sigma_m: NonNeg = 0.0
    nav_velocity_sigma_m_s: NonNeg = 0.0
    seed: Annotated[int, Field(ge=0)] = 0


class Station(_Section):
    """A ground station (WGS84 geodetic position) that measures what it ``tracks`` above
    ``min_elevation_deg``: "radar" range, azimuth/elevation and range rate; "optical" azimuth and
    elevation; "laser" range (to retroreflectors). Measurements every 1/``rate_hz`` s, delivered
    ``latency_s`` late, with Gaussian errors of the sigmas and constant biases."""
    name: Annotated[str, Field(min_length=1)]
    latitude_deg: Annotated[float, Field(ge=-90, le=90)]
    longitude_deg: Annotated[float, Field(ge=-180, le=360)]
    altitude_m: Annotated[float, Field(ge=-500, le=10000)] = 0.0
    min_elevation_deg: Annotated[float, Field(ge=0, lt=90)] = 10.0
    kind: Literal["radar", "optical", "laser"] = "radar"
    range_sigma_m: Pos = 10.0
    angle_sigma_arcsec: Pos = 300.0
    range_rate_sigma_m_s: Pos = 0.05
    range_bias_m: float = 0.0
    angle_bias_arcsec: float = 0.0
    rate_hz: Pos = 1.0
    latency_s: NonNeg = 0.0
    tracks: Annotated[tuple[Literal["target", "robots"], ...], Field(min_length=1)] = ("target",)


class Navigation(_Section):
    """Where the controller's state estimate comes from. "truth": the simulator's state; "noise":
    the Gaussian errors of ``[disturbances]`` (white, or first-order Gauss-Markov of time constant
    ``noise_correlation_s`` > 0); "ground": a filter of the stations' measurements; "ground+relative":
    also an onboard relative sensor robot -> target (range and bearing within
    ``relative_max_range_m``). Priors are per axis, 1σ."""
    source: Literal["truth", "noise", "ground", "ground+relative"] = "noise"
    noise_correlation_s: NonNeg = 0.0
    relative_range_sigma_m: Pos = 0.01
    relative_angle_sigma_arcsec: Pos = 36.0
    relative_max_range_m: Pos = 500.0
    relative_rate_hz: Pos = 10.0
    target_prior_position_sigma_m: Pos = 1000.0
    target_prior_velocity_sigma_m_s: Pos = 1.0
    robot_prior_position_sigma_m: Pos = 10.0
    robot_prior_velocity_sigma_m_s: Pos = 0.01
    # white acceleration the filter allows every object (density, m/s² per √Hz): the target's
    # drag and everything else its model leaves out (differential drag at 500 km: ~1e-7 m/s²)
    process_noise_m_s2_rthz: NonNeg = 1e-6
    # the robots' accelerometers (delta-v over each control interval; density, m/s² per √Hz; a
    # tactical-grade unit is ~5 µg/√Hz): the filter propagates each robot with what it measures,
    # tether pull and thrust alike
    accelerometer_noise_m_s2_rthz: NonNeg = 5e-5
    # "ground": before t = 0 the stations track the target this long from the TLE-grade prior
    # (tetheropt.nav.ground.prior_arc); the flight starts from that estimate
    prior_arc_s: NonNeg = 21600.0


SURFACE_TOLERANCE_M = 0.01  # a grip, roll or goal point farther than this from the target's surface is refused


def check_surface_points(problem, key: str, points) -> None:
    """One point per robot (body frame, about the target's centre of mass), each on the target's
    surface within ``SURFACE_TOLERANCE_M``; else a ``ProblemError`` naming ``key`` (and the point)."""
    R, poly = problem.robots.count, problem.target.polyhedron
    pts = np.asarray(points, float).reshape(-1, 3)
    if len(pts) != R:
        raise ProblemError(key, f"one point per robot: {R} expected (got {len(pts)})")
    d, _ = poly.signed_distance(pts + poly.centroid)
    for k, dk in enumerate(np.atleast_1d(d)):
        if abs(dk) > SURFACE_TOLERANCE_M:
            raise ProblemError(f"{key}[{k}]", f"{pts[k].tolist()} m is {dk:+.3g} m off the target's surface"
                                              f" (at most {SURFACE_TOLERANCE_M} m)")


class Servicing(_Section):
    """The servicing scenario (paper §5, ``tetheropt.capture.servicing``): the network docked on
    the target at ``dock_points_m`` (``start = "docked"``), or wherever the active capture of
    ``[initial]`` docked it after ``capture_s`` (``start = "capture"``), crawls, one robot at a
    time, to ``crawl_goals_m``; then one robot is torn off by a pull and recovers; with
    ``placement``, the robots then crawl to that problem's ``payload.grip_points_m`` and place its
    payload. Points are on the target's surface, body frame, one per robot."""
    start: Literal["docked", "capture"] = "docked"
    capture_s: Pos = 25.0  # "capture": how long the capture flies before the crawl is planned
    dock_points_m: list[Vec3] | None = None  # "docked": where each robot grips
    hub_point_m: Vec3 | None = None  # the junction's surface point when docked (unset: over the grips' mean)
    crawl_goals_m: list[Vec3]
    min_anchored: Annotated[int, Field(ge=0)] | None = None  # robots gripped and still while one moves (unset: all others)
    slip_robot: Annotated[int, Field(ge=0)] = 0
    slip_pull_n: Pos | None = None  # the pull that tears it off (unset: twice robots.grip_strength_n)
    slip_pull_s: Pos = 0.05  # for this long, away from the surface
    settle_s: NonNeg = 0.5  # between the phases
    # then a placement: a problem (shipped name or path) with a [payload] and payload.grip_points_m,
    # flown with this problem's robots, target, contact, friction, orbit and aero; the robots crawl
    # to those grip points, take the payload there and place it (unset: no placement)
    placement: str | None = None


# the sections a servicing's placement problem takes from the servicing problem (Problem.placement_problem)
PLACEMENT_SHARED = ("robots", "target", "contact", "friction", "orbit", "aero")


class Payload(_Section):
    """A rigid box held by the robots' tethers (paper §5: "the rolling up of the tethers enables
    fine level position control of a larger object"); ``tetheropt.sim.payload``, docs/servicing.md.

    Poses are in the target's body frame. The payload's own frame has its centre at the box's
    centre and its edges along its axes; its bottom face (−z) is the face set on the target. The
    goal is a marked spot on the target's surface (``goal_point_m``) and a yaw about that face's
    normal: the bottom face's centre on the spot, −z along the face's inward normal. Each robot's
    arm ends at an attachment point of the payload (payload frame; default, for 4 robots: on the
    four edges along z, ``attach_height`` of the height above the bottom face)."""
    enabled: bool = False
    mass_kg: Pos = 10.0
    size_m: tuple[Pos, Pos, Pos] = (0.4, 0.3, 0.2)
    material: Literal["aluminium", "cfrp", "steel"] = "aluminium"
    corner_radius_m: Pos = 0.002  # the corners' rounding: their contact spheres
    # initial pose, target body frame: the centre (unset: 2 cm above the goal) and the attitude
    # payload -> target body, scalar first (unset: the goal's)
    position_m: Vec3 | None = None
    attitude_quat: tuple[float, float, float, float] | None = None
    goal_point_m: Vec3 = (0.0, -0.575, 0.0)
    goal_yaw_deg: float = 0.0
    attachments_m: list[Vec3] | None = None
    attach_height: Annotated[float, Field(gt=0, le=1)] = 0.55
    # the placement's bounds: the largest acceleration it may demand of the payload, the least
    # tension that keeps an arm taut, the margin below min(stall, grip strength, breaking load)
    max_accel_m_s2: Pos = 0.1
    min_tension_n: Pos = 0.2
    tension_margin: Annotated[float, Field(ge=1)] = 1.5
    # the placement scenario (tetheropt.capture.run_placement): where each robot grips the target
    # (body frame, on its surface) and the arms' pretension at the start
    grip_points_m: list[Vec3] | None = None
    start_tension_n: NonNeg = 1.0

    @model_validator(mode="after")
    def _payload_checks(self):
        if self.attitude_quat is not None:
            q = np.asarray(self.attitude_quat)
            if not np.isclose(np.linalg.norm(q), 1.0, atol=1e-6):
                raise ValueError(f"payload.attitude_quat: must be a unit quaternion (norm {np.linalg.norm(q):.6g})")
        if self.attachments_m is not None:
            half = 0.5 * np.asarray(self.size_m)
            for k, a in enumerate(self.attachments_m):
                a = np.abs(np.asarray(a, float))
                if np.any(a > half + 1e-9) or not np.any(np.isclose(a, half, atol=1e-9)):
                    raise ValueError(f"payload.attachments_m[{k}]: {list(self.attachments_m[k])} m is not on the"
                                     f" payload's surface (half sizes {half.tolist()} m)")
        return self


class Problem(_Section):
    """A validated, frozen problem. Sections mirror the TOML file; SI throughout (unit-named keys
    keep their file units and offer SI properties)."""
    name: str = "unnamed"
    description: str = ""
    orbit: Orbit = Orbit()
    tether: Tether = Tether()
    robots: Robots = Robots()
    target: Target = Target()
    contact: Contact = Contact()
    friction: Friction = Friction()
    aero: Aero = Aero()
    initial: Initial = Initial()
    sim: Sim = Sim()
    reels: Reels = Reels()
    capture: Capture = Capture()
    approach: Approach | None = None
    disturbances: Disturbances | None = None
    stations: list[Station] = []
    navigation: Navigation = Navigation()
    servicing: Servicing | None = None
    payload: Payload = Payload()

    @model_validator(mode="after")
    def _stations(self):
        names = {}
        for k, s in enumerate(self.stations):
            if s.name in names:
                raise ValueError(f"stations[{k}].name: duplicate station name {s.name!r}"
                                 f" (also stations[{names[s.name]}])")
            names[s.name] = k
            if s.kind == "laser":
                for what, section in (("robots", self.robots), ("target", self.target)):
                    if what in s.tracks and not section.retroreflectors:
                        raise ValueError(f"stations[{k}].tracks: laser ranging of the {what} needs retroreflectors"
                                         f" ({what}.retroreflectors is false)")
        if self.navigation.source in ("ground", "ground+relative") and not self.stations:
            raise ValueError(f"navigation.source: {self.navigation.source!r} needs at least one [[stations]] entry")
        return self

    @model_validator(mode="after")
    def _cross_checks(self):
        # build the topology and geometry once here so that bad combinations fail at load time
        _ = self.topology
        _ = self.target.polyhedron
        r = self.reels
        if r.enabled is True and self.tether.topology == "none":
            raise ValueError("reels.enabled: topology 'none' has no tether to reel (use 'x', 'star' or 'line')")
        if (self.approach is not None and self.approach.capture_in_pass
                and not any("target" in s.tracks for s in self.stations)):
            raise ValueError("approach.capture_in_pass: needs a station that tracks the target"
                             " ([[stations]] with \"target\" in tracks)")
        if self.capture.mode == "active" and self.tether.topology == "none":
            raise ValueError("capture.mode: 'active' pulls the robots in with their reels; topology 'none' has no tether")
        if r.enabled is False and self.capture.mode == "active":
            raise ValueError("capture.mode: 'active' needs the reels (reels.enabled is false)")
        if self.capture.mode == "active" and self.capture.hold_clutch_n >= self.robots.grip_strength_n:
            raise ValueError(f"capture.hold_clutch_n: must be below robots.grip_strength_n = {self.robots.grip_strength_n}"
                             f" so that an arm cannot tear its robot's grip off (got {self.capture.hold_clutch_n})")
        if self.servicing is not None:
            self._check_servicing()
        if self.payload.enabled or self.tether.topology == "payload":
            from .sim.payload import check_payload

            check_payload(self)
        if self.reels_on:
            if self.tether.topology == "none":
                raise ValueError("reels.enabled: topology 'none' has no tether to reel (use 'x', 'star' or 'line')")
            if self.tether.topology == "line" and (self.tether.nodes or 0) < 3:
                raise ValueError("reels.enabled: a 'line' needs at least 3 nodes so that each robot reels its own half")
            if r.clutch_tension_n >= self.tether.breaking_load_n:
                raise ValueError(f"reels.clutch_tension_n: must be below the tether's breaking load"
                                 f" {self.tether.breaking_load_n:.4g} N (got {r.clutch_tension_n})")
            arm = self.reel_arm_length_m
            if r.min_length_m >= arm:
                raise ValueError(f"reels.min_length_m: must be below the arm length {arm:.4g} m (got {r.min_length_m})")
        return self

    def _check_servicing(self):
        sv, R = self.servicing, self.robots.count
        poly = self.target.polyhedron
        if poly is None:
            raise ValueError("servicing: needs a target (target.shape is 'none')")
        if self.reels.enabled is not True:
            raise ValueError("reels.enabled: servicing needs the reels (set it to true)")
        if not self.robots.grip:
            raise ValueError("robots.grip: servicing needs the grippers")
        if sv.start == "docked":
            if sv.dock_points_m is None:
                raise ValueError("servicing.dock_points_m: needed to start docked (servicing.start = 'docked')")
            check_surface_points(self, "servicing.dock_points_m", sv.dock_points_m)
        elif self.capture.mode != "active":
            raise ValueError("servicing.start: 'capture' needs the active capture (set capture.mode = 'active')")
        check_surface_points(self, "servicing.crawl_goals_m", sv.crawl_goals_m)
        if sv.slip_robot >= R:
            raise ValueError(f"servicing.slip_robot: must be below robots.count = {R} (got {sv.slip_robot})")
        if sv.min_anchored is not None and sv.min_anchored > R - 1:
            raise ValueError(f"servicing.min_anchored: at most robots.count − 1 = {R - 1} while one robot moves"
                             f" (got {sv.min_anchored})")
        self.placement_problem()

    def placement_problem(self) -> Problem | None:
        """The problem of ``servicing.placement`` (None if unset) with this problem's
        ``PLACEMENT_SHARED`` sections: the robots that serviced the target place the payload on
        it, in the same orbit. Its file gives the tether, reels, payload and step; refused unless
        it has a payload with grip points."""
        name = None if self.servicing is None else self.servicing.placement
        if name is None:
            return None
        key = "servicing.placement"
        try:
            data = read_toml(resolve("problems", name), "problem file")
        except TetheroptError as exc:
            raise ProblemError(key, f"{name!r}: {exc}") from None
        if "servicing" in data:  # (it would be flown after a servicing of its own)
            raise ProblemError(key, f"{name!r} has a [servicing] section: a placement problem has none")
        try:
            placing = load_problem(data, {s: getattr(self, s).model_dump() for s in PLACEMENT_SHARED})
        except TetheroptError as exc:
            raise ProblemError(key, f"{name!r} with this problem's {', '.join(PLACEMENT_SHARED)}: {exc}") from None
        if not placing.payload.enabled or placing.payload.grip_points_m is None:
            raise ProblemError(key, f"{name!r} has no [payload] with payload.grip_points_m (where the robots take it)")
        return placing

    @property
    def reels_on(self) -> bool:
        """Whether the robots have reels in this run (``reels.enabled``, "auto": when active)."""
        e = self.reels.enabled
        return e is True or (e == "auto" and self.capture.mode == "active")

    @property
    def reel_arm_length_m(self) -> float:
        """The length each reel pays out from: the arm ('x', 'star'), half the line ('line')."""
        return self.tether.arm_length_m * (0.5 if self.tether.topology == "line" else 1.0)

    @cached_property
    def topology(self):
        from .topology import build_topology

        return build_topology(self.tether.topology, self.robots.count, self.tether.nodes,
                              self.tether.arm_length_m, math.radians(self.initial.yaw_deg))

    @property
    def air_density_kg_m3(self) -> float:
        d = self.aero.density_kg_m3
        return atmosphere_density_kg_m3(self.orbit.altitude_m) if d == "auto" else float(d)

    @property
    def robot_drag_cd_area_m2(self) -> float:
        """c_d A of a robot's shell, m² (``robots.drag_*``, module ``tetheropt.aero``)."""
        r = self.robots
        cd = self.aero.drag_coefficient if r.drag_coefficient is None else r.drag_coefficient
        return float(cd * (math.pi * r.radius_m**2 if r.drag_area_m2 is None else r.drag_area_m2))

    @property
    def target_drag_cd_area_m2(self) -> float:
        """c_d A of the target, m² (``target.drag_*``; 0 without a target)."""
        t = self.target
        poly = t.polyhedron
        if poly is None:
            return 0.0
        cd = self.aero.drag_coefficient if t.drag_coefficient is None else t.drag_coefficient
        if t.drag_area_m2 is not None:
            return float(cd * t.drag_area_m2)
        from scipy.spatial import ConvexHull

        return float(cd * ConvexHull(np.asarray(poly.vertices, float)).area / 4.0)

    def to_dict(self) -> dict:
        """The problem as plain data (what ``load_problem`` accepts), unit-named keys as in files."""
        return self.model_dump(mode="json", exclude_none=True)

    def with_overrides(self, overrides: Mapping[str, Any]) -> "Problem":
        return load_problem(self.to_dict(), overrides)


def format_validation_error(err: dict | ValidationError, error: type[ProblemError] = ProblemError,
                            prefix: str = "") -> ProblemError:
    """One pydantic validation error as ``error(key path, reason)``, the format of every input file
    (problems, studies, solver and MPC settings): ``tether.diameter_m: must be > 0 (got -0.001)``.
    ``err``: one entry of ``ValidationError.errors()``, or the ValidationError (its deepest entry);
    ``prefix``: the key path of the validated mapping in its file (``"mpc."``)."""
    if isinstance(err, ValidationError):
        err = max(err.errors(), key=lambda e: len(e["loc"]))
    path = prefix[:-1] if prefix.endswith(".") else prefix
    for part in err["loc"]:
        if isinstance(part, int):
            path += f"[{part}]"
        elif part.isidentifier():
            path += ("." if path else "") + part
    typ, ctx, got = err["type"], err.get("ctx", {}), err.get("input")
    if typ in ("extra_forbidden", "unexpected_keyword_argument"):
        return error(path, "unknown key")
    if typ == "finite_number":
        return error(path, f"must be finite (got {got!r})")
    ops = {"greater_than": ">", "greater_than_equal": ">=", "less_than": "<", "less_than_equal": "<="}
    if typ in ops:
        bound = next(iter(ctx.values()))
        return error(path, f"must be {ops[typ]} {bound} (got {got!r})")
    if typ == "literal_error":
        return error(path, f"must be one of {ctx.get('expected')} (got {got!r})")
    if typ == "value_error":
        cause = ctx.get("error")
        if isinstance(cause, error):
            return cause
        if isinstance(cause, ProblemError):
            return error(cause.path, cause.reason)
        msg = str(cause if cause is not None else err["msg"])
        head, sep, rest = msg.partition(": ")
        if sep and "." in head and " " not in head:  # the message names its own key path
            return error(head, rest)
        return error(path, msg)
    return error(path, f"{err['msg'].lower()} (got {got!r})")


def _model_fields(model) -> dict:
    """The fields of a pydantic model or pydantic dataclass."""
    return getattr(model, "model_fields", None) or getattr(model, "__pydantic_fields__", {})


def _known_keys(model) -> list[str]:
    return sorted(_model_fields(model))


def unknown_key_error(data: Mapping, model, prefix: str = "",
                      error: type[ProblemError] = ProblemError) -> ProblemError | None:
    """The first key of ``data`` (recursively, into sections that are models themselves) that
    ``model`` (a pydantic model or dataclass) does not have, as ``error("prefix.key", "unknown key
    (allowed here: …)")``; None when every key is known."""
    fields = _model_fields(model)
    for key, value in data.items():
        path = f"{prefix}{key}"
        if key not in fields:
            return error(path, f"unknown key (allowed here: {', '.join(_known_keys(model))})")
        ann = fields[key].annotation
        sub = next((a for a in getattr(ann, "__args__", (ann,)) if isinstance(a, type) and issubclass(a, BaseModel)), None)
        if sub is not None and isinstance(value, Mapping):
            e = unknown_key_error(value, sub, path + ".", error)
            if e is not None:
                return e
        if sub is not None and typing.get_origin(ann) is list and isinstance(value, (list, tuple)):
            for k, item in enumerate(value):  # a list of sections: stations[0].key
                e = unknown_key_error(item, sub, f"{path}[{k}].", error) if isinstance(item, Mapping) else None
                if e is not None:
                    return e
    return None


def apply_overrides(data: dict, overrides: Mapping[str, Any] | None) -> dict:
    """Return a copy of ``data`` with dotted keys set (``{"target.mass_kg": 300}``)."""
    out = copy.deepcopy(dict(data))
    for dotted, value in (overrides or {}).items():
        keys = str(dotted).split(".")
        node = out
        for depth, k in enumerate(keys[:-1]):
            nxt = node.get(k)
            if nxt is None:
                nxt = node[k] = {}
            elif not isinstance(nxt, dict):
                raise ProblemError(".".join(keys[: depth + 1]), f"is a value, not a section: cannot set {dotted}")
            node = nxt
        node[keys[-1]] = value
    return out


def read_toml(path: str | Path, what: str = "file", error: type[ProblemError] = ProblemError) -> dict:
    """Parse a TOML file; a missing or malformed file raises ``error`` naming it (one line)."""
    path = Path(path)
    if not path.is_file():
        raise error("", f"{what} not found: {path}")
    try:
        return tomllib.loads(path.read_text())
    except tomllib.TOMLDecodeError as exc:
        raise error("", f"{path}: not valid TOML: {exc}") from None


def load_problem(source: str | Path | Mapping, overrides: Mapping[str, Any] | None = None) -> Problem:
    """Load, override and validate a problem (a TOML path, a shipped name such as ``"paper_capture"``,
    or a mapping) -> frozen :class:`Problem`.

    Raises :class:`ProblemError` naming the key path and the reason.
    """
    data = dict(source) if isinstance(source, Mapping) else read_toml(resolve("problems", source), "problem file")
    data = apply_overrides(data, overrides)
    unknown = unknown_key_error(data, Problem)
    if unknown is not None:
        raise unknown
    try:
        return Problem.model_validate(data)
    except ValidationError as exc:
        raise format_validation_error(exc) from None
