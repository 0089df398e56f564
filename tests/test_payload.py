"""Payload placement: a rigid box held by the robots' tethers ([payload], tetheropt.sim.payload),
placed on the target by reel rates (tetheropt.plan.place, tetheropt.capture.placement). Each test
names the law it checks."""

import numpy as np
import pytest

from tetheropt.capture.placement import payload_docked
from tetheropt.errors import ProblemError
from tetheropt.problem import load_problem
from tetheropt.sim import Simulator
from tetheropt.sim.payload import box_inertia, goal_pose, kabsch, to_body, truss

# the paper's 1.15 m cube in deep space, its front face y = −0.575 m; four robots gripping near its
# corners, each arm (0.1 m elements) ending at the 0.4 × 0.3 × 0.2 m, 10 kg payload
PAYLOAD = {"tether.topology": "payload", "tether.nodes": 20, "tether.arm_length_m": 0.4, "reels.enabled": True,
           "reels.min_length_m": 0.1, "reels.stored_length_m": 0.5, "orbit.dynamics": "free",
           "aero.density_kg_m3": 0.0, "payload.enabled": True, "sim.dt_s": 1e-5, "sim.output_rate_hz": 100.0}
FRONT = np.array([[0.4, -0.575, 0.4], [-0.4, -0.575, 0.4], [-0.4, -0.575, -0.4], [0.4, -0.575, -0.4]])


def _problem(**extra):
    return load_problem("paper_capture", {**PAYLOAD, **extra})


def _deformation(model, pos):
    """Largest distance of a truss node from the best rigid fit of the truss (m)."""
    pn = model.payload_nodes
    c, R = kabsch(pos[pn], model.payload_ref, model.node_mass[pn])
    return float(np.linalg.norm(pos[pn] - (c + model.payload_ref @ R.T), axis=1).max())


def test_the_truss_has_the_solid_boxs_mass_centre_and_inertia():
    """8 corners of m/24 and the centre of 2m/3: Σm = m, Σm r = 0 and Σ m (|r|² 1 − r rᵀ) equals
    m/12 diag(b² + c², a² + c², a² + b²) of the solid box, exactly (to round-off)."""
    p = _problem(**{"payload.size_m": [0.5, 0.3, 0.2], "payload.mass_kg": 12.0})
    m = Simulator(p).model
    mass = m.node_mass[m.payload_nodes]
    r = m.payload_ref
    assert mass.sum() == pytest.approx(12.0, rel=1e-15)
    np.testing.assert_allclose(mass @ r, 0.0, atol=1e-15)
    inertia = sum(mi * (ri @ ri * np.eye(3) - np.outer(ri, ri)) for mi, ri in zip(mass, r))
    np.testing.assert_allclose(inertia, box_inertia(12.0, [0.5, 0.3, 0.2]), rtol=1e-14, atol=1e-16)
    ref, frac, bars = truss([0.5, 0.3, 0.2])
    assert len(bars) == 36 and len(set(map(tuple, bars))) == 36  # 12 edges, 12 face and 4 body diagonals, 8 spokes


def test_the_truss_does_not_reduce_the_stable_step():
    """The bars' stiffness puts the truss's highest mode a third of the tether's, and each attachment's
    bars together as stiff as an arm element: the model's stable step is within 2 % of the same
    tether's without the payload (the network's eigenvalue bound, tetheropt.sim.model._stable_dt)."""
    from tetheropt.sim.model import REEL_MERGE_RATIO, _stable_dt

    p = _problem()
    m = Simulator(p).model
    topo, tet = p.topology, p.tether
    k_e = tet.E_pa * tet.area_m2 / topo.rest_length_m
    k_e = np.where(np.isin(topo.edges, topo.robot_nodes).any(axis=1), k_e / REEL_MERGE_RATIO, k_e)
    alone, _ = _stable_dt(m.node_mass[:topo.node_count], topo.edges, k_e, m.damping[:topo.edge_count], 0.0)
    assert 0.98 * alone <= m.stable_dt_s <= alone, (m.stable_dt_s, alone)
    assert m.payload_bar_k_n_m > 1e7


