"""Normal contact: the restitution of each damping law, segment contact counted once."""

from __future__ import annotations

import math

import numpy as np

from ...errors import TetheroptError
from ..check import Check, make_check
from ..problems import base_problem, shipped_problem, simulator


def bounce_simulator(law: str, e: float, v: float = 2.0):
    """A 0.1 m frictionless sphere 5 mm off a fixed 1 m cube's −y face, flying at it at ``v``
    (K = 1e6, restitution ``e`` under damping law ``law``), for 0.06 s: its simulator."""
    p = base_problem({"tether.topology": "none", "tether.nodes": 1, "robots.count": 1, "robots.radius_m": 0.1,
                      "target.shape": "box", "target.size_m": 1.0, "target.mass_kg": 1e9,
                      "friction.static": 0.0, "friction.dynamic": 0.0,
                      "contact.stiffness": 1e6, "contact.restitution": e, "contact.damping_model": law,
                      "initial.velocity_m_s": [0.0, v, 0.0],  # sizes the contact time-step check
                      "sim.dt_s": 1e-5, "sim.duration_s": 0.06, "sim.output_rate_hz": 1000.0})
    sim = simulator(p)
    sim.state.pos[0] = [0.0, -0.5 - 0.1 - 0.005, 0.0]
    sim.state.vel[0] = [0.0, v, 0.0]
    return sim


def _bounce(law: str, e: float, v: float = 2.0):
    sim = bounce_simulator(law, e, v)
    traj = sim.run()
    rel_before = v
    rel_after = -(traj.node_vel[-1, 0, 1] - traj.target_vel[-1, 1])
    if traj.contact_count[-1] != 0:
        raise TetheroptError(f"restitution case ({law}, e = {e}): still in contact at the end of the bounce")
    return rel_after / rel_before, sim.problem


def _restitution_case(law: str, e: float = 0.3, others: tuple = (0.5, 0.8)) -> Check:
    from ...sim.contact_laws import hysteresis_factor, restitution_of

    rows = []
    for ei in (e, *others):
        measured, p = _bounce(law, ei)
        n = p.contact.exponent
        chi = hysteresis_factor(law, ei, n)
        rows.append((ei, measured, restitution_of(chi, n), chi))
    _, measured, predicted, chi = rows[0]
    ok = all(abs(m - q) <= 0.01 * q for _, m, q, _ in rows)
    name = "restitution_" + law.replace("-", "_")
    return make_check(name,
                      f"rebound/impact speed of a sphere on a fixed face ({law}, requested e = {e}) equals the"
                      f" law's own restitution restitution_of(χ = {chi:.4g}, n = {n:g}), within 1 %",
                      measured, predicted, 0.01 * predicted, "1",
                      "; ".join(f"e = {ei}: measured {m:.4f}, law predicts {q:.4f} (misses e by {(q - ei) / ei:+.1%})"
                                for ei, m, q, _ in rows),
                      extra_ok=ok)


def check_restitution_calibrated() -> Check:
    return _restitution_case("calibrated")


def check_restitution_flores() -> Check:
    return _restitution_case("flores")


def check_restitution_lankarani_nikravesh() -> Check:
    return _restitution_case("lankarani-nikravesh")


def chain_on_face(segments: bool, tilt: float, shift_m: float = 0.0, depth_m: float = 3e-4):
    """A 7-node chain (tiny robots at its ends) on the cube's −y face at ``depth_m``, turned by
    ``tilt`` about z, shifted along x, at rest, after one step: its simulator."""
    p = shipped_problem("paper_capture_physical", {
        "tether.topology": "line", "robots.count": 2, "tether.nodes": 7, "tether.arm_length_m": 0.3,
        "robots.radius_m": 0.0005, "robots.mass_kg": 1e-3, "robots.grip": False,
        "contact.segments": segments, "aero.density_kg_m3": 0.0, "orbit.dynamics": "free"})
    sim = simulator(p)
    order = [int(sim.model.robot_nodes[0])]
    while len(order) < sim.model.node_count:
        last = order[-1]
        order.append(next(int(b if a == last else a) for a, b in sim.model.edges
                          if last in (a, b) and int(b if a == last else a) not in order))
    xs = np.linspace(-0.3, 0.3, len(order)) + shift_m
    y0 = -0.5 * p.target.size_m - 0.5 * p.tether.diameter_m + depth_m
    for k, n in enumerate(order):
        sim.state.pos[n] = [xs[k] * math.cos(tilt), y0 + xs[k] * math.sin(tilt), 0.0]
    sim.state.vel[:] = 0.0
    sim.state.rest[:] = 1.0001 * (xs[1] - xs[0])
    sim.advance(1)  # one raw substep: the contact forces of this configuration
    return sim


def _chain_on_face(segments: bool, tilt: float, shift_m: float = 0.0, depth_m: float = 3e-4):
    """:func:`chain_on_face`'s (normal force on the target, contacts)."""
    from ...sim.kernels import K_CONTACTS

    sim = chain_on_face(segments, tilt, shift_m, depth_m)
    return float(np.linalg.norm(sim.state.scratch["tload"][:3])), int(sim.state.peaks[K_CONTACTS])


def check_segment_once() -> Check:
    """A chain lying on a face gets the same normal force with segment contact on as with it off."""
    worst, rows = 0.0, []
    for tilt in (0.0, 1e-9, 1e-6, 1e-3):
        on, c_on = _chain_on_face(True, tilt)
        off, c_off = _chain_on_face(False, tilt)
        worst = max(worst, abs(on / off - 1.0))
        rows.append(f"tilt {tilt:g}: {on:.5g} N / {off:.5g} N ({c_on} / {c_off} contacts)")
    # handover: the chain slides over the +x edge in 0.1 mm steps; no jump between neighbours
    shifts = 0.275 + 1e-4 * np.arange(80)
    forces = np.array([_chain_on_face(True, 0.0, s)[0] for s in shifts])
    jump = float((np.abs(np.diff(forces)) / forces[1:]).max())
    return make_check("segment_once",
                      "segment contact counted once: a chain lying on a face (tilts 0-1e-3 rad) gets the"
                      " normal force of node contacts alone (relative difference), and sliding its end over an"
                      " edge in 0.1 mm steps changes the force by < 5 % a step",
                      worst, 0.0, 0.02, "rel",
                      "; ".join(rows) + f"; largest step change over the edge {jump:.2%}",
                      extra_ok=jump < 0.05)
