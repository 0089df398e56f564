"""Cost of tether self-contact (``contact.self_contact``) in the explicit step: CPU time per step
with and without it (``time.process_time``: robust to other load on the machine), alternating in
the same run, medians of repeated runs; one core.

The paper capture with ``sim.free_flight = "full"`` (every step the explicit one): its first
0.3 s (the flight and the impact at 0.16 s; the arms first touch each other at 0.35 s), run whole
with the key on and off; and, since past 0.35 s the two runs move differently, the same states
with the key on and off: snapshots of the run with self-contact at 0.05 s (contact-free flight),
0.4 s (the wrap on the cube), 1.0 and 1.8 s (the tangle), each advanced 4000 steps.

    python benchmarks/self_contact_cost.py [--repeats 5] [--json benchmarks/results/self_contact.json]
"""

from __future__ import annotations

import argparse
import copy
import json
import statistics
import time

from tetheropt.problem import load_problem
from tetheropt.sim import Simulator
from tetheropt.sim import self_contact as SC
from tetheropt.sim.model import P_SELF_CONTACT

RUNS = {"capture": 0.3}
SNAPSHOTS = (0.05, 0.4, 1.0, 1.8)
SNAP_STEPS = 4000


def _problem(self_contact: bool, duration: float = 1.0, stem: str = "paper_capture"):
    return load_problem(stem, {"contact.self_contact": self_contact, "sim.free_flight": "full",
                               "sim.duration_s": duration})


def run(self_contact: bool, duration: float, stem: str = "paper_capture"):
    """(CPU s per step, trajectory, simulator) of a whole run."""
    p = _problem(self_contact, duration, stem)
    sim = Simulator(p)
    t0 = time.process_time()
    tr = sim.run()
    return (time.process_time() - t0) / round(duration / p.sim.dt_s), tr, sim


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--stem", default="paper_capture")
    ap.add_argument("--json")
    a = ap.parse_args(argv)
    run(True, 1e-3, a.stem), run(False, 1e-3, a.stem)  # compile
    out = {}
    for phase, dur in RUNS.items():
        cost = {True: [], False: []}
        for _ in range(a.repeats):
            for sc in (False, True):
                c, tr, sim = run(sc, dur, a.stem)
                cost[sc].append(c)
        info = sim.state.scratch["sc_info"]
        off, on = statistics.median(cost[False]), statistics.median(cost[True])
        out[phase] = {"step_us_off": off * 1e6, "step_us_on": on * 1e6, "added": on / off - 1.0,
                      "list_builds": int(info[SC.SC_REBUILDS]), "impulses": int(info[SC.SC_IMPULSES])}
        print(f"{phase} (0-{dur} s): {off * 1e6:.3f} µs/step without, {on * 1e6:.3f} with"
              f" (+{100 * (on / off - 1):.1f} %); {int(info[SC.SC_REBUILDS])} list builds,"
              f" {int(info[SC.SC_IMPULSES])} impulses")
    # the wrap: the same states with the key on and off
    p = _problem(True, 2.0, a.stem)
    sim = Simulator(p)
    snaps = []
    for t in SNAPSHOTS:
        sim.advance(int(round((t - sim.state.t) / p.sim.dt_s)))
        snaps.append(copy.deepcopy(sim.state))
    for snap in snaps:
        cost = {0.0: [], 1.0: []}
        for _ in range(a.repeats):
            for flag in (0.0, 1.0):
                sim.state = copy.deepcopy(snap)
                sim.model.prm[P_SELF_CONTACT] = flag
                info = sim.state.scratch["sc_info"]
                i0, r0, b0, p0 = info[SC.SC_IMPULSES], info[SC.SC_ROWS], info[SC.SC_REBUILDS], info[SC.SC_SWEEPS]
                t0 = time.process_time()
                sim.advance(SNAP_STEPS)
                cost[flag].append((time.process_time() - t0) / SNAP_STEPS)
                if flag:
                    n = SNAP_STEPS
                    rates = ((info[SC.SC_ROWS] - r0) / n, (info[SC.SC_IMPULSES] - i0) / n,
                             (info[SC.SC_SWEEPS] - p0) / n, n / max(info[SC.SC_REBUILDS] - b0, 1))
        sim.model.prm[P_SELF_CONTACT] = 1.0
        off, on = statistics.median(cost[0.0]), statistics.median(cost[1.0])
        key = f"state_{snap.t:.2f}s"
        out[key] = {"step_us_off": off * 1e6, "step_us_on": on * 1e6, "added": on / off - 1.0,
                    "pairs_listed": int(info[SC.SC_PAIRS]), "rows_per_step": rates[0],
                    "impulses_per_step": rates[1], "sweeps_per_step": rates[2], "steps_per_build": rates[3]}
        print(f"state at {snap.t:.2f} s: {off * 1e6:.3f} µs/step without, {on * 1e6:.3f} with"
              f" (+{100 * (on / off - 1):.1f} %, {1e6 * (on - off):.2f} µs); {int(info[SC.SC_PAIRS])} pairs listed,"
              f" {rates[0]:.1f} rows, {rates[1]:.1f} impulses, {rates[2]:.1f} sweeps a step, a build every"
              f" {rates[3]:.0f} steps")
    if a.json:
        with open(a.json, "w") as f:
            json.dump(out, f, indent=2)


if __name__ == "__main__":
    main()
