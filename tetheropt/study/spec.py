"""Study files (``studies/*.toml``): schema, loading, case generation and early validation.

A study file says which problem to start from, which pipeline runs each case, which problem keys
vary (a full grid and/or Monte-Carlo draws), and what to tabulate, plot and keep::

    name = "capture-envelope"
    description = "..."
    problem = "paper_capture"          # a path (relative to the study file) or a shipped problem name
    pipeline = "simulate"              # "simulate" | "plan+simulate" | "plan+track"
    solver = "ipopt_fast"              # plan pipelines: a solvers/*.toml name or path (optional)
    seed = 0                           # seeds the Monte-Carlo draws (and the repeat seeds)
    draws = 8                          # Monte-Carlo samples (needs [distributions])
    repeats = 1                        # each case repeated with repeat_seed_key set to a new seed
    repeat_seed_key = "disturbances.seed"

    unset = ["tether.youngs_modulus_pa"]   # base-problem keys removed (back to their defaults)

    [set]                              # fixed overrides of the base problem, for every case
    "tether.nodes" = 61

    [grid]                             # full factorial; values: a list, or {start, stop, num[, log]}
    "initial.velocity_m_s[1]" = {start = 5.0, stop = 25.0, num = 5}
    "target.angular_velocity_deg_s[0]" = [0.0, 5.0, 10.0]
    "robots.count, tether.nodes" = [[3, 46], [4, 61], [5, 76]]   # zipped: keys that vary together

    [distributions]                    # Monte-Carlo; one table a key
    "target.mass_kg" = {dist = "uniform", low = 100.0, high = 300.0}
    "tether.diameter_m" = {dist = "log-uniform", low = 5e-4, high = 2e-3}
    "initial.yaw_deg" = {dist = "normal", mean = 0.0, std = 5.0}   # optional low/high: truncated

    [labels]                           # optional axis labels for the report
    "initial.velocity_m_s[1]" = "approach speed (m/s)"

    [metrics]
    table = ["captured", "capture_time_s", "tension_margin", "max_penetration_m"]
    plot = ["capture_time_s", "tension_margin", "max_penetration_m"]     # curves against each parameter
    heatmap = ["captured", "capture_time_s", "tension_margin"]           # over the first two grid axes
    success = "captured"               # a boolean metric: heat maps of success, the success boundary

    [keep]                             # trajectories kept (and drawn in the report) for these cases
    rank_by = "tension_margin"         # best / worst by this metric (default: the first plot metric)
    higher_is_better = true            # default: known per metric (lower capture time is better, ...)
    best = 1
    worst = 1
    boundary = 2                       # cases nearest the success boundary
    cases = []                         # explicit case numbers

    [scale.full]                       # `--scale full`: the full version; any of set, grid,
    grid."initial.velocity_m_s[1]" = {start = 5.0, stop = 25.0, num = 21}   # distributions, draws, repeats

Dotted keys name problem keys (``tether.diameter_m``); ``key[i]`` sets element ``i`` of a vector
key (``initial.velocity_m_s[1]``: the along-track speed). A grid axis named ``"a, b"`` sets keys
``a`` and ``b`` together from each value ``[va, vb]`` (one axis of the grid, one table column a key;
plots use the first key). Keys may be written quoted
(``"tether.nodes" = 61``) or as TOML dotted keys (``tether.nodes = 61``): both mean the same.

Cases: every grid point × every draw × every repeat, numbered in that order (grid slowest). The
same ``draws`` Monte-Carlo samples are used at every grid point (common random numbers), so grid
points are compared on the same disturbances. Every case's problem is resolved and validated when
the study is loaded, before anything runs: unknown keys, an empty grid, bad distribution bounds
and invalid values are :class:`StudyError` (a :class:`~tetheropt.errors.ProblemError`) naming the
study key, in one line.
"""

from __future__ import annotations

import hashlib
import itertools
import json
import math
import re
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Annotated, Any, Literal, Union

