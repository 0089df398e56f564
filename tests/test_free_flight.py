"""The free-flight integrator (``sim.free_flight = "fast"``, tetheropt.sim.free_flight): each test
states the law or criterion it checks. The reference is always the explicit step
(``sim.free_flight = "full"``) flying the same problem under the same controller."""

import warnings

import numpy as np
import pytest

import tetheropt
from tetheropt.errors import ProblemError
from tetheropt.sim import Simulator
from tetheropt.sim import free_flight as FF

def _flight(mode, duration=2.0, schedule=None, **extra):
    """A contact-free flight of a 21-node 'x' 50 m from the target: each robot thrusts outward
    (holding the arms taut) and along the approach, the thrust modulated at 3 rad/s so that the
    tension swings (its arms come close to slack). ``schedule(t) -> bool`` forces the integrator
    in charge (True: free flight), instead of the clearance bound."""
    p = tetheropt.load_problem("approach_leo", {
        "tether.nodes": 21, "sim.dt_s": 2e-5, "sim.duration_s": duration, "initial.position_m": [0, -50, 0],
        "initial.velocity_m_s": [0, 1.0, 0], "sim.free_flight": mode, **extra})
    sim = Simulator(p)
    if schedule is not None:
        ff = sim.free_flight
        plain = ff.free
        ff.free = lambda steps, bound=True: schedule(ff.state.t) and plain(steps, bound)
    rn = sim.model.robot_nodes
    d = sim.state.pos[rn] - sim.state.pos[0]
    push = 0.2 * d / np.linalg.norm(d, axis=1)[:, None] + np.array([0.0, 0.1, 0.05])
    return sim.run(lambda t, obs: push * (1.0 + 0.2 * np.sin(3.0 * t))), sim


def test_full_flies_the_explicit_step_everywhere():
    """``"full"``: no free-flight integrator is built, the explicit step flies every step (the
    reference of the other tests here), and the method's audit term stays exactly zero."""
    tr, sim = _flight("full", duration=0.1)
    assert sim.free_flight is None
    assert not np.any(tr.energy["dissipated_free_flight"])


def test_tree_solve_is_the_dense_solve():
    """The block elimination of S = M + c Lap(D) + c² Lap(K) on the tether tree solves S x = b as
    a dense solve does (to rounding)."""
    p = tetheropt.load_problem("approach_leo", {"tether.nodes": 21, "sim.dt_s": 2e-5})
    sim = Simulator(p)
    m, w, ff = sim.model, sim.free_flight.work, sim.free_flight
    rng = np.random.default_rng(3)
    N, E = m.node_count, m.edge_count
    for e in range(E):  # random symmetric positive element blocks
        for k in range(2):
            a = rng.normal(size=(3, 3))
            w["blk"][e, k] = a @ a.T * (1e4 if k == 0 else 1.0)
    c = 0.5 * FF.GAMMA * 1e-3
    FF._factor(c, m.node_mass, m.edges, w["blk"], ff.order, ff.parent, ff.pedge, w["diag"], w["dinv"], w["off"],
               w["tmp"])
    S = np.zeros((3 * N, 3 * N))
    S[np.arange(3 * N), np.arange(3 * N)] = np.repeat(m.node_mass, 3)
    for e, (i, j) in enumerate(m.edges):
        B = c * w["blk"][e, 1] + c * c * w["blk"][e, 0]
        for a, b_, s in ((i, i, 1), (j, j, 1), (i, j, -1), (j, i, -1)):
            S[3 * a:3 * a + 3, 3 * b_:3 * b_ + 3] += s * B
    b = rng.normal(size=(N, 3))
    x = np.zeros((N, 3))
    FF._solve(b.copy(), ff.order, ff.parent, ff.pedge, w["dinv"], w["off"], x)
    assert np.allclose(x.ravel(), np.linalg.solve(S, b.ravel()), rtol=1e-9, atol=1e-15)


