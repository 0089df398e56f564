"""Tether and body materials (paper §3.1, §4).

Values are nominal datasheet figures; a problem file can override any of them. The tether's
``damping_ratio`` is ξ of eq. 3. ``poisson_ratio`` and ``youngs_modulus_pa`` also feed the Hertz
stiffness of eqs. 5-6 when ``contact.stiffness = "hertz"``.

Eq. 3's ξ is a property of the paper's mesh, not of the fibre alone: d = 2ξ√(m_e k) = 2ξA√(ρE)
for every element, so the viscosity η = d l_e / A it stands for grows with the element length.
:data:`PAPER_ELEMENT_LENGTH_M` is the element that ξ = 0.3 was stated on; the material damping
form (``tether.damping_model = "material"``) takes η = 2ξ l_p √(ρE) from it.
"""

from __future__ import annotations

from dataclasses import dataclass

from .errors import ProblemError


@dataclass(frozen=True)
class Material:
    name: str
    youngs_modulus_pa: float
    density_kg_m3: float
    poisson_ratio: float
    damping_ratio: float = 0.0  # ξ of eq. 3; meaningful for tethers
    strength_pa: float = float("inf")  # breaking stress of a tether fibre


MATERIALS: dict[str, Material] = {
    # Paper §4: "Technora ... Young's modulus 25 GPa, damping ratio 0.3, density 1390 kg/m^3".
    # Strength: Teijin datasheet 3.4 GPa fibre tenacity, derated to 3.0 GPa for a braided cord.
    "technora": Material("technora", 25e9, 1390.0, 0.35, 0.3, 3.0e9),
    # Dyneema SK75 (UHMWPE) fibre: E ~ 109-132 GPa, 3.6 GPa, 975 kg/m^3.
    "dyneema": Material("dyneema", 116e9, 975.0, 0.35, 0.3, 3.6e9),
    # Kevlar 49: E 112 GPa, 3.0 GPa, 1440 kg/m^3.
    "kevlar": Material("kevlar", 112e9, 1440.0, 0.36, 0.3, 3.0e9),
    # Bodies (robots' shells and the target's skin) for the Hertz law of eqs. 5-6.
    "aluminium": Material("aluminium", 70e9, 2700.0, 0.33),
    "cfrp": Material("cfrp", 70e9, 1600.0, 0.3),
    "steel": Material("steel", 200e9, 7850.0, 0.29),
}

# Paper §4: 2 m arms of 30 elements each (121 nodes on the X net): the element on which eq. 3's ξ is given
PAPER_ELEMENT_LENGTH_M = 2.0 / 30.0

TETHER_MATERIALS = ("technora", "dyneema", "kevlar", "custom")
BODY_MATERIALS = ("aluminium", "cfrp", "steel")


def material(name: str, path: str = "material") -> Material:
    """Look a material up by name; unknown names list the valid ones."""
    try:
        return MATERIALS[name]
    except KeyError:
        raise ProblemError(path, f"unknown material {name!r} (known: {', '.join(sorted(MATERIALS))})") from None
