"""The demo's approach verify under ``sim.free_flight = "fast"`` against ``"full"``, in one process.

The approach of ``tetheropt demo`` (``approach_leo.toml`` shortened to 600 m in 90 s, 121 nodes
at 5 µs) is planned once and flown by ``plan.verify`` with its capture window
(``sim.duration_s``, 3 s) under both modes, alternating round by round so that both see the same
machine load. Reported per mode: the wall and process CPU time of each verify, their medians, the
ratio full/fast of the medians, and the misses at the capture plane (which must agree: the fast
mode changes only the contact-free flight). Each mode first flies 0.05 s of the approach untimed,
so that numba's kernels are compiled (or loaded from its cache) before the verifies.

    python benchmarks/verify_modes.py [--rounds 2] [--window 3.0]
"""

from __future__ import annotations

import argparse
import os
import platform
import statistics
import time

from tetheropt import load_problem
from tetheropt.plan import approach, verify
from tetheropt.plan.verification import approach_problem
from tetheropt.resources import shipped
from tetheropt.sim import Simulator

DEMO_APPROACH = {"approach.start_position_m": [0.0, -600.0, 0.0], "approach.duration_s": 90.0,
                 "approach.intervals": 90}
MODES = ("fast", "full")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--rounds", type=int, default=2, help="verifies per mode (alternating)")
    ap.add_argument("--window", type=float, default=None,
                    help="capture window, s (default: the file's sim.duration_s)")
    args = ap.parse_args()
    problem = load_problem(shipped("problems", "approach_leo"), DEMO_APPROACH)
    plan = approach(problem)
    for mode in MODES:  # compile or load the kernels: 0.05 s of the approach, far from the target
        Simulator(approach_problem(plan, problem.with_overrides({"sim.free_flight": mode}))).run(duration_s=0.05)
    times = {m: [] for m in MODES}
    misses = {}
    for r in range(args.rounds):
        for mode in MODES:
            q = problem.with_overrides({"sim.free_flight": mode})
            w0, c0 = time.perf_counter(), time.process_time()
            out = verify(plan, q, capture_window_s=args.window)
            times[mode].append((time.perf_counter() - w0, time.process_time() - c0))
            misses[mode] = (out["miss_position_m"], out["miss_velocity_m_s"], out["miss_shape_m"])
            print(f"round {r + 1} {mode:4s}: {times[mode][-1][0]:7.2f} s wall, {times[mode][-1][1]:7.2f} s CPU",
                  flush=True)
    print(f"\n{platform.processor() or platform.machine()}, {os.cpu_count()} cores, load average "
          f"{os.getloadavg()[0]:.2f}; approach_leo 600 m / 90 s, window {args.window or problem.sim.duration_s} s")
    med = {m: (statistics.median(t[0] for t in times[m]), statistics.median(t[1] for t in times[m])) for m in MODES}
    for m in MODES:
        p, v, s = misses[m]
        print(f"{m:4s}: median {med[m][0]:.2f} s wall ({med[m][1]:.2f} s CPU); miss {p * 1e3:.5f} mm, "
              f"{v:.4e} m/s, shape {s * 1e3:.3f} mm")
    print(f"full / fast: {med['full'][0] / med['fast'][0]:.2f}x wall, {med['full'][1] / med['fast'][1]:.2f}x CPU")


if __name__ == "__main__":
    main()
