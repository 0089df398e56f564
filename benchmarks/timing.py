"""What the planner benchmarks share: the shipped problems, the calls recorded to give casadi.Opti
the same NLP, plain Opti constraints, interleaved repeats with their medians, the results file.

Used by ``benchmarks/plan_approach.py`` and ``benchmarks/plan_reel_in.py`` (run as scripts, so
that this folder is on ``sys.path``).
"""

from __future__ import annotations

import json
import os
import platform
import statistics
import time
from contextlib import contextmanager
from pathlib import Path

import casadi as ca
import numpy as np

ROOT = Path(__file__).resolve().parents[1]


def problem_file(name: str) -> Path:
    """The shipped problem file ``problems/<name>.toml`` of this source tree (any working folder)."""
    return ROOT / "problems" / f"{name}.toml"


@contextmanager
def record_calls(cls, *methods):
    """While active, every call of ``cls.<method>(obj, **kw)`` is recorded as ``(obj, kw)`` (the
    keyword arrays copied) in ``calls[method]`` and then made as usual; yields ``calls``."""
    calls = {m: [] for m in methods}
    orig = {m: getattr(cls, m) for m in methods}

    def recorder(m):
        def call(obj, **kw):
            calls[m].append((obj, {k: (None if v is None else np.array(v, float)) for k, v in kw.items()}))
            return orig[m](obj, **kw)
        return call

    for m in methods:
        setattr(cls, m, recorder(m))
    try:
        yield calls
    finally:
        for m in methods:
            setattr(cls, m, orig[m])


def subject(o: ca.Opti, g, lb, ub) -> None:
    """Plain constraints lb <= g <= ub, row kinds split as one writes them by hand."""
    lb, ub = np.asarray(lb, float), np.asarray(ub, float)
    eq = np.where(lb == ub)[0]
    lo = np.where((lb != ub) & np.isfinite(lb) & ~np.isfinite(ub))[0]
    up = np.where((lb != ub) & ~np.isfinite(lb) & np.isfinite(ub))[0]
    both = np.where((lb != ub) & np.isfinite(lb) & np.isfinite(ub))[0]
    for idx, kind in ((eq, "eq"), (lo, "lo"), (up, "up"), (both, "both")):
        if len(idx) == 0:
            continue
        gi = g[idx.tolist()]
        if kind == "eq":
            o.subject_to(gi == lb[idx])
        elif kind == "lo":
            o.subject_to(gi >= lb[idx])
        elif kind == "up":
            o.subject_to(gi <= ub[idx])
        else:
            o.subject_to(o.bounded(lb[idx], gi, ub[idx]))


def median_row(runs: list[dict]) -> dict:
    """Per key, the median over ``runs`` of a number (not a bool), else the first run's value."""
    res = {}
    for k in runs[0]:
        vals = [r.get(k) for r in runs]
        ok = all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in vals)
        res[k] = statistics.median(vals) if ok else vals[0]
    return res


def interleaved(repeat: int, ours, opti) -> tuple[dict, dict, float]:
    """``repeat`` runs of ``ours()`` (returning ``(row, ref)``), each followed by ``opti(ref)`` (the
    same NLP, under the same load): ``(ours' medians, Opti's medians, wall s of the case)``."""
    t_case = time.perf_counter()
    ours_runs, opti_runs = [], []
    for _ in range(repeat):
        row, ref = ours()
        ours_runs.append(row)
        opti_runs.append(opti(ref))
    return median_row(ours_runs), median_row(opti_runs), time.perf_counter() - t_case


def write_results(out: str | Path, rows: list[dict], repeat: int, load_before) -> Path:
    """The rows so far with the run's context (repeats, load, CPU count, platform, CasADi, date)."""
    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps({"rows": rows, "repeat": repeat, "load_before": load_before,
                               "cpu_count": os.cpu_count(), "machine": platform.platform(),
                               "processor": platform.processor(), "casadi": ca.__version__,
                               "date": time.strftime("%Y-%m-%d %H:%M")}, indent=2, default=str))
    return out


__all__ = ["ROOT", "interleaved", "median_row", "problem_file", "record_calls", "subject", "write_results"]
