"""Tether self-contact (``contact.self_contact``, tetheropt.sim.self_contact): two parts of one
chain thrown at each other do not pass through; the impulses conserve momentum; the audit closes
with their dissipation; the broad phase misses no pair."""

from __future__ import annotations

import math

import numpy as np
import pytest

from problem_errors import assert_error, load_error
from tetheropt.sim import self_contact as SC
from tetheropt.sim.model import P_SELF_CONTACT, P_SELF_MARGIN, compile_model
from tetheropt.validation.problems import base_problem, simulator

R_TETHER = 0.0005  # the default 1 mm cord's radius
A_EL, B_EL = (2, 3), (9, 10)  # the two elements that meet at the origin


def _thrown(self_contact: bool, angle_deg: float = 90.0, speed: float = 15.0, slide: float = 0.0,
            gap: float = 0.004, dt: float = 1e-5, duration: float = 1e-3):
    """A 13-node line (robots at its ends, at rest): nodes 1-4 along x at z < 0 moving +z at
    ``speed``, nodes 8-11 at ``angle_deg`` to them at z > 0 moving −z (and ``slide`` along x), the
    middle nodes slack between them. Elements 2-3 and 9-10 meet at the origin after gap / (2 speed)."""
    p = base_problem({"tether.topology": "line", "robots.count": 2, "tether.nodes": 13, "tether.arm_length_m": 1.2,
                      "sim.dt_s": dt, "sim.duration_s": duration, "sim.output_rate_hz": 1.0 / dt,
                      "contact.self_contact": self_contact})
    sim = simulator(p)
    z = 0.5 * gap + R_TETHER  # the centre lines start 2r + gap apart
    c, s = math.cos(math.radians(angle_deg)), math.sin(math.radians(angle_deg))
    pos, vel = np.zeros((13, 3)), np.zeros((13, 3))
    for q, x in enumerate([-0.15, -0.05, 0.05, 0.15]):
        pos[1 + q], vel[1 + q] = (x, 0.0, -z), (0.0, 0.0, speed)
        pos[8 + q], vel[8 + q] = (c * x, s * x, z), (slide, 0.0, -speed)
    pos[0], pos[12] = (-0.2, 0.0, -z), (0.2 * c, 0.2 * s, z)
    for q, f in enumerate([0.25, 0.5, 0.75]):
        pos[5 + q], vel[5 + q] = (1 - f) * pos[4] + f * pos[8], (1 - f) * vel[4] + f * vel[8]
    sim.state.pos[:], sim.state.vel[:] = pos, vel
    return sim, sim.run()


def _pair_geometry(tr):
    """Per sample: the signed volume (b0 − a0)·((a1 − a0) × (b1 − b0)) of the two elements, their
    distance and the closest points' parameters s, u."""
    P = tr.node_pos
    a0, a1, b0, b1 = P[:, A_EL[0]], P[:, A_EL[1]], P[:, B_EL[0]], P[:, B_EL[1]]
    vol = np.einsum("ij,ij->i", b0 - a0, np.cross(a1 - a0, b1 - b0))
    dist, s, u = np.zeros(len(P)), np.zeros(len(P)), np.zeros(len(P))
    for k in range(len(P)):
        s[k], u[k], gx, gy, gz = SC.segment_closest(*a0[k], *a1[k], *b0[k], *b1[k])
        dist[k] = math.sqrt(gx * gx + gy * gy + gz * gz)
    return vol, dist, s, u


@pytest.mark.parametrize("angle_deg, slide", [(90.0, 0.0), (25.0, 3.0)])
def test_thrown_segments_do_not_pass_through(angle_deg, slide):
    """Impenetrability: two elements closing at 30 m/s (0.3 mm a step against a 1 mm cord) never
    cross. Two segments pass through each other exactly when the signed volume of their
    tetrahedron changes sign while their closest points are inside both; here they stay inside
    (0 < s, u < 1), so the sign must hold in every output sample (every step), and the distance of
    the centre lines must not drop below the cord's diameter 2r (inelastic: they stay touching)."""
    sim, tr = _thrown(True, angle_deg, slide=slide)
    vol, dist, s, u = _pair_geometry(tr)
    inside = (s > 0.0) & (s < 1.0) & (u > 0.0) & (u < 1.0)
    assert inside.all()
    assert np.all(np.sign(vol) == np.sign(vol[0])), "the elements passed through each other"
    assert dist.min() > 2 * R_TETHER * (1 - 0.02), dist.min()
    assert dist[-1] < 2 * R_TETHER * 1.05, "an inelastic contact does not rebound"
    assert sim.state.scratch["sc_info"][SC.SC_IMPULSES] > 0


