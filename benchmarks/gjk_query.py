"""Benchmark: GJK point and segment queries against the target polytope (paper §3.2).

Times ``tetheropt.sim.gjk.point_query`` and ``segment_query`` inside a numba loop (as the
simulator calls them), on the paper's 1.15 m cube and on a 60-vertex random polytope, for

- cold start (``warm[0] = 0`` before every query),
- warm start (tether nodes moving slowly: 1 m/s for a 5 us step, each node its own simplex),

against a baseline measured in the same run: the plain face-plane test ``max_f(n_f.p - h_f)``
in numba (the cheapest inside/outside test; it is not a distance outside). Prints a table of
median ns per query over the repeats and writes ``benchmarks/results/gjk_query.json``.

Run: ``python benchmarks/gjk_query.py [--repeats 7]``.
"""

from __future__ import annotations

import argparse
import json
import platform
import time
from pathlib import Path

import numba
import numpy as np
from scipy.spatial.transform import Rotation

from tetheropt.geometry import ConvexPolyhedron, box
from tetheropt.sim.gjk import max_face_violation, point_query, segment_query

NODES = 64  # tether nodes, each with its own warm simplex
STEPS = 400  # 5 us steps: 2 ms of motion per run
DT_S = 5e-6
SPEED_M_S = 1.0
SEGMENT_M = 0.1  # tether segment length


@numba.njit(cache=False)  # not cached: a cache would not see edits to gjk.py
def _run_points(path, verts, face_n, face_h, warm, cold):
    acc = 0.0
    for t in range(path.shape[0]):
        for k in range(path.shape[1]):
            w = warm[k]
            if cold:
                w[0] = 0
            acc += point_query(path[t, k, 0], path[t, k, 1], path[t, k, 2],
                               verts, face_n, face_h, w)[0]
    return acc


@numba.njit(cache=False)  # not cached: a cache would not see edits to gjk.py
def _run_segments(path, ends, verts, face_n, face_h, warm, cold):
    acc = 0.0
    for t in range(path.shape[0]):
        for k in range(path.shape[1]):
            w = warm[k]
            if cold:
                w[0] = 0
            acc += segment_query(path[t, k, 0], path[t, k, 1], path[t, k, 2],
                                 ends[t, k, 0], ends[t, k, 1], ends[t, k, 2],
                                 verts, face_n, face_h, w)[0]
    return acc


@numba.njit(cache=False)  # not cached: a cache would not see edits to gjk.py
def _run_planes(path, face_n, face_h):
    acc = 0.0
    for t in range(path.shape[0]):
        for k in range(path.shape[1]):
            acc += max_face_violation(path[t, k, 0], path[t, k, 1], path[t, k, 2], face_n, face_h)
    return acc


def _paths(poly: ConvexPolyhedron, rng):
    """Node paths: circles about the centroid at radii from 0.8 to 1.6 x the inradius-ish
    size, so some nodes are inside, most just outside; plus each node's segment end."""
    r = poly.bounding_radius
    rot = Rotation.random(NODES, random_state=rng).as_matrix()
    rad = r * rng.uniform(0.5, 1.3, NODES)
    phase = rng.uniform(0, 2 * np.pi, NODES)
    omega = SPEED_M_S / rad
    t = np.arange(STEPS) * DT_S
    ang = phase[None, :] + omega[None, :] * t[:, None]
    local = np.stack([rad * np.cos(ang), rad * np.sin(ang), np.zeros_like(ang)], axis=-1)
    path = poly.centroid + np.einsum("kij,tkj->tki", rot, local)
    d = rng.normal(size=(NODES, 3))
    d *= SEGMENT_M / np.linalg.norm(d, axis=1, keepdims=True)
    return np.ascontiguousarray(path), np.ascontiguousarray(path + d[None, :, :])


def _time(fn, repeats):
    fn()  # compile / warm caches
    out = []
    for _ in range(repeats):
        t0 = time.perf_counter_ns()
        fn()
        out.append(time.perf_counter_ns() - t0)
    return float(np.median(out)) / (NODES * STEPS), [o / (NODES * STEPS) for o in out]


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=7)
    args = ap.parse_args(argv)
    rng = np.random.default_rng(1)
    p = rng.normal(size=(60, 3))
    polys = {
        "cube 1.15 m": box(1.15),
        "random 60 vertices": ConvexPolyhedron(0.8 * p / np.linalg.norm(p, axis=1, keepdims=True)),
    }
    rows = []
    for name, poly in polys.items():
        v, fn, fh = poly.vertices, poly.face_normals, poly.face_offsets
        path, ends = _paths(poly, rng)
        inside = float(np.mean(np.max(path @ fn.T - fh, axis=-1) <= 0.0))
        warm = np.zeros((NODES, 5), np.int64)
        base, base_all = _time(lambda: _run_planes(path, fn, fh), args.repeats)
        cases = [
            ("point", "cold", lambda: _run_points(path, v, fn, fh, warm, True)),
            ("point", "warm", lambda: _run_points(path, v, fn, fh, warm, False)),
            ("segment", "cold", lambda: _run_segments(path, ends, v, fn, fh, warm, True)),
            ("segment", "warm", lambda: _run_segments(path, ends, v, fn, fh, warm, False)),
        ]
        rows.append(dict(polytope=name, vertices=len(v), faces=len(fn), query="face planes",
                         start="-", ns=base, ns_runs=base_all, ratio=1.0, inside_fraction=inside))
        for query, start, fn_ in cases:
            warm[:] = 0
            ns, runs = _time(fn_, args.repeats)
            rows.append(dict(polytope=name, vertices=len(v), faces=len(fn), query=query,
                             start=start, ns=ns, ns_runs=runs, ratio=ns / base,
                             inside_fraction=inside))
    head = f"{'polytope':<20} {'V':>3} {'F':>4} {'query':<12} {'start':<5} {'median ns':>10} " \
           f"{'x planes':>9}"
    print(f"GJK query benchmark: {NODES} nodes x {STEPS} steps of {DT_S * 1e6:g} us at "
          f"{SPEED_M_S:g} m/s, median of {args.repeats} runs")
    print(head)
    print("-" * len(head))
    for r in rows:
        print(f"{r['polytope']:<20} {r['vertices']:>3} {r['faces']:>4} {r['query']:<12} "
              f"{r['start']:<5} {r['ns']:>10.1f} {r['ratio']:>9.2f}")
    out = Path(__file__).resolve().parent / "results"
    out.mkdir(parents=True, exist_ok=True)
    meta = dict(nodes=NODES, steps=STEPS, dt_s=DT_S, speed_m_s=SPEED_M_S, segment_m=SEGMENT_M,
                repeats=args.repeats, numba=numba.__version__, numpy=np.__version__,
                python=platform.python_version(), machine=platform.machine(),
                processor=platform.processor())
    (out / "gjk_query.json").write_text(json.dumps(dict(meta=meta, rows=rows), indent=2) + "\n")
    print(f"wrote {out / 'gjk_query.json'}")


if __name__ == "__main__":
    main()
