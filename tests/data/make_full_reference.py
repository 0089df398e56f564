"""Record the reference of the explicit step (``sim.free_flight = "full"``) that
tests/test_free_flight.py compares bit for bit: a short paper capture (flight, then contact and
wrap) of a 21-node net under a constant outward thrust.

    python tests/data/make_full_reference.py
"""

from pathlib import Path

import numpy as np

import tetheropt
from tetheropt.sim import Simulator

OVERRIDES = {"tether.nodes": 21, "sim.dt_s": 2e-5, "sim.duration_s": 0.3, "sim.output_rate_hz": 100.0}


def reference_run(extra=None):
    problem = tetheropt.load_problem("paper_capture", {**OVERRIDES, **(extra or {})})
    sim = Simulator(problem)
    R = sim.model.robot_nodes.size
    rpos0 = sim.state.pos[sim.model.robot_nodes] - sim.state.pos[0]
    push = 0.05 * rpos0 / np.linalg.norm(rpos0, axis=1)[:, None]
    return sim.run(lambda t, obs: push.copy())


if __name__ == "__main__":
    tr = reference_run()
    np.savez_compressed(Path(__file__).with_name("full_reference.npz"), t=tr.t, node_pos=tr.node_pos,
                        node_vel=tr.node_vel, tension=tr.tension, target_pos=tr.target_pos,
                        target_quat=tr.target_quat, **{f"energy_{k}": v for k, v in tr.energy.items()})
