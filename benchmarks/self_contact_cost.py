"""Cost of tether self-contact (``contact.self_contact``) in the explicit step: wall time per
step with and without it, alternating in the same run, medians of repeated runs; one core.

Phases of the paper capture, all with ``sim.free_flight = "full"`` so that every step is the
explicit one: a contact-free flight (its first 0.1 s), the first 0.3 s (the flight and the impact
at 0.16 s; the arms first touch each other at 0.35 s) and the first 1.0 s (the wrap, where 10-50
element pairs are listed and about one in two steps applies impulses). Past 0.35 s the two runs
differ in their motion, not only in the step's cost.

    python benchmarks/self_contact_cost.py [--repeats 5] [--json benchmarks/results/self_contact.json]
"""

from __future__ import annotations

import argparse
import json
import statistics
import time

import numpy as np

from tetheropt.problem import load_problem
from tetheropt.sim import Simulator
from tetheropt.sim import self_contact as SC

PHASES = {"flight": 0.1, "capture": 0.3, "wrap": 1.0}


def run(self_contact: bool, duration: float, stem: str = "paper_capture"):
    p = load_problem(stem, {"contact.self_contact": self_contact, "sim.free_flight": "full",
                            "sim.duration_s": duration})
    sim = Simulator(p)
    t0 = time.perf_counter()
    tr = sim.run()
    wall = time.perf_counter() - t0
    steps = round(duration / p.sim.dt_s)
    return wall / steps, tr, sim


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--stem", default="paper_capture")
    ap.add_argument("--json")
    a = ap.parse_args(argv)
    run(True, 1e-3, a.stem), run(False, 1e-3, a.stem)  # compile
    out = {}
    for phase, dur in PHASES.items():
        cost = {True: [], False: []}
        for _ in range(a.repeats):
            for sc in (False, True):
                c, tr, sim = run(sc, dur, a.stem)
                cost[sc].append(c)
                if sc:
                    info = sim.state.scratch["sc_info"]
                    diss = float(tr.energy["dissipated_self_contact"][-1])
        off, on = statistics.median(cost[False]), statistics.median(cost[True])
        out[phase] = {"step_us_off": off * 1e6, "step_us_on": on * 1e6, "added": on / off - 1.0,
                      "rebuilds": int(info[SC.SC_REBUILDS]), "pairs_last": int(info[SC.SC_PAIRS]),
                      "impulses": int(info[SC.SC_IMPULSES]),
                      "dissipated_self_contact_j": diss}
        print(f"{phase}: {off * 1e6:.3f} µs/step without, {on * 1e6:.3f} with (+{100 * (on / off - 1):.1f} %);"
              f" {int(info[SC.SC_REBUILDS])} list builds, {int(info[SC.SC_PAIRS])} pairs listed at the end,"
              f" {int(info[SC.SC_IMPULSES])} impulses,"
              f" {diss:.3g} J dissipated")
    if a.json:
        with open(a.json, "w") as f:
            json.dump(out, f, indent=2)


if __name__ == "__main__":
    main()