import numpy as np
from pydantic import BaseModel, ConfigDict, Field, ValidationError, model_validator

from ..errors import ProblemError
from ..problem import Problem, _fmt_error, _unknown_key_error, load_problem, read_toml
from ..resources import resolve

PIPELINES = ("simulate", "plan+simulate", "plan+track")


class StudyError(ProblemError):
    """An invalid study: names the study key (``grid.tether.nodez``) and the reason, in one line."""


class _Section(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True)


class Uniform(_Section):
    dist: Literal["uniform"]
    low: float
    high: float

    @model_validator(mode="after")
    def _bounds(self):
        if not (math.isfinite(self.low) and math.isfinite(self.high)) or self.high <= self.low:
            raise ValueError(f"needs finite low < high (got low = {self.low}, high = {self.high})")
        return self

    def sample(self, rng: np.random.Generator, n: int) -> np.ndarray:
        return rng.uniform(self.low, self.high, n)


class LogUniform(_Section):
    dist: Literal["log-uniform"]
    low: float
    high: float

    @model_validator(mode="after")
    def _bounds(self):
        if not (self.low > 0 and math.isfinite(self.high) and self.high > self.low):
            raise ValueError(f"needs 0 < low < high (got low = {self.low}, high = {self.high})")
        return self

    def sample(self, rng: np.random.Generator, n: int) -> np.ndarray:
        return np.exp(rng.uniform(math.log(self.low), math.log(self.high), n))


class Normal(_Section):
    dist: Literal["normal"]
    mean: float
    std: float
    low: float | None = None   # optional truncation: samples outside [low, high] are drawn again
    high: float | None = None

    @model_validator(mode="after")
    def _bounds(self):
        if not (math.isfinite(self.mean) and self.std > 0 and math.isfinite(self.std)):
            raise ValueError(f"needs a finite mean and std > 0 (got mean = {self.mean}, std = {self.std})")
        lo = -math.inf if self.low is None else self.low
        hi = math.inf if self.high is None else self.high
        if hi <= lo:
            raise ValueError(f"needs low < high (got low = {self.low}, high = {self.high})")
        # truncation so tight that rejection would practically never finish
        from math import erf, sqrt

        cdf = lambda x: 0.5 * (1 + erf((x - self.mean) / (self.std * sqrt(2))))  # noqa: E731
        if cdf(hi) - cdf(lo) < 1e-6:
            raise ValueError(f"[low, high] = [{self.low}, {self.high}] holds almost none of the distribution")
        return self

    def sample(self, rng: np.random.Generator, n: int) -> np.ndarray:
        out = rng.normal(self.mean, self.std, n)
        lo = -np.inf if self.low is None else self.low
        hi = np.inf if self.high is None else self.high
        bad = (out < lo) | (out > hi)
        while bad.any():
            out[bad] = rng.normal(self.mean, self.std, int(bad.sum()))
            bad = (out < lo) | (out > hi)
        return out


Distribution = Annotated[Union[Uniform, LogUniform, Normal], Field(discriminator="dist")]


class Range(_Section):
    start: float
    stop: float
    num: Annotated[int, Field(ge=1)]
    log: bool = False

    @model_validator(mode="after")
    def _bounds(self):
        if self.log and not (self.start > 0 and self.stop > 0):
            raise ValueError(f"a log range needs start, stop > 0 (got {self.start}, {self.stop})")
        return self

    def values(self) -> list[float]:
        if self.log:
            v = np.geomspace(self.start, self.stop, self.num)
        else:
            v = np.linspace(self.start, self.stop, self.num)
        return [float(x) for x in v]


GridValues = Union[Range, list[Any]]


class Metrics(_Section):
    table: list[str] = ["captured", "capture_time_s", "enclosure", "tension_margin", "max_penetration_m"]
    plot: list[str] = ["capture_time_s", "tension_margin", "max_penetration_m"]
    heatmap: list[str] = ["captured", "capture_time_s", "tension_margin", "max_penetration_m"]
    success: str = "captured"