def test_without_self_contact_the_segments_pass_through():
    """The control case: with ``contact.self_contact = false`` the same throw crosses (the signed
    volume changes sign with the closest points inside both elements)."""
    _, tr = _thrown(False)
    vol, dist, s, u = _pair_geometry(tr)
    flips = np.nonzero(np.sign(vol[1:]) != np.sign(vol[:-1]))[0]
    assert flips.size == 1
    k = flips[0]
    assert 0.0 < s[k] < 1.0 and 0.0 < u[k] < 1.0
    assert dist.min() < 2 * R_TETHER * 0.5


def test_impulses_conserve_momentum_and_the_audit_closes():
    """Newton's third law and the energy audit: without target, air or orbit the contact
    impulses are internal, so the total linear momentum Σ m v, and the angular momentum Σ m x × v
    (each impulse acts along the line through the closest points), keep their initial values to
    round-off; the kinetic energy they remove is ``dissipated_self_contact`` (> 0, an inelastic
    catch) and the balance ΔE = −Σ dissipated closes to 1e-3 of it."""
    _, tr = _thrown(True, 25.0, slide=3.0)
    m = tr.node_mass[None, :, None]
    p = (m * tr.node_vel).sum(axis=1)
    L = (m * np.cross(tr.node_pos, tr.node_vel)).sum(axis=1)
    scale = float((tr.node_mass * np.linalg.norm(tr.node_vel[0], axis=1)).sum())
    assert np.abs(p - p[0]).max() < 1e-12 * scale
    assert np.abs(L - L[0]).max() < 1e-12 * scale
    diss = tr.energy["dissipated_self_contact"]
    assert diss[-1] > 0.1 * tr.total_energy()[0]
    assert np.abs(tr.energy_residual()).max() < 1e-3 * diss[-1]


def test_broad_phase_lists_every_near_pair():
    """Completeness of the Verlet list: every pair of elements that share no node and whose
    distance is below 2r + margin (brute force over all pairs) is listed, for a crumpled chain."""
    p = base_problem({"tether.topology": "line", "robots.count": 2, "tether.nodes": 60, "tether.arm_length_m": 1.0})
    m = compile_model(p, check_dt=False)
    rng = np.random.default_rng(1)
    pos = np.cumsum(rng.normal(scale=0.01, size=(60, 3)), axis=0)  # a random walk: many near pairs
    w = SC.scratch_arrays(60, m.edge_count)
    host = np.full(60, -1, np.int64)
    rest = m.rest_length0.copy()
    margin = m.prm[P_SELF_MARGIN]
    assert not SC.build_pairs(pos, m.edges, rest, m.bar, host, R_TETHER + 0.5 * margin, w["sc_pairs"], w["sc_node"],
                              w["sc_elem"], w["sc_order"], w["sc_info"])
    listed = {tuple(sorted(q)) for q in w["sc_pairs"][:int(w["sc_info"][SC.SC_PAIRS])]}
    near = set()
    for a, (i, j) in enumerate(m.edges):
        for b, (k, l) in enumerate(m.edges[a + 1:], a + 1):
            if {i, j} & {k, l}:
                continue
            *_, gx, gy, gz = SC.segment_closest(*pos[i], *pos[j], *pos[k], *pos[l])
            if math.sqrt(gx * gx + gy * gy + gz * gz) < 2 * R_TETHER + margin:
                near.add((a, b))
    assert len(near) > 20
    assert near <= listed


def test_self_contact_key():
    """``contact.self_contact``: on by default (off for a tether without two elements apart), a
    boolean; unknown keys and bad values are refused naming the key."""
    assert base_problem({}).contact.self_contact is True
    line = {"tether.topology": "line", "robots.count": 2, "tether.nodes": 5}
    assert compile_model(base_problem(line)).prm[P_SELF_CONTACT] == 1.0
    assert compile_model(base_problem({**line, "contact.self_contact": False})).prm[P_SELF_CONTACT] == 0.0
    assert_error(load_error({}, {"contact.self_contact": "maybe"}), "contact.self_contact", "boolean")
    assert_error(load_error({}, {"contact.self_contacts": True}), "contact.self_contacts", "unknown key")