def test_switching_back_and_forth_follows_the_explicit_step():
    """Hand-overs every 0.25 s on a contact-free flight: the state is continuous across them
    (robots within 1 mm and 0.1 mm/s of the explicit step's, all the way), the tension at each
    hand-over within 1 % of the explicit step's at the same time, and the audit closes through the
    switches (its residual below 1e-6 of the energy scale); the free-flight term, the method's loss
    with the tether damping's quadrature error, is not a source (above −1e-6 of that scale)."""
    full, _ = _flight("full")
    fast, sim = _flight("fast", schedule=lambda t: int(t / 0.25) % 2 == 0)
    ff = sim.free_flight
    assert len(ff.switches) >= 6 and ff.macro_steps > 100
    rn = full.robot_nodes
    assert np.abs(fast.node_pos[:, rn] - full.node_pos[:, rn]).max() < 1e-3
    assert np.abs(fast.node_vel[:, rn] - full.node_vel[:, rn]).max() < 1e-4
    for ts in ff.switches:
        k = int(np.argmin(np.abs(fast.t - ts)))
        assert abs(fast.t[k] - ts) < 1e-9
        t_full = full.tension[k].max()
        assert abs(fast.tension[k].max() - t_full) < 0.01 * t_full, (ts, fast.tension[k].max(), t_full)
    scale = max(abs(fast.total_energy()[0]), np.abs(fast.energy["work_thrust"]).max())
    assert np.abs(fast.energy_residual()).max() < 1e-6 * scale
    assert fast.energy["dissipated_free_flight"].min() > -1e-6 * scale


def _slack_taut_flight(mode, dv_m_s=0.0):
    """A contact-free flight whose arms go slack and taut every few macro-steps: the outward thrust
    reverses at 20 rad/s, with seeded noise on top (the tracker's commands under disturbances);
    ``dv_m_s`` changes the start's along-track speed."""
    p = tetheropt.load_problem("approach_leo", {
        "tether.nodes": 21, "sim.dt_s": 2e-5, "sim.duration_s": 2.0, "initial.position_m": [0, -50, 0],
        "initial.velocity_m_s": [0, 1.0 + dv_m_s, 0], "tether.damping_model": "material", "sim.free_flight": mode})
    sim = Simulator(p)
    rn = sim.model.robot_nodes
    d = sim.state.pos[rn] - sim.state.pos[0]
    push = 0.2 * d / np.linalg.norm(d, axis=1)[:, None]
    rng = np.random.default_rng(1)
    noise = lambda: 0.3 * rng.normal(size=push.shape)
    with warnings.catch_warnings():  # the noise saturates the thrusters at times
        warnings.simplefilter("ignore", UserWarning)
        return sim.run(lambda t, obs: push * (1.0 + 1.5 * np.sin(20.0 * t)) + [0.0, 0.1, 0.05] + noise()), sim