class Keep(_Section):
    rank_by: str | None = None
    higher_is_better: bool | None = None   # None: known per metric (capture time, penetration: lower is better)
    best: Annotated[int, Field(ge=0)] = 1
    worst: Annotated[int, Field(ge=0)] = 1
    boundary: Annotated[int, Field(ge=0)] = 2
    cases: list[Annotated[int, Field(ge=0)]] = []


class Scale(_Section):
    description: str = ""
    set: dict[str, Any] = {}
    grid: dict[str, GridValues] = {}
    distributions: dict[str, Distribution] = {}
    draws: Annotated[int, Field(ge=0)] | None = None
    repeats: Annotated[int, Field(ge=1)] | None = None


class StudyFile(_Section):
    """The schema of a study file (module docstring); dotted keys already flattened."""
    name: str
    description: str = ""
    problem: str
    pipeline: Literal["simulate", "plan+simulate", "plan+track"] = "simulate"
    solver: str | None = None
    seed: Annotated[int, Field(ge=0)] = 0
    draws: Annotated[int, Field(ge=0)] = 0
    repeats: Annotated[int, Field(ge=1)] = 1
    repeat_seed_key: str = "sim.seed"
    unset: list[str] = []
    set: dict[str, Any] = {}
    grid: dict[str, GridValues] = {}
    distributions: dict[str, Distribution] = {}
    labels: dict[str, str] = {}
    metrics: Metrics = Metrics()
    keep: Keep = Keep()
    scale: dict[str, Scale] = {}


# --- dotted keys ---------------------------------------------------------------------------------
_INDEXED = re.compile(r"^(?P<key>[A-Za-z_][\w.]*?)\[(?P<index>\d+)\]$")


def _flatten(data: Mapping, prefix: str = "", leaf=lambda v: False) -> dict:
    """``{"tether": {"nodes": 61}}`` -> ``{"tether.nodes": 61}``; stops at values ``leaf`` accepts."""
    out = {}
    for k, v in data.items():
        key = f"{prefix}{k}"
        if isinstance(v, Mapping) and not leaf(v):
            out.update(_flatten(v, key + ".", leaf))
        else:
            out[key] = v
    return out


def _is_grid_leaf(v) -> bool:
    return isinstance(v, Mapping) and ("start" in v or "stop" in v or "num" in v)


def _is_dist_leaf(v) -> bool:
    return isinstance(v, Mapping) and "dist" in v


def _flatten_sections(raw: Mapping) -> dict:
    raw = dict(raw)
    for sec, leaf in (("set", lambda v: False), ("grid", _is_grid_leaf), ("distributions", _is_dist_leaf),
                      ("labels", lambda v: False)):
        if isinstance(raw.get(sec), Mapping):
            raw[sec] = _flatten(raw[sec], leaf=leaf)
    if isinstance(raw.get("scale"), Mapping):
        raw["scale"] = {name: _flatten_sections(s) if isinstance(s, Mapping) else s for name, s in raw["scale"].items()}
    return raw


def set_key(data: dict, key: str, value) -> dict:
    """Set dotted ``key`` (``a.b`` or ``a.b[i]``) in a copy of the problem mapping ``data``."""
    m = _INDEXED.match(key)
    if m is None:
        from ..problem import apply_overrides

        return apply_overrides(data, {key: value})
    base, index = m.group("key"), int(m.group("index"))
    node = data
    parts = base.split(".")
    for depth, p in enumerate(parts):
        if not isinstance(node, Mapping) or p not in node:
            where = ".".join(parts[: depth + 1])
            raise ProblemError(where, "unknown key, or a key without a value to index (set the whole vector)")
        node = node[p]
    if not isinstance(node, (list, tuple)):
        raise ProblemError(base, f"is not a vector: cannot set {key}")
    if index >= len(node):
        raise ProblemError(base, f"has {len(node)} elements: index [{index}] is out of range")
    vec = list(node)
    vec[index] = value
    from ..problem import apply_overrides

    return apply_overrides(data, {base: vec})


