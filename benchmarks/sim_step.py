"""Simulator cost per node-step against a minimal reference kernel measured in the same run.

Reference: springs + semi-implicit Euler only (the same tether, same dt, no contact, friction,
drag, HCW, target or audit) -- the floor any lumped-mass tether code pays. Phases: contact-free
flight (the net 3 m in front of the cube) and wrapping (the net pressed on the cube). Free flight
(``sim.free_flight = "fast"``): the same net 100 m from the cube, the wall time per simulated
second of the free-flight step (TR-BDF2 at sim.free_flight_step_s, in output intervals of 5 ms) against the explicit
step's, alternating in the same run, beside the ratio the cost switch counts (free_flight.COST_*). Also the whole paper capture (its sim.duration_s) and its real-time factor.
Medians of repeated runs; one core.

    python benchmarks/sim_step.py [--repeats 5] [--json benchmarks/results/sim_step.json]
"""

from __future__ import annotations

import argparse
import json
import math
import os
import statistics
import time
from pathlib import Path

import numpy as np
from numba import njit

import tetheropt
from tetheropt.sim import Simulator, simulate
from tetheropt.sim import free_flight as FF
from tetheropt.sim.kernels import FASTMATH

ROOT = Path(__file__).resolve().parent.parent


@njit(cache=True, fastmath=FASTMATH)  # the simulator's own flags: same compiler for both
def reference_kernel(n_steps, h, pos, vel, inv_mass, edges, k, d, rest, frc):
    """Kelvin-Voigt springs (eq. 1) and semi-implicit Euler, nothing else."""
    N = pos.shape[0]
    for _ in range(n_steps):
        for i in range(N):
            frc[i, 0] = 0.0
            frc[i, 1] = 0.0
            frc[i, 2] = 0.0
        for e in range(edges.shape[0]):
            i, j = edges[e, 0], edges[e, 1]
            rx, ry, rz = pos[j, 0] - pos[i, 0], pos[j, 1] - pos[i, 1], pos[j, 2] - pos[i, 2]
            L = math.sqrt(rx * rx + ry * ry + rz * rz)
            if L > rest[e]:
                ex, ey, ez = rx / L, ry / L, rz / L
                rate = (vel[j, 0] - vel[i, 0]) * ex + (vel[j, 1] - vel[i, 1]) * ey + (vel[j, 2] - vel[i, 2]) * ez
                T = k[e] * (L - rest[e]) + d[e] * rate
                if T > 0.0:
                    frc[i, 0] += T * ex
                    frc[i, 1] += T * ey
                    frc[i, 2] += T * ez
                    frc[j, 0] -= T * ex
                    frc[j, 1] -= T * ey
                    frc[j, 2] -= T * ez
        for i in range(N):
            for a in range(3):
                vel[i, a] += h * frc[i, a] * inv_mass[i]
                pos[i, a] += h * vel[i, a]


def time_pair(sim: Simulator, steps: int, blocks: int) -> tuple[list[float], list[float]]:
    """Per-step times of the full simulator and of the reference kernel on the same state,
    measured in alternating short blocks so that both see the same machine load."""
    m, s = sim.model, sim.state
    pos, vel = s.pos.copy(), s.vel.copy()
    frc = np.zeros_like(pos)
    args = (sim.problem.sim.dt_s, pos, vel, m.inv_mass, m.edges, m.EA / s.rest, m.damping, s.rest.copy(), frc)
    reference_kernel(2, *args)
    sim.advance(2)
    full, ref = [], []
    for _ in range(blocks):
        t0 = time.perf_counter()
        reference_kernel(steps, *args)
        ref.append((time.perf_counter() - t0) / steps)
        t0 = time.perf_counter()
        sim.advance(steps)
        full.append((time.perf_counter() - t0) / steps)
    return full, ref


def flight_simulator(problem) -> Simulator:
    """The net in free flight, 3 m before the cube, every element stretched by 1e-5 (0.2 N): the
    full simulator and the reference then do the same element work (a net exactly at rest length
    would let the reference skip every element as slack while HCW and drag keep the real one taut)."""
    sim = Simulator(problem)
    hub = sim.state.pos[0].copy()
    sim.state.pos[:] = hub + (sim.state.pos - hub) * (1.0 + 1e-5)
    return sim


def wrapping_simulator(problem) -> Simulator:
    """A simulator advanced to the middle of the wrap (0.3 s: ~60-80 contacts active)."""
    sim = Simulator(problem)
    sim.advance(int(round(0.3 / problem.sim.dt_s)))
    return sim


