"""Case expansion of a study: dotted problem keys (``a.b``, ``a.b[i]``, zipped grid axes), the
cases (every grid point × every draw × every repeat, each problem resolved and validated) and
their storage keys, and :class:`Study`, the loaded study with its cases."""

from __future__ import annotations

import hashlib
import itertools
import json
import re
from collections.abc import Mapping
from dataclasses import dataclass, field

import numpy as np

from ..errors import ProblemError
from ..problem import Problem, load_problem, unknown_key_error
from .schema import StudyError, StudyFile

__all__ = ["Case", "Study", "case_key", "set_key", "axis_keys", "problem_key_check", "unset_key", "make_cases",
           "format_value"]

_INDEXED = re.compile(r"^(?P<key>[A-Za-z_][\w.]*?)\[(?P<index>\d+)\]$")
# a key inside the tables of a list of tables: "stations[*].latency_s" (each), "stations[0].kind"
_IN_TABLES = re.compile(r"^(?P<key>[A-Za-z_][\w.]*?)\[(?P<index>\d+|\*)\]\.(?P<rest>[A-Za-z_][\w.]*)$")


def _set_in_tables(data: dict, m: re.Match, value) -> dict:
    base, index, rest = m.group("key"), m.group("index"), m.group("rest")
    node = data
    for depth, p in enumerate(base.split(".")):
        if not isinstance(node, Mapping) or p not in node:
            raise ProblemError(".".join(base.split(".")[: depth + 1]), "unknown key, or a list of tables not set yet")
        node = node[p]
    if not isinstance(node, (list, tuple)) or not all(isinstance(t, Mapping) for t in node):
        raise ProblemError(base, "is not a list of tables")
    tables = [dict(t) for t in node]
    which = range(len(tables)) if index == "*" else [int(index)]
    for i in which:
        if i >= len(tables):
            raise ProblemError(base, f"has {len(tables)} tables: index [{i}] is out of range")
        from ..problem import apply_overrides

        tables[i] = apply_overrides(tables[i], {rest: value})
    from ..problem import apply_overrides

    return apply_overrides(data, {base: tables})


def set_key(data: dict, key: str, value) -> dict:
    """Set dotted ``key`` in a copy of the problem mapping ``data``: ``a.b``; ``a.b[i]``, one element
    of a vector; ``a[i].b`` or ``a[*].b``, a key of one or of every table of a list of tables
    (``stations[*].latency_s``)."""
    t = _IN_TABLES.match(key)
    if t is not None:
        return _set_in_tables(data, t, value)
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


def problem_key_check(key: str) -> ProblemError | None:
    """An unknown problem key in ``key`` (without building a problem)."""
    t = _IN_TABLES.match(key)
    if t is not None:  # a key of the tables of a list: checked against the list's table model
        nested: dict = {}
        node = nested
        parts = t.group("key").split(".")
        for p in parts[:-1]:
            node = node.setdefault(p, {})
        inner: dict = {}
        leaf = inner
        rest = t.group("rest").split(".")
        for p in rest[:-1]:
            leaf = leaf.setdefault(p, {})
        leaf[rest[-1]] = 0
        node[parts[-1]] = [inner]
        return unknown_key_error(nested, Problem)
    m = _INDEXED.match(key)
    base = m.group("key") if m else key
    parts = base.split(".")
    nested: dict = {}
    node = nested
    for p in parts[:-1]:
        node = node.setdefault(p, {})
    node[parts[-1]] = 0
    return unknown_key_error(nested, Problem)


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


def unset_key(data: dict, key: str) -> None:
    node = data
    parts = key.split(".")
    for p in parts[:-1]:
        node = node.get(p) if isinstance(node, dict) else None
        if node is None:
            return
    if isinstance(node, dict):
        node.pop(parts[-1], None)


def make_cases(study: Study, base: dict, grid: dict, draws: dict, n_draws: int, repeats: int) -> list[Case]:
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
                    shown = ", ".join(f"{k} = {format_value(v)}" for k, v in params.items())
                    raise StudyError(where, f"case {len(cases)} ({shown}): {exc}") from None
                cases.append(Case(index=len(cases), params=params, grid_index=gi, draw=d if n_draws else 0,
                                  repeat=r, problem=resolved,
                                  key=case_key(resolved, spec.pipeline, study.solver)))
    return cases


def format_value(v) -> str:
    """A parameter value as case lists and errors show it (floats to 6 significant digits; a list
    of named tables, such as ``stations``, by its names)."""
    if isinstance(v, float):
        return f"{v:.6g}"
    if isinstance(v, (list, tuple)) and v and all(isinstance(t, Mapping) and "name" in t for t in v):
        return "+".join(str(t["name"]) for t in v)
    return json.dumps(v) if not isinstance(v, str) else v