def axis_keys(axis: str) -> list[str]:
    """The problem keys of a grid axis: ``"a, b"`` -> ``["a", "b"]``, ``"a"`` -> ``["a"]``."""
    return [k.strip() for k in axis.split(",")]


def _problem_key_check(key: str) -> ProblemError | None:
    """An unknown problem key in ``key`` (without building a problem)."""
    m = _INDEXED.match(key)
    base = m.group("key") if m else key
    parts = base.split(".")
    nested: dict = {}
    node = nested
    for p in parts[:-1]:
        node = node.setdefault(p, {})
    node[parts[-1]] = 0
    return _unknown_key_error(nested, Problem)


# --- resolution ----------------------------------------------------------------------------------
def resolve_problem_path(name: str, base_dir: Path | None = None) -> Path:
    """A study's ``problem``: a path (relative to the study file, then to the working folder) or a shipped name."""
    return resolve("problems", name, base_dir, error=StudyError, key="problem")


def resolve_solver(name: str | None, base_dir: Path | None = None) -> dict | None:
    if name is None:
        return None
    c = resolve("solvers", name, base_dir, error=StudyError, key="solver")
    data = read_toml(c, "solver file", StudyError)
    from ..plan.solver import load_solver

    try:
        load_solver(data)
    except ProblemError as exc:
        raise StudyError(f"solver ({c.name}): {exc.path}", exc.reason) from None
    return data


@dataclass(frozen=True)
class Case:
    """One case of a study: its number, parameters (study key -> value) and resolved problem."""
    index: int
    params: dict
    grid_index: tuple
    draw: int
    repeat: int
    problem: dict          # the resolved, validated problem as plain data (Problem.to_dict())
    key: str               # hash of (problem, pipeline, solver, tetheropt version)


def case_key(problem: dict, pipeline: str, solver: dict | None) -> str:
    """The storage key of a case: SHA-256 of its resolved problem, pipeline, solver and tetheropt version."""
    from .. import __version__

    blob = json.dumps({"problem": problem, "pipeline": pipeline, "solver": solver, "tetheropt": __version__},
                      sort_keys=True, separators=(",", ":"), default=str)
    return hashlib.sha256(blob.encode()).hexdigest()[:20]


@dataclass
class Study:
    """A loaded, validated study: the file's content plus every case, resolved."""
    spec: StudyFile
    source: str                       # the study file (or "<mapping>")
    scale: str | None
    base_problem: dict                # base problem with [set] applied, resolved
    solver: dict | None
    grid: dict[str, list]             # grid axis -> values (a zipped axis "a, b": values [va, vb])
    draws: dict[str, list]            # study key -> the `draws` samples
    distributions: dict = field(default_factory=dict)   # study key -> Uniform | LogUniform | Normal
    cases: list[Case] = field(default_factory=list)

    @property
    def name(self) -> str:
        return self.spec.name

    @property
    def pipeline(self) -> str:
        return self.spec.pipeline

    @property
    def parameters(self) -> list[str]:
        """Varied study keys: grid keys then Monte-Carlo keys (table columns, in this order)."""
        return [k for axis in self.grid for k in axis_keys(axis)] + list(self.draws)

    def label(self, key: str) -> str:
        return self.spec.labels.get(key, key)

    def unique_cases(self) -> list[Case]:
        """One case a key (cases whose resolved problems coincide run once)."""
        seen, out = set(), []
        for c in self.cases:
            if c.key not in seen:
                seen.add(c.key)
                out.append(c)
        return out

    def describe(self) -> dict:
        """Plain-data summary written to ``study.json`` in the study folder (the report reads it)."""
        return {
            "name": self.name, "description": self.spec.description, "source": self.source, "scale": self.scale,
            "pipeline": self.pipeline, "seed": self.spec.seed, "repeats": self.spec.repeats,
            "repeat_seed_key": self.spec.repeat_seed_key,
            "grid": self.grid, "grid_keys": {a: axis_keys(a) for a in self.grid}, "unset": list(self.spec.unset),
            "distributions": {k: v.model_dump() for k, v in self.distributions.items()},
            "draws": self.spec.draws, "set": self.spec.set, "labels": dict(self.spec.labels),
            "metrics": self.spec.metrics.model_dump(), "keep": self.spec.keep.model_dump(),
            "parameters": self.parameters, "cases": len(self.cases), "unique_cases": len(self.unique_cases()),
            "base_problem": self.base_problem, "solver": self.solver,
        }