def free_flight_pair(problem, interval_s: float, blocks: int) -> tuple[list[float], list[float]]:
    """Wall seconds per simulated second of the explicit step and of the free-flight step from the
    same far-away state (alternating blocks of one output interval each)."""
    sim = flight_simulator(problem)
    sim.state.pos[:, 1] -= 100.0
    n = int(round(interval_s / problem.sim.dt_s))
    start = [a.copy() for a in (sim.state.pos, sim.state.vel)]
    sim.advance(2)
    assert sim.free_flight.advance(n) is not None, "the free-flight bound refused a net 100 m away"
    explicit, free = [], []
    ff = sim.free_flight
    counts0 = (*ff.stats[:2], ff.work["factored"][1])
    for _ in range(blocks):
        sim.state.pos[:], sim.state.vel[:] = start
        t0 = time.perf_counter()
        sim.advance(n)
        explicit.append((time.perf_counter() - t0) / interval_s)
        sim.state.pos[:], sim.state.vel[:] = start
        t0 = time.perf_counter()
        ff.advance(n)
        free.append((time.perf_counter() - t0) / interval_s)
    steps, newton, factored = (c1 - c0 for c1, c0 in zip((*ff.stats[:2], ff.work["factored"][1]), counts0))
    # the cost switch's model (tetheropt.sim.free_flight.COST_*): explicit over free flight, counted
    N = sim.model.node_count
    counted = FF.explicit_cost(N, n * blocks) / FF.counted_cost(N, steps, newton, factored)
    return explicit, free, counted


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--steps", type=int, default=20000, help="steps per repeat and phase")
    ap.add_argument("--block", type=int, default=250,
                    help="steps per timed block (short blocks: a preemption by another process spoils one"
                         " short block, not the median)")
    ap.add_argument("--json", default=str(ROOT / "benchmarks" / "results" / "sim_step.json"))
    args = ap.parse_args()
    problem = tetheropt.load_problem(ROOT / "problems" / "paper_capture.toml")
    N = problem.topology.node_count
    rows = []
    for phase in ("flight", "wrapping"):
        full, ref = [], []
        contacts = 0
        for _ in range(args.repeats):
            sim = flight_simulator(problem) if phase == "flight" else wrapping_simulator(problem)
            contacts = int(np.count_nonzero(sim.state.node_depth) + np.count_nonzero(sim.state.seg_depth))
            f_, r_ = time_pair(sim, args.block, max(1, args.steps // args.block))
            full += f_
            ref += r_
        f, r = statistics.median(full), statistics.median(ref)
        rows.append({"phase": phase, "contacts": contacts, "full_us_step": f * 1e6, "reference_us_step": r * 1e6,
                     "full_ns_node_step": f * 1e9 / N, "reference_ns_node_step": r * 1e9 / N, "ratio": f / r})
    explicit, free, counted = [], [], []
    for _ in range(args.repeats):
        e_, f_, c_ = free_flight_pair(problem, 1.0 / problem.sim.output_rate_hz, 4)
        explicit += e_
        free += f_
        counted.append(c_)
    e, f = statistics.median(explicit), statistics.median(free)
    free_row = {"explicit_s_per_s": e, "free_flight_s_per_s": f, "ratio": e / f,
                "counted_ratio": statistics.median(counted)}
    simulate(problem.with_overrides({"sim.duration_s": 0.01}))  # compile everything a run calls first
    walls = []
    for _ in range(max(1, args.repeats // 2)):
        traj = simulate(problem)
        walls.append(traj.wall_time_s)
    wall = statistics.median(walls)
    capture = {"simulated_s": float(traj.t[-1]), "wall_s": wall, "realtime_factor": float(traj.t[-1]) / wall}
    print(f"paper capture: {N} nodes, dt = {problem.sim.dt_s:g} s, medians of"
          f" {max(1, args.steps // args.block) * args.repeats} alternating"
          f" blocks of {args.block} steps, one core; load average {os.getloadavg()[0]:.2f}\n")
    print(f"{'phase':10s} {'contacts':>8s} {'full µs/step':>13s} {'ref µs/step':>12s} {'full ns/node-step':>18s}"
          f" {'ref ns/node-step':>17s} {'ratio':>6s}")
    for r in rows:
        print(f"{r['phase']:10s} {r['contacts']:8d} {r['full_us_step']:13.3f} {r['reference_us_step']:12.3f}"
              f" {r['full_ns_node_step']:18.2f} {r['reference_ns_node_step']:17.2f} {r['ratio']:6.2f}")
    print(f"\nfree flight (100 m away): explicit step {e:.3f} s wall per simulated s, free-flight step"
          f" {f:.4f} -> {e / f:.0f}x (the cost switch's count: {free_row['counted_ratio']:.0f}x)")
    print(f"\nwhole capture: {capture['simulated_s']:.2f} s simulated in {wall:.2f} s wall"
          f" -> real-time factor {capture['realtime_factor']:.2f}")
    Path(args.json).parent.mkdir(parents=True, exist_ok=True)
    Path(args.json).write_text(json.dumps({"nodes": N, "dt_s": problem.sim.dt_s, "phases": rows,
                                           "free_flight": free_row, "capture": capture, "repeats": args.repeats}, indent=2))


if __name__ == "__main__":
    main()