def test_a_free_payload_spinning_in_deep_space_keeps_its_momenta():
    """No external force or torque (no contact, no orbit terms, no drag): the network's linear and
    angular momentum are conserved. Every internal force is central (bars, cords, reels), and
    symplectic Euler then keeps Σ m x × v exactly: both to round-off over 0.2 s of spin at 2 rad/s,
    and the truss stays rigid (deformation below 1 µm)."""
    p = _problem(**{"payload.position_m": [0.0, -4.0, 0.0]})
    sim = Simulator(p)
    m, s = sim.model, sim.state
    c0 = (m.node_mass[:, None] * s.pos).sum(axis=0) / m.node_mass.sum()
    w = np.array([0.3, 0.5, 2.0])
    s.vel[:] = np.array([0.01, -0.02, 0.03]) + np.cross(w, s.pos - c0)
    traj = sim.run(duration_s=0.2)

    def momenta(k):
        mv = traj.node_mass[:, None] * traj.node_vel[k]
        return mv.sum(axis=0), np.cross(traj.node_pos[k], mv).sum(axis=0)

    P0, L0 = momenta(0)
    scale_P = float((traj.node_mass * np.linalg.norm(traj.node_vel[0], axis=1)).sum())
    scale_L = float((traj.node_mass * np.linalg.norm(np.cross(traj.node_pos[0], traj.node_vel[0]), axis=1)).sum())
    for k in range(len(traj.t)):
        P, L = momenta(k)
        np.testing.assert_allclose(P, P0, atol=1e-12 * scale_P)
        np.testing.assert_allclose(L, L0, atol=1e-11 * scale_L)
    assert max(_deformation(m, traj.node_pos[k]) for k in range(len(traj.t))) < 1e-6
    # the payload turned as a body: its attitude moved by |ω| t about the spin (the arms' pull aside)
    assert np.linalg.norm(traj.payload_quat[-1] - traj.payload_quat[0]) > 0.1


def _resting(tensions):
    # the arms on the payload's top corners (attach_height = 1): 10 cm above the robots' centres,
    # they press it onto the face (the placement's default, 0.55, presses 9 times less)
    p = _problem(**{"payload.attach_height": 1.0})
    c, Rg = goal_pose(p)
    sim = payload_docked(p, FRONT, c, Rg, tension_n=np.asarray(tensions, float))
    return sim, sim.run(duration_s=0.8), c


def _arm_loads(sim, traj, k):
    """(lateral force (3,), normal force) N of the arms on the payload at sample k: Σ T u from the
    reel tensions along each arm's chord, split along the face's outward normal (−y)."""
    m = sim.model
    F = np.zeros(3)
    for r in range(4):
        end = traj.node_pos[k, m.payload_attach[r]]
        u = traj.robot_pos[k, r] - end
        F += traj.reel_tension[k, r] * u / np.linalg.norm(u)
    n = np.array([0.0, -1.0, 0.0])
    return F - (F @ n) * n, float(-(F @ n))


def test_a_payload_resting_on_a_face_under_a_steady_pull_does_not_slide():
    """Static friction (μs = 0.7): pressed onto the face by its arms (N ≈ 3.2 N, the arms 17° below
    level) and pulled aside by their imbalance (≈ 0.7 N, below μs N), the payload rests on its
    corners: from 0.3 s to 0.8 s its centre moves less than 5 µm; the truss's deformation stays
    below 1 µm (the stated bound)."""
    sim, traj, c = _resting([3.0, 3.0, 2.5, 2.5])
    k0 = int(np.searchsorted(traj.t, 0.3))
    loads = [_arm_loads(sim, traj, k) for k in range(k0, len(traj.t))]
    f_lat = float(np.linalg.norm(np.mean([f for f, _ in loads], axis=0)))
    f_n = float(np.mean([n for _, n in loads]))
    assert f_lat < 0.7 * f_n and f_n > 0.3, (f_lat, f_n)
    pos = [to_body(traj.target_pos[k], traj.target_quat[k], traj.payload_pos[k], traj.payload_quat[k])[0]
           for k in range(k0, len(traj.t))]
    assert max(np.linalg.norm(x - pos[0]) for x in pos) < 5e-6
    assert np.abs(pos[0] - c).max() < 1e-4  # where it was set (the mounts' settling moved it by 0.04 mm)
    assert traj.contact_count[k0:].min() == 4
    assert max(_deformation(sim.model, traj.node_pos[k]) for k in range(len(traj.t))) < 1e-6