def test_cost_switch_bounds_the_cost_of_declines():
    """Arms switching slack and taut (declined macro-steps): the cost switch holds the explicit step,
    so that the free flight's cost counted from its steps, Newton iterations and factorizations
    plus the explicit step's substeps (``counted_cost``, ``explicit_cost``) stays within 1.2× the explicit step's alone,
    declines stay bounded by the holds (at most ``DECLINES_IN_A_ROW`` before each), and the flight
    follows the explicit step's: robots within 1 mm (23 µm measured), and in velocity within 1 mm/s
    and within the explicit step's own spread. The arms snapping taut at up to 1 N of thrust make this flight
    chaotic: the explicit step itself, started 1-4e-12 m/s off, differs from its own flight by
    0.56-2.16 mm/s (0.56-3.34 mm/s over 20 starts, docs/free_flight.md); the fast flight (0.65 mm/s
    off) must be no farther than the farthest of eight such starts (the 1 mm/s holds at this start,
    not at every one). The audit closes."""
    full, _ = _slack_taut_flight("full")
    fast, sim = _slack_taut_flight("fast")
    rn = full.robot_nodes
    off = lambda traj: np.abs(traj.node_vel[:, rn] - full.node_vel[:, rn]).max()  # noqa: E731
    spread = [off(_slack_taut_flight("full", dv)[0]) for dv in (1e-12, -1e-12, 2e-12, -2e-12, 3e-12, -3e-12,
                                                                   4e-12, -4e-12)]
    ff, m = sim.free_flight, sim.model
    steps, newton, declined = ff.stats
    per_macro = int(round(1.0 / (sim.problem.sim.output_rate_hz * sim.problem.sim.dt_s)))
    total = int(round(sim.problem.sim.duration_s / sim.problem.sim.dt_s))
    explicit = total - ff.macro_steps * per_macro  # the substeps the explicit step flew, re-flights included
    N = m.node_count
    cost = FF.counted_cost(N, steps, newton, ff.work["factored"][1]) + FF.explicit_cost(N, explicit)
    assert declined > 0 and ff.holds and ff.macro_steps > 20
    assert cost < 1.2 * FF.explicit_cost(N, total), (cost / FF.explicit_cost(N, total), ff.stats, len(ff.holds))
    assert declined <= FF.DECLINES_IN_A_ROW * (len(ff.holds) + 1)
    assert np.abs(fast.node_pos[:, rn] - full.node_pos[:, rn]).max() < 1e-3
    assert 0.0 < off(fast) < 1e-3 and off(fast) <= max(spread), (off(fast), spread)
    scale = max(abs(fast.total_energy()[0]), np.abs(fast.energy["work_thrust"]).max())
    assert np.abs(fast.energy_residual()).max() < 1e-6 * scale


def test_hand_over_before_contact():
    """The paper's capture in "fast": the explicit step takes over before any node, robot or
    segment can touch (the first contact sample comes after the last hand-over, with the net at
    least the bound's gap away at the hand-over), and the capture then matches the explicit
    step's: peak penetration and contact force within 2 %."""
    over = {"tether.nodes": 21, "sim.dt_s": 2e-5, "sim.duration_s": 0.5, "initial.position_m": [0, -6, 0]}
    full = tetheropt.simulate(tetheropt.load_problem("paper_capture", {**over, "sim.free_flight": "full"}))
    sim = Simulator(tetheropt.load_problem("paper_capture", {**over, "sim.free_flight": "fast"}))
    fast = sim.run()
    ff = sim.free_flight
    assert ff.macro_steps > 10 and ff.switches
    first_contact = fast.t[np.argmax(fast.contact_count > 0)]
    assert fast.contact_count.max() > 0 and ff.switches[-1] < first_contact
    for key in ("peak_penetration", "peak_contact_force"):
        a, b = getattr(full, key).max(), getattr(fast, key).max()
        assert abs(a - b) < 0.02 * a, (key, a, b)


def test_free_flight_keys_are_validated():
    """``sim.free_flight`` is "fast" by default and refuses anything but "fast" / "full";
    ``sim.free_flight_step_s`` must be > 0; each error names its key path."""
    assert tetheropt.load_problem("approach_leo").sim.free_flight == "fast"
    for key, bad in (("sim.free_flight", "implicit"), ("sim.free_flight_step_s", 0.0)):
        with pytest.raises(ProblemError) as info:
            tetheropt.load_problem("approach_leo", {key: bad})
        assert key in str(info.value)


@pytest.mark.slow
def test_second_order_in_the_step():
    """TR-BDF2 is second order: halving the free-flight step (10 ms -> 5 ms, output and control
    intervals of 20 ms) divides the robots' distance to a 0.5 ms free flight by about 4 (> 3)."""
    rates = {"sim.output_rate_hz": 50.0}
    runs = {h: _flight("fast", duration=1.0, **rates, **{"sim.free_flight_step_s": h})[0] for h in (1e-2, 5e-3, 5e-4)}
    rn = runs[5e-4].robot_nodes
    errs = [np.abs(runs[h].node_pos[:, rn] - runs[5e-4].node_pos[:, rn]).max() for h in (1e-2, 5e-3)]
    assert errs[0] / errs[1] > 3.0, errs
