"""Which cases keep their trajectories (``[keep]`` of a study file).

- ``best`` / ``worst``: the cases with the highest / lowest ``rank_by`` (flipped when
  ``higher_is_better = false``), among the cases that ran (NaN values are not ranked);
- ``boundary``: cases on the success boundary: for each case, the distance (parameters scaled to
  [0, 1], log-scaled when they span more than a factor 20) to the nearest case of the other
  outcome of ``metrics.success``; the closest ones, taken alternately from the success and the
  failure side;
- ``cases``: named case numbers.
"""

from __future__ import annotations

import math

import numpy as np

from .table import StudyTable

LOWER_IS_BETTER = {"capture_time_s", "max_penetration_m", "max_tension_n", "peak_contact_force_n",
                   "peak_robot_contact_force_n", "peak_tether_contact_force_n",
                   "relative_speed_m_s", "target_final_speed_m_s", "target_final_spin_deg_s", "energy_balance_error",
                   "miss_position_m", "miss_velocity_m_s", "miss_shape_m", "arrival_time_error_s", "plan_delta_v_m_s",
                   "wall_s", "wall_time_s"}


def _scaled(table: StudyTable, params: list[str]) -> np.ndarray:
    cols = []
    for p in params:
        vals = [r.get(p) for r in table.rows]
        if all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in vals):
            x = np.asarray(vals, float)
            if np.all(x > 0) and x.max() / x.min() > 20:
                x = np.log(x)
        else:
            cats = {json: i for i, json in enumerate(dict.fromkeys(str(v) for v in vals))}
            x = np.asarray([cats[str(v)] for v in vals], float)
        span = x.max() - x.min() if x.size else 0.0
        cols.append((x - x.min()) / span if span > 0 else np.zeros_like(x))
    return np.stack(cols, axis=1) if cols else np.zeros((len(table), 0))


def boundary_distance(table: StudyTable, success: str) -> np.ndarray:
    """(cases,) distance to the nearest case of the other outcome (inf: none, or not run)."""
    n = len(table)
    out = np.full(n, np.inf)
    ok = table.ok
    s = np.array([bool(r.get(success)) if r.get(success) is not None else False for r in table.rows])
    X = _scaled(table, table.parameters)
    idx = np.flatnonzero(ok)
    for i in idx:
        other = idx[s[idx] != s[i]]
        if other.size:
            out[i] = float(np.min(np.linalg.norm(X[other] - X[i], axis=1)))
    return out


def select(spec, table: StudyTable) -> dict[int, list[str]]:
    """Kept case number -> the reasons it is kept (``"best tension_margin"``, ``"boundary"``, ...)."""
    keep = spec.keep
    out: dict[int, list[str]] = {}
    ok = table.ok

    def values(name: str) -> np.ndarray:
        return np.array([r.get(name) if isinstance(r.get(name), (int, float)) and not isinstance(r.get(name), bool)
                         else math.nan for r in table.rows], float)

    rank = keep.rank_by
    if rank is None:  # the first plot / table metric that has values
        cands = list(spec.metrics.plot) + list(spec.metrics.table) + ["tension_margin"]
        rank = next((m for m in cands if np.any(ok & ~np.isnan(values(m)))), cands[0])

    def add(i: int, why: str) -> None:
        case = int(table.rows[i]["case"])
        out.setdefault(case, [])
        if why not in out[case]:
            out[case].append(why)

    vals = values(rank)
    higher = keep.higher_is_better if keep.higher_is_better is not None else rank not in LOWER_IS_BETTER
    ranked = [i for i in np.argsort(-vals if higher else vals, kind="stable")
              if ok[i] and not math.isnan(vals[i])]
    for i in ranked[:keep.best]:
        add(int(i), f"best {rank}")
    for i in ranked[::-1][:keep.worst]:
        add(int(i), f"worst {rank}")
    if keep.boundary and table.parameters:
        d = boundary_distance(table, spec.metrics.success)
        succ = np.array([bool(r.get(spec.metrics.success)) for r in table.rows])
        sides = [[i for i in np.argsort(d, kind="stable") if np.isfinite(d[i]) and succ[i] == flag]
                 for flag in (True, False)]
        chosen: list[int] = []
        k = 0
        while len(chosen) < keep.boundary and (sides[0] or sides[1]):
            side = sides[k % 2] or sides[(k + 1) % 2]
            chosen.append(int(side.pop(0)))
            k += 1
        for i in chosen:
            add(i, "success boundary")
    by_case = {int(r["case"]): n for n, r in enumerate(table.rows)}
    for c in keep.cases:
        if c in by_case and ok[by_case[c]]:
            add(by_case[c], "named")
    return out