def test_a_payload_pulled_harder_than_friction_holds_slides():
    """The control case: arms at 4, 4, 1, 1 N pull it aside by ≈ 4.7 N, beyond μs N ≈ 3 N: it slides
    toward the stronger arms (+z) until their pull, relaxed by the grip mounts' give, is within μs N
    (0.29 mm here, 60 times the resting case's bound)."""
    sim, traj, c = _resting([4.0, 4.0, 1.0, 1.0])
    f0, n0 = _arm_loads(sim, traj, 1)
    assert np.linalg.norm(f0) > 0.7 * n0, (f0, n0)
    x = to_body(traj.target_pos[-1], traj.target_quat[-1], traj.payload_pos[-1], traj.payload_quat[-1])[0]
    assert x[2] - c[2] > 1e-4


def test_a_payload_too_heavy_for_the_reels_is_refused():
    """The hold rule: mass × (payload.max_accel_m_s2 + |ω|² r) must not exceed robots × the reels'
    stall tension (4 × 150 N here): 2e4 kg at 0.1 m/s² needs 2000 N."""
    with pytest.raises(ProblemError) as info:
        _problem(**{"payload.mass_kg": 2e4})
    assert info.value.path == "payload.mass_kg" and "stall" in info.value.reason, str(info.value)
    assert "\n" not in str(info.value)


def test_a_goal_off_the_targets_surface_is_refused():
    with pytest.raises(ProblemError) as info:
        _problem(**{"payload.goal_point_m": [0.0, -0.7, 0.0]})
    assert info.value.path == "payload.goal_point_m" and "off the target's surface" in info.value.reason
    with pytest.raises(ProblemError) as info:  # on the face, but the footprint overhangs its edge
        _problem(**{"payload.goal_point_m": [0.5, -0.575, 0.0]})
    assert info.value.path == "payload.goal_point_m" and "leaves the target's face" in info.value.reason


def test_bad_payload_keys_name_their_path():
    with pytest.raises(ProblemError) as info:
        _problem(**{"payload.colour": "red"})
    assert info.value.path == "payload.colour" and info.value.reason.startswith("unknown key")
    with pytest.raises(ProblemError) as info:
        _problem(**{"payload.mass_kg": -1.0})
    assert info.value.path == "payload.mass_kg"
    with pytest.raises(ProblemError) as info:
        load_problem("paper_capture", {"payload.enabled": True})
    assert info.value.path == "tether.topology"


def test_the_payloads_pose_is_saved_in_the_trajectory_file(tmp_path):
    """payload_pos and payload_quat (LVLH, the best fit of the truss) round-trip through HDF5."""
    from tetheropt.sim.trajectory import Trajectory

    traj = Simulator(_problem()).run(duration_s=0.01)
    back = Trajectory.load(traj.save(tmp_path / "t.h5"))
    np.testing.assert_array_equal(back.payload_pos, traj.payload_pos)
    np.testing.assert_array_equal(back.payload_quat, traj.payload_quat)
    assert traj.payload_pos.shape == (len(traj.t), 3)


def test_the_peak_tension_is_the_tethers_not_the_payloads_bars():
    """peak_tension (and with it the metrics' max_tension_n) is the tether's: a payload whose truss
    is stretched by 0.1 mm carries its bars' Kelvin-Voigt force (eq. 1, kN in the stiff bars),
    which is its structure's load, not a tension of any arm: at the start the peak is the largest
    cord tension (the bars' 20 kN not in it), and at every sample at least that."""
    sim = Simulator(_problem())
    m, s = sim.model, sim.state
    pn = m.payload_nodes
    c = s.pos[pn].mean(axis=0)
    s.pos[pn] = c + (s.pos[pn] - c) * (1.0 + 1e-4 / np.linalg.norm(s.pos[pn] - c, axis=1).max())
    traj = sim.run(duration_s=0.001)
    bars, cords = m.bar != 0, m.bar == 0
    assert traj.tension[0, bars].max() > 1e3 * max(traj.tension[0, cords].max(), 1e-3)
    assert traj.peak_tension[0] == traj.tension[0, cords].max()
    assert np.all(traj.peak_tension >= traj.tension[:, cords].max(axis=1))


