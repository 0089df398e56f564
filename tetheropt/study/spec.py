"""Study files (``studies/*.toml``): the format, and loading a study with early validation.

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

from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np

from ..errors import ProblemError
from ..problem import load_problem, read_toml
from ..resources import resolve
from .cases import Case, Study, axis_keys, case_key, make_cases, problem_key_check, set_key, unset_key
from .schema import (PIPELINES, Distribution, GridValues, Keep, LogUniform, Metrics, Normal, Range, Scale, StudyError,
                     StudyFile, Uniform, check_metrics, flatten_sections, validate_schema)

__all__ = ["Case", "Study", "StudyError", "StudyFile", "case_key", "load_study", "resolve_problem_path",
           "resolve_solver", "set_key", "axis_keys", "PIPELINES", "Distribution", "GridValues", "Keep",
           "LogUniform", "Metrics", "Normal", "Range", "Scale", "Uniform"]


def resolve_problem_path(name: str, base_dir: Path | None = None) -> Path:
    """A study's ``problem``: a path (relative to the study file, then to the working folder) or a shipped name."""
    return resolve("problems", name, base_dir, error=StudyError, key="problem")


def resolve_solver(name: str | None, base_dir: Path | None = None) -> dict | None:
    """A plan pipeline's ``solver``: the solver file's content (a path or a shipped name), validated;
    None when the study names none."""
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


def _read(source) -> tuple[dict, str, Path | None]:
    if isinstance(source, Mapping):
        return dict(source), "<mapping>", None
    path = resolve("studies", source, error=StudyError)
    return read_toml(path, "study file", StudyError), str(path), path.parent


def load_study(source, scale: str | None = None, overrides: Mapping[str, Any] | None = None) -> Study:
    """Load and validate a study (TOML path, shipped name or mapping) and resolve every case.

    ``scale``: the name of a ``[scale.NAME]`` table merged over the file (e.g. ``"full"``).
    ``overrides``: extra ``[set]`` entries (dotted problem keys), as from ``--set``.
    Raises :class:`StudyError` (one line, naming the study key) before anything runs.
    """
    raw, where, base_dir = _read(source)
    spec = validate_schema(flatten_sections(raw))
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

    # keys: known problem keys, no key both in the grid and drawn
    for sec, keys in (("unset", spec.unset), ("set", eff_set), ("grid", grid_spec), ("distributions", dists)):
        for axis in keys:
            for key in axis_keys(axis) if sec == "grid" else [axis]:
                e = problem_key_check(key)
                if e is not None:
                    raise StudyError(f"{sec}.{axis}", f"unknown problem key {e.path} ({e.reason})")
    both = {k for a in grid_spec for k in axis_keys(a)} & set(dists)
    if both:
        raise StudyError(f"distributions.{sorted(both)[0]}", "is also in [grid]: vary a key one way only")
    e = problem_key_check(spec.repeat_seed_key)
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
            unset_key(base, key)
        for key, value in eff_set.items():
            base = set_key(base, key, value)
        base = load_problem(base).to_dict()
    except ProblemError as exc:
        raise StudyError(f"set: {exc.path}" if exc.path else "problem", exc.reason) from None
    solver = resolve_solver(spec.solver, base_dir) if spec.pipeline != "simulate" else None
    if spec.pipeline != "simulate" and "approach" not in base:
        raise StudyError("problem", f"pipeline '{spec.pipeline}' plans an approach but {problem_path.name}"
                                    f" has no [approach] section")

    check_metrics(spec)
    study = Study(spec=spec, source=where, scale=scale, base_problem=base, solver=solver, grid=grid, draws=draws,
                  distributions=dists)
    study.cases = make_cases(study, base, grid, draws, draws_n, repeats)
    if not study.cases:
        raise StudyError("grid", "the study has no case")
    keep_max = max(spec.keep.cases, default=-1)
    if keep_max >= len(study.cases):
        raise StudyError("keep.cases", f"case {keep_max} does not exist (the study has {len(study.cases)} cases)")
    return study
