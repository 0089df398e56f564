"""The schema of a study file (:mod:`tetheropt.study.spec` describes the format): pydantic
models of its sections and the distributions, the flattening of dotted keys, and the checks that
name the study key of an invalid entry in one line."""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Annotated, Any, Literal, Union

import numpy as np
from pydantic import BaseModel, ConfigDict, Field, ValidationError, model_validator

from ..errors import ProblemError
from ..problem import format_validation_error, unknown_key_error

__all__ = ["PIPELINES", "StudyError", "Uniform", "LogUniform", "Normal", "Distribution", "Range", "GridValues",
           "Metrics", "Keep", "Scale", "StudyFile", "flatten_sections", "validate_schema", "check_metrics"]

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


def flatten_sections(raw: Mapping) -> dict:
    raw = dict(raw)
    for sec, leaf in (("set", lambda v: False), ("grid", _is_grid_leaf), ("distributions", _is_dist_leaf),
                      ("labels", lambda v: False)):
        if isinstance(raw.get(sec), Mapping):
            raw[sec] = _flatten(raw[sec], leaf=leaf)
    if isinstance(raw.get("scale"), Mapping):
        raw["scale"] = {name: flatten_sections(s) if isinstance(s, Mapping) else s for name, s in raw["scale"].items()}
    return raw


def validate_schema(raw: dict) -> StudyFile:
    unknown = unknown_key_error({k: v for k, v in raw.items() if k != "scale"}, StudyFile)
    if unknown is not None:
        raise StudyError(unknown.path, unknown.reason)
    for name, sc in (raw.get("scale") or {}).items():
        if isinstance(sc, Mapping):
            e = unknown_key_error(sc, Scale, f"scale.{name}.")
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
    e = format_validation_error({**err, "loc": ()})
    return StudyError(path, e.reason)


def check_metrics(spec: StudyFile) -> None:
    """Every metric the study tabulates, plots, keeps or counts as success is one its pipeline gives."""
    from .pipelines import known_metrics

    known = known_metrics(spec.pipeline)
    if known is None:
        return
    m = spec.metrics
    rank_by = [spec.keep.rank_by] if spec.keep.rank_by else []
    for sec, names in (("metrics.table", m.table), ("metrics.plot", m.plot), ("metrics.heatmap", m.heatmap),
                       ("metrics.success", [m.success]), ("keep.rank_by", rank_by)):
        for n in names:
            if n not in known:
                raise StudyError(sec, f"unknown metric {n!r} for pipeline '{spec.pipeline}'"
                                      f" (known: {', '.join(sorted(known))})")