def _read(source) -> tuple[dict, str, Path | None]:
    if isinstance(source, Mapping):
        return dict(source), "<mapping>", None
    path = resolve("studies", source, error=StudyError)
    return read_toml(path, "study file", StudyError), str(path), path.parent


def _validate_schema(raw: dict) -> StudyFile:
    unknown = _unknown_key_error({k: v for k, v in raw.items() if k != "scale"}, StudyFile)
    if unknown is not None:
        raise StudyError(unknown.path, unknown.reason)
    for name, sc in (raw.get("scale") or {}).items():
        if isinstance(sc, Mapping):
            e = _unknown_key_error(sc, Scale, f"scale.{name}.")
            if e is not None:
                raise StudyError(e.path, e.reason)
    grids = [("grid", raw.get("grid"))] + [(f"scale.{n}.grid", sc.get("grid")) for n, sc in
                                           (raw.get("scale") or {}).items() if isinstance(sc, Mapping)]
    for sec, grid in grids:
        for key, vals in (grid or {}).items() if isinstance(grid, Mapping) else ():
            if isinstance(vals, Mapping):
                try:
                    Range.model_validate(vals)
                except ValidationError as exc:
                    raise _schema_error(exc, f"{sec}.{key}") from None
            elif not isinstance(vals, list):
                raise StudyError(f"{sec}.{key}", f"must be a list of values or a table {{start, stop, num[, log]}}"
                                                 f" (got {vals!r})")
    try:
        return StudyFile.model_validate(raw)
    except ValidationError as exc:
        raise _schema_error(exc) from None


_TAGS = {"uniform", "log-uniform", "normal", "Range", "list[any]"}


def _schema_error(exc: ValidationError, prefix: str = "") -> StudyError:
    """One line naming the study key; dict keys (problem keys, with dots) are kept whole."""
    err = max(exc.errors(), key=lambda e: len(e["loc"]))
    loc = [str(p) for p in err["loc"] if not isinstance(p, int)]
    if not prefix and len(loc) >= 2 and loc[0] in ("grid", "distributions", "set", "labels", "scale"):
        head, rest = loc[:2], loc[2:]
        if loc[0] == "scale" and len(loc) >= 4 and loc[2] in ("grid", "distributions", "set"):
            head, rest = loc[:4], loc[4:]
        path = ".".join(head)
    else:
        path, rest = prefix, loc
    rest = [p for p in rest if p not in _TAGS and "[" not in p and p.isidentifier()]
    path = ".".join([x for x in [path] + rest if x])
    if err["type"] == "union_tag_invalid":
        return StudyError(path + ".dist", f"must be one of 'uniform', 'log-uniform', 'normal'"
                                          f" (got {err.get('ctx', {}).get('tag')!r})")
    if err["type"] == "union_tag_not_found":
        return StudyError(path, "needs dist = 'uniform' | 'log-uniform' | 'normal'")
    e = _fmt_error({**err, "loc": ()})
    return StudyError(path, e.reason)


def _pipeline_available(pipeline: str) -> None:
    if pipeline == "plan+track":
        try:
            from ..mpc import Tracker  # noqa: F401
        except ImportError as exc:
            raise StudyError("pipeline", f"'plan+track' needs the MPC tracker (tetheropt.mpc.Tracker),"
                                         f" which is not available here ({exc})") from None


