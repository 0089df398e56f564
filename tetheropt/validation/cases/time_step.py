"""The stable-step bound of the integrator and its refusal of a larger sim.dt_s."""

from __future__ import annotations

import math

import numpy as np

from ...errors import ProblemError
from ..check import Check, make_check
from ..problems import base_problem, simulator_unchecked


def check_dt_bound() -> Check:
    """The refused-step bound equals the two-mass line's 2(√(1+ζ²) − ζ)/ω, and is the true limit."""
    from ...sim.model import compile_model

    o = {"tether.topology": "line", "tether.nodes": 2, "robots.count": 2, "tether.arm_length_m": 1.0,
         "robots.mass_kg": 1e-3, "tether.damping_ratio": 0.3, "sim.dt_s": 1e-7,
         "sim.output_rate_hz": 1.0, "sim.control_rate_hz": 1.0, "sim.duration_s": 0.05}
    p = base_problem(o)
    m = compile_model(p)
    mass = m.node_mass[0]
    k = m.EA[0] / m.rest_length0[0]
    w = math.sqrt(2.0 * k / mass)
    z = m.damping[0] / math.sqrt(2.0 * k * mass)
    expected = 2.0 * (math.sqrt(1.0 + z * z) - z) / w
    bound = m.stable_dt_s
    # refusal: a step 1 % above the bound is a ProblemError naming sim.dt_s and the bound
    refused = False
    try:
        compile_model(p.with_overrides({"sim.dt_s": 1.01 * bound}))
    except ProblemError as exc:
        refused = exc.path == "sim.dt_s" and f"{bound:.3g}" in str(exc)
    compile_model(p.with_overrides({"sim.dt_s": 0.99 * bound}))  # accepted
    # the bound is the real stability limit: opposite thrusts hold the line taut at s = F/k; the
    # released line settles there below the bound and keeps oscillating (limit cycle) above it
    F = 0.01
    settle = {}
    for f in (0.98, 1.02):
        sim = simulator_unchecked(p.with_overrides({"sim.dt_s": f * bound}))
        s = sim.state
        u = (s.pos[1] - s.pos[0]) / np.linalg.norm(s.pos[1] - s.pos[0])
        s.thrust[0], s.thrust[1] = -F * u, F * u
        sim.advance(6000)  # raw substeps, no divergence check: an unstable run is the point here
        settle[f] = float(abs(np.linalg.norm(s.pos[1] - s.pos[0]) - m.rest_length0[0] - F / k) / (F / k))
    stable = settle[0.98] < 1e-3 and settle[1.02] > 0.1
    return make_check("dt_bound",
                      "stable-step bound of a 2-mass line equals 2(√(1+ζ²) − ζ)/ω, ω = √(2k/m); a larger"
                      " sim.dt_s is refused (ProblemError naming sim.dt_s and the bound)",
                      bound * 1e6, expected * 1e6, 1e-9 * expected * 1e6, "µs",
                      f"ζ = {z:.4f}, ω = {w:.5g} rad/s; refused at 1.01×: {refused}; |s − F/k|/(F/k) after 6000"
                      f" steps: {settle[0.98]:.2g} at 0.98×, {settle[1.02]:.2g} at 1.02× the bound",
                      extra_ok=refused and stable)