def test_a_payload_is_placed_on_its_marked_spot_by_reel_rates():
    """The placement: from 3 cm above the face, 3.6 cm aside and turned 6° from its goal, the plan
    (tetheropt.plan.place: the payload a cable-driven parallel robot, tensions within their bounds,
    a landing slower than 5 cm/s) flown by the reel-rate QP tracker (PlacementController) brings
    the payload to rest on the face within 1 cm and 2° of its goal pose (measured: 0.003 mm and
    0.02°), all four corners on the face. Every arm element stays below T_max = min(stall, grip
    strength, breaking load)/1.5 = 100 N all the way (measured 9 N) and every arm is taut within
    [T_min, T_max] once placed; the lower bound is not held all the way: as the first corner
    touches the face an arm drops below T_min for a few samples (6 of 400 here; bound 3 %,
    docs/servicing.md)."""
    from tetheropt.capture.placement import PlacementController
    from tetheropt.plan.place import face_frame, place, rotation_zyx
    from tetheropt.sim.payload import tension_bounds

    p = _problem(**{"sim.control_rate_hz": 100.0})
    origin, RF = face_frame(p)
    start_c = origin + RF @ np.array([0.03, -0.02, 0.102 + 0.03])
    start_R = RF @ rotation_zyx(0.0, 0.0, np.radians(6.0))
    sim = payload_docked(p, FRONT, start_c, start_R, tension_n=1.0)
    plan = place(p, sim)
    t_min, t_max = tension_bounds(p)
    T = np.asarray(plan.meta["tension_nodes_n"])
    assert plan.kind == "placement" and T.min() >= t_min - 1e-6 and T.max() <= t_max + 1e-6
    assert np.abs(plan.meta["reel_rate_nodes_m_s"]).max() <= p.reels.max_rate_m_s + 1e-6
    assert plan.meta["landing_speed_m_s"] <= 0.05 + 1e-9
    traj = sim.run(PlacementController(p, plan), duration_s=plan.t[-1] + 2.0)
    c, Rg = goal_pose(p)
    cb, Rb = to_body(traj.target_pos[-1], traj.target_quat[-1], traj.payload_pos[-1], traj.payload_quat[-1])
    angle = np.degrees(np.arccos(np.clip((np.trace(Rg.T @ Rb) - 1.0) / 2.0, -1.0, 1.0)))
    assert np.linalg.norm(cb - c) < 0.01 and angle < 2.0, (cb - c, angle)
    assert traj.contact_count[-1] == 4
    arms = sim.model.bar == 0
    assert traj.tension[:, arms].max() <= t_max and traj.peak_tension.max() <= t_max
    assert (traj.reel_tension < t_min).any(axis=1).mean() < 0.03
    placed = traj.t >= traj.t[-1] - 1.0
    assert traj.reel_tension[placed].min() >= t_min and traj.reel_tension[placed].max() <= t_max
    assert traj.grip[-1].tolist() == [1, 1, 1, 1]


def test_bars_push_and_cords_do_not():
    """Eq. 1 with a payload: a cord is slack in compression (a rope cannot push), the truss's bars
    follow Kelvin-Voigt both ways. With the network shrunk by 1 % about its centre at rest, every
    compressed bar pushes with k (L − l0) and every compressed cord carries nothing. The bars are
    the model's last elements (the explicit step finds them by index)."""
    sim = Simulator(_problem(**{"payload.position_m": [0.0, -4.0, 0.0]}))
    m, s = sim.model, sim.state
    E = m.edges.shape[0]
    bars = np.flatnonzero(m.bar)
    assert bars.size > 0 and np.array_equal(bars, np.arange(E - bars.size, E))
    c = s.pos.mean(axis=0)
    s.pos[:] = c + 0.99 * (s.pos - c)
    s.vel[:] = 0.0
    sim.energy_terms()  # evaluates the forces at the state: the tensions are refreshed
    i, j = m.edges[:, 0], m.edges[:, 1]
    L = np.linalg.norm(s.pos[j] - s.pos[i], axis=1)
    short = L < s.rest
    bar = m.bar != 0
    assert np.any(short & bar) and np.any(short & ~bar)
    assert np.all(s.tension[short & ~bar] == 0.0)
    sb = short & bar  # (elements on a reel have rest = inf and carry nothing)
    np.testing.assert_allclose(s.tension[sb], (m.EA[sb] / s.rest[sb]) * (L[sb] - s.rest[sb]), rtol=1e-9)
    assert np.all(s.tension[short & bar] < 0.0)