def load_study(source, scale: str | None = None, overrides: Mapping[str, Any] | None = None) -> Study:
    """Load and validate a study (TOML path, shipped name or mapping) and resolve every case.

    ``scale``: the name of a ``[scale.NAME]`` table merged over the file (e.g. ``"full"``).
    ``overrides``: extra ``[set]`` entries (dotted problem keys), as from ``--set``.
    Raises :class:`StudyError` (one line, naming the study key) before anything runs.
    """
    raw, where, base_dir = _read(source)
    spec = _validate_schema(_flatten_sections(raw))
    eff_set = dict(spec.set)
    grid_spec = dict(spec.grid)
    dists = dict(spec.distributions)
    draws_n, repeats = spec.draws, spec.repeats
    if scale is not None:
        if scale not in spec.scale:
            raise StudyError("--scale", f"no [scale.{scale}] in {where} (has: {', '.join(spec.scale) or 'none'})")
        sc = spec.scale[scale]
        eff_set.update(sc.set)
        grid_spec.update(sc.grid)
        dists.update(sc.distributions)
        draws_n = sc.draws if sc.draws is not None else draws_n
        repeats = sc.repeats if sc.repeats is not None else repeats
    eff_set.update(overrides or {})

    _pipeline_available(spec.pipeline)

    # keys: known problem keys, no key both in the grid and drawn
    for sec, keys in (("unset", spec.unset), ("set", eff_set), ("grid", grid_spec), ("distributions", dists)):
        for axis in keys:
            for key in axis_keys(axis) if sec == "grid" else [axis]:
                e = _problem_key_check(key)
                if e is not None:
                    raise StudyError(f"{sec}.{axis}", f"unknown problem key {e.path} ({e.reason})")
    both = {k for a in grid_spec for k in axis_keys(a)} & set(dists)
    if both:
        raise StudyError(f"distributions.{sorted(both)[0]}", "is also in [grid]: vary a key one way only")
    e = _problem_key_check(spec.repeat_seed_key)
    if e is not None and repeats > 1:
        raise StudyError("repeat_seed_key", f"unknown problem key {e.path} ({e.reason})")
    if dists and draws_n == 0:
        raise StudyError("draws", f"[distributions] has {len(dists)} keys but draws = 0: set draws = N")
    if draws_n and not dists:
        raise StudyError("draws", f"draws = {draws_n} but [distributions] is empty")
    for k in list(spec.labels):
        if k not in grid_spec and k not in dists and not any(k in axis_keys(a) for a in grid_spec):
            raise StudyError(f"labels.{k}", "labels a key that is neither in [grid] nor in [distributions]")

    grid: dict[str, list] = {}
    for key, vals in grid_spec.items():
        values = vals.values() if isinstance(vals, Range) else list(vals)
        if not values:
            raise StudyError(f"grid.{key}", "empty list of values: the grid would have no case")
        nk = len(axis_keys(key))
        if nk > 1:
            bad = next((v for v in values if not isinstance(v, list) or len(v) != nk), None)
            if bad is not None:
                raise StudyError(f"grid.{key}", f"a zipped axis of {nk} keys needs values of {nk} elements"
                                                f" (got {bad!r})")
        grid[key] = values

    rng = np.random.default_rng(spec.seed)
    draws = {key: [float(x) for x in d.sample(rng, draws_n)] for key, d in dists.items()}

    # base problem, then every case, resolved and validated now
    problem_path = resolve_problem_path(spec.problem, base_dir)
    try:
        base = load_problem(problem_path, {}).to_dict()
        for key in spec.unset:
            _unset(base, key)
        for key, value in eff_set.items():
            base = set_key(base, key, value)
        base = load_problem(base).to_dict()
    except ProblemError as exc:
        raise StudyError(f"set: {exc.path}" if exc.path else "problem", exc.reason) from None
    solver = resolve_solver(spec.solver, base_dir) if spec.pipeline != "simulate" else None
    if spec.pipeline != "simulate" and "approach" not in base:
        raise StudyError("problem", f"pipeline '{spec.pipeline}' plans an approach but {problem_path.name}"
                                    f" has no [approach] section")

    _check_metrics(spec)
    study = Study(spec=spec, source=where, scale=scale, base_problem=base, solver=solver, grid=grid, draws=draws,
                  distributions=dists)
    study.cases = _make_cases(study, base, grid, draws, draws_n, repeats)
    if not study.cases:
        raise StudyError("grid", "the study has no case")
    keep_max = max(spec.keep.cases, default=-1)
    if keep_max >= len(study.cases):
        raise StudyError("keep.cases", f"case {keep_max} does not exist (the study has {len(study.cases)} cases)")
    return study


