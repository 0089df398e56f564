"""Energy: conservation with every damping off, and the audit ΔE = work in − dissipated."""

from __future__ import annotations

import math

import numpy as np

from ..check import Check, contact_note, make_check
from ..problems import capture_problem, shipped_problem, simulator


def _conservative_drift(segments: bool, dt: float):
    p = capture_problem(**{"tether.damping_ratio": 0.0, "friction.static": 0.0, "friction.dynamic": 0.0,
                           "contact.restitution": 1.0, "contact.damping_model": "lankarani-nikravesh",
                           "contact.segments": segments, "sim.dt_s": dt, "sim.duration_s": 0.6})
    sim = simulator(p)
    traj = sim.run()
    E = traj.total_energy()
    return float(np.abs(E - E[0]).max() / E[0]), sim.model.stable_dt_s, traj


def _conservative_case(name: str, segments: bool) -> Check:
    h = 1e-6
    drift, h_max, traj = _conservative_drift(segments, h)
    drift4, _, _ = _conservative_drift(segments, 4 * h)
    # symplectic Euler conserves a modified energy H̃ with |E − H̃| ≤ ½ h |F·v| ≤ ½ h ω E per mode,
    # so |E(t) − E(0)| ≤ h ω_max E, bounded for all t (no secular drift); ω_max = 2 / h_max.
    # An integrator error is O(h): 4× the step must give about 4× the error (≥ 2× required).
    bound = 2.0 * h / h_max
    ratio = drift4 / drift if drift > 0 else math.inf
    converges = drift < 1e-9 or ratio >= 2.0
    seg = "node and segment (capsule) contacts" if segments else "node contacts only (contact.segments = false)"
    return make_check(name,
                      "mechanical energy conserved with damping off (tether ξ=0, e=1 → χ=0, μ=0, no grip;"
                      f" {seg}): max|E−E0|/E0 ≤ h ω_max, the O(h) energy error bound of symplectic Euler,"
                      " and the error is O(h) (4× the step, ≈ 4× the error)",
                      drift, 0.0, bound, "rel",
                      f"h = {h:.3g} s, ω_max = {2 / h_max:.4g} rad/s; drift at 4h / drift at h = {ratio:.3g}"
                      f" (O(h): ≈ 4, required ≥ 2); {contact_note(traj)};"
                      f" peak contact potential {traj.energy['contact_potential'].max():.3g} J",
                      extra_ok=converges)


def check_energy_conservative() -> Check:
    """With all damping off, total mechanical energy stays within symplectic Euler's h ω_max."""
    return _conservative_case("energy_conservative", True)


def check_energy_conservative_nodes() -> Check:
    """The same, tether segments not colliding (node contacts only)."""
    return _conservative_case("energy_conservative_nodes", False)


def _audit_case(name: str, segments: bool, physical: bool = False) -> Check:
    """The paper-like capture's audit, held to 0.1 % of E0 without the energy of contact episodes
    that start or end at a depth (``work_switching``, the penalty model's onset error); the
    residual with that energy counted is printed beside it. The replication variant (K = 500)
    sinks nodes cm deep and sends segments through the cube's edge regions; the physical variant
    (stiff Hertz contact) is µm deep."""
    over = {"tether.nodes": 21, "sim.duration_s": 0.6, "contact.segments": segments}
    if not physical:
        over["sim.dt_s"] = 2e-5
    p = shipped_problem("paper_capture_physical" if physical else "paper_capture", over)
    traj = simulator(p).run()
    E0 = traj.total_energy()[0]
    res_plain = float(np.abs(traj.energy_residual()).max() / E0)
    res_credit = float(np.abs(traj.energy_residual(credit_switching=True)).max() / E0)
    e = traj.energy
    diss = sum(e[k][-1] for k in ("dissipated_tether", "dissipated_contact", "dissipated_friction",
                                  "dissipated_grip"))
    seg = "" if segments else ", contact.segments = false"
    return make_check(name,
                      f"energy audit of the {'physical' if physical else 'paper-like'} capture ('x', 21 nodes, 15 m/s,"
                      f" HCW, drag, damping, friction, grips{seg}) closes without the contact-switching energy:"
                      " max|ΔE − (W_in − D)| / E0 ≤ 0.1 %",
                      res_plain, 0.0, 1e-3, "rel",
                      f"E0 = {E0:.4g} J, dissipated {diss:.4g} J ({diss / E0:.1%}), work of orbit terms"
                      f" {e['work_orbit'][-1]:.3g} J, drag {e['work_drag'][-1]:.3g} J; contact switching"
                      f" {e['work_switching'][-1]:.3g} J; residual {res_plain:.3g} without it,"
                      f" {res_credit:.3g} with it")


def check_energy_audit() -> Check:
    """Paper-like case (drag, HCW, damping, friction, grips): ΔE = work in − dissipated."""
    return _audit_case("energy_audit", True)


def check_energy_audit_physical() -> Check:
    """The physical variant's audit (dt 1 µs), the same test under the stiff contact."""
    return _audit_case("energy_audit_physical", True, physical=True)


def check_energy_audit_nodes() -> Check:
    """The same audit with tether segments not colliding (node contacts only)."""
    return _audit_case("energy_audit_nodes", False)
