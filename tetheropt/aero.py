"""Aerodynamic drag in the LVLH frame: the one definition of each drag law.

The air is at rest in the inertial frame (the atmosphere's co-rotation with the Earth is not
modelled), so in LVLH it flows past the reference orbit at ``−v_orbit ŷ``
(:func:`air_velocity_lvlh`, ``orbit.orbital_speed_m_s``); density ``ρ`` from ``aero.density_kg_m3``
(``"auto"``: ``orbit.atmosphere_density_kg_m3`` at the orbit's altitude, zero at GEO), uniform
over the formation. ``w = v − v_air`` is a body's velocity relative to the air.

- Bodies (the robots' shells, the target), at their centre of mass, no aerodynamic torque:
  ``a = −b |w| w`` with ``b = ½ ρ c_d A / m`` (:func:`body_drag_acceleration`). Two bodies at the
  same velocity feel the relative acceleration ``½ ρ |w|² Δ(c_d A / m)``: the differential drag
  of the relative motion.
- Tether elements of diameter ``d`` and length ``L`` along the unit vector ``ê``, with
  ``w⊥ = w − (w·ê) ê`` (:func:`tether_drag_force`, on the half element at a node,
  ``coef = ¼ ρ c_d d L``):
  ``"cross-flow"`` ``−coef |w⊥| w⊥`` (the normal component alone sets the dynamic pressure;
  magnitude ∝ sin²θ at angle θ to the flow); ``"paper"`` eq. 10, ``−coef |w| w⊥`` (speed ×
  normal velocity; ∝ sin θ).

Each function is written component by component, so that its arguments may be floats, numpy
arrays (leading axis: the component) or CasADi symbols; each returns a list of three. The
symbolic model (planner, tracker) uses them; the simulator's numba kernels are tested against
them.
"""

from __future__ import annotations

TETHER_DRAG_LAWS = ("cross-flow", "paper")


def air_velocity_lvlh(orbital_speed_m_s: float) -> tuple[float, float, float]:
    """The air's velocity in LVLH, ``(0, −v_orbit, 0)`` (module docstring)."""
    return (0.0, -float(orbital_speed_m_s), 0.0)


def body_drag_acceleration(v, v_air, b):
    """Drag acceleration ``−b |w| w`` of a body with velocity ``v`` in air moving at ``v_air``,
    ``b = ½ ρ c_d A / m`` (1/m)."""
    w = [v[0] - v_air[0], v[1] - v_air[1], v[2] - v_air[2]]
    s = (w[0] * w[0] + w[1] * w[1] + w[2] * w[2]) ** 0.5
    return [-b * s * w[0], -b * s * w[1], -b * s * w[2]]


def tether_drag_force(coef, v, v_air, e, law: str = "cross-flow"):
    """Drag force on the half of a tether element at a node of velocity ``v`` (``e`` the
    element's unit vector, ``coef = ¼ ρ c_d d L``): ``"cross-flow"`` ``−coef |w⊥| w⊥``, ``"paper"``
    (eq. 10) ``−coef |w| w⊥`` (module docstring)."""
    if law not in TETHER_DRAG_LAWS:
        raise ValueError(f"tether drag law must be one of {TETHER_DRAG_LAWS} (got {law!r})")
    w = [v[0] - v_air[0], v[1] - v_air[1], v[2] - v_air[2]]
    wp = w[0] * e[0] + w[1] * e[1] + w[2] * e[2]
    n = [w[0] - wp * e[0], w[1] - wp * e[1], w[2] - wp * e[2]]
    m = n if law == "cross-flow" else w
    s = (m[0] * m[0] + m[1] * m[1] + m[2] * m[2]) ** 0.5
    return [-coef * s * n[0], -coef * s * n[1], -coef * s * n[2]]


__all__ = ["TETHER_DRAG_LAWS", "air_velocity_lvlh", "body_drag_acceleration", "tether_drag_force"]