def _unset(data: dict, key: str) -> None:
    node = data
    parts = key.split(".")
    for p in parts[:-1]:
        node = node.get(p) if isinstance(node, dict) else None
        if node is None:
            return
    if isinstance(node, dict):
        node.pop(parts[-1], None)


def _check_metrics(spec: StudyFile) -> None:
    from .pipelines import known_metrics

    known = known_metrics(spec.pipeline)
    if known is None:
        return
    m = spec.metrics
    for sec, names in (("metrics.table", m.table), ("metrics.plot", m.plot), ("metrics.heatmap", m.heatmap),
                       ("metrics.success", [m.success]), ("keep.rank_by", [spec.keep.rank_by] if spec.keep.rank_by else [])):
        for n in names:
            if n not in known:
                raise StudyError(sec, f"unknown metric {n!r} for pipeline '{spec.pipeline}'"
                                      f" (known: {', '.join(sorted(known))})")


def _make_cases(study: Study, base: dict, grid: dict, draws: dict, n_draws: int, repeats: int) -> list[Case]:
    spec = study.spec
    grid_keys = list(grid)
    draw_keys = list(draws)
    grid_points = list(itertools.product(*[range(len(grid[k])) for k in grid_keys])) if grid_keys else [()]
    draw_ids = range(max(n_draws, 1))
    seeds = np.random.default_rng([spec.seed, 1]).integers(0, 2**31 - 1, repeats) if repeats > 1 else [None]
    cases = []
    memo: dict[str, dict] = {}
    for gi in grid_points:
        for d in draw_ids:
            for r in range(repeats):
                params = {}
                for axis, i in zip(grid_keys, gi):
                    keys = axis_keys(axis)
                    params.update({keys[0]: grid[axis][i]} if len(keys) == 1 else dict(zip(keys, grid[axis][i])))
                if n_draws:
                    params.update({k: draws[k][d] for k in draw_keys})
                data = base
                section = {k: f"grid.{a}" for a in grid_keys for k in axis_keys(a)}
                section |= {k: f"distributions.{k}" for k in draw_keys}
                try:
                    for k, v in params.items():
                        data = set_key(data, k, v)
                    if repeats > 1:
                        data = set_key(data, spec.repeat_seed_key, int(seeds[r]))
                    blob = json.dumps(data, sort_keys=True, default=str)
                    if blob not in memo:
                        memo[blob] = load_problem(data).to_dict()
                    resolved = memo[blob]
                except ProblemError as exc:
                    key = next((k for k in params if exc.path and (k == exc.path or k.startswith(exc.path + "[")
                                                                  or exc.path.startswith(k))), None)
                    where = section[key] if key else "case"
                    shown = ", ".join(f"{k} = {_short(v)}" for k, v in params.items())
                    raise StudyError(where, f"case {len(cases)} ({shown}): {exc}") from None
                cases.append(Case(index=len(cases), params=params, grid_index=gi, draw=d if n_draws else 0,
                                  repeat=r, problem=resolved,
                                  key=case_key(resolved, spec.pipeline, study.solver)))
    return cases


def _short(v) -> str:
    if isinstance(v, float):
        return f"{v:.6g}"
    return json.dumps(v) if not isinstance(v, str) else v

