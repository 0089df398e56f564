"""The tether's element damping: eq. 3 (``tether.damping_model = "paper"``) against the
Kelvin-Voigt material form (``"material"``, σ = Eε + ηε̇, so d = ηA/l for an element of rest
length l), measured on free lines of 31, 61 and 121 nodes.

The free line: two light end masses (robots of 5 % of the tether's mass) on a straight 2 m line,
held taut by equal and opposite thrusts F (a uniform tension F at rest), stretched 20 % beyond
that and released; no contact, no drag, free space (no orbit). For a taut line the law is linear:
M ÿ + D ẏ + K y = 0 with K, D the chain's Laplacians of k = EA/l and d. Where d/k is the same for
every element, D = (d/k) K, the modes of (M, K) decouple D too, and mode j decays at
σ_j = ζ_j ω_j = (d/(2k)) ω_j². Eq. 3 (d = 2ξ√(m_e k) = 2ξA√(ρE)) gives d/k = 2ξ l √(ρ/E): the rate
grows with the element length. The material form gives d/k = η/E whatever l: the rate is the
continuum Kelvin-Voigt bar's η ω²/(2E) as the mesh converges.

The lowest axial mode's coordinate q₁ = φ₁ᵀ M y (φ₁ M-normalised) is read from the simulator's
positions; it is an exact damped oscillation of the integrator's linear map, so the two-term
recurrence q[k+1] = a₁ q[k] + a₂ q[k−1] fitted to it gives its decay e^{−2σΔ} = −a₂ with no
envelope or window error (the symplectic-Euler map's own rate is σ(1 + O(σh)), σh < 1e-3 here).
"""

import math

import numpy as np
import pytest
from scipy.linalg import eigh
from scipy.optimize import brentq

from tetheropt.errors import ProblemError
from tetheropt.materials import PAPER_ELEMENT_LENGTH_M
from tetheropt.problem import load_problem
from tetheropt.sim import Command, Simulator
from tetheropt.sim.model import compile_model
from tetheropt.validation.problems import base_problem

LINE_M = 2.0  # on 31 nodes its elements are the paper's (2 m / 30)
ALPHA = 0.05  # each end mass / the tether's mass
STRAIN = 1e-3  # the tension the thrusts hold: F = STRAIN × EA
OVER = 0.2  # released at (1 + OVER) × that strain
DURATION_S = 0.012  # 11-13 periods of the lowest mode (0.94 ms)
RATE_TOL = 0.01  # measured against predicted rates: the integrator's O(σh) < 1e-3, lumped mass in the prediction


def _line_problem(nodes: int, form: str, dt: float | None = None):
    base = base_problem({"tether.topology": "line", "tether.nodes": nodes, "tether.arm_length_m": LINE_M,
                         "robots.count": 2, "tether.damping_model": form})
    t = base.tether
    over = {"robots.mass_kg": ALPHA * t.rho_kg_m3 * t.area_m2 * LINE_M,
            "robots.max_thrust_n": 2.0 * STRAIN * t.E_pa * t.area_m2}
    p = base.with_overrides(over)
    if dt is None:  # 0.9 of the explicit step's stability bound (the material form's shrinks as l²)
        dt = 0.9 * compile_model(p, check_dt=False).stable_dt_s
    return p.with_overrides({"sim.dt_s": dt, "sim.output_rate_hz": min(1000.0, 1.0 / dt)})


def _lowest_mode(model):
    """(ω₁, φ₁) of the taut chain: M = the lumped node masses (robots included), K = k Laplacian."""
    n = model.node_count
    K = np.zeros((n, n))
    for (i, j), EA, l in zip(model.edges, model.EA, model.rest_length0):
        k = EA / l
        K[i, i] += k
        K[j, j] += k
        K[i, j] -= k
        K[j, i] -= k
    w2, vec = eigh(K, np.diag(model.node_mass))
    return math.sqrt(w2[1]), vec[:, 1]  # w2[0] = 0: the rigid translation


def _damping_over_stiffness(p) -> float:
    """d/k of every element of ``p``'s line, from the tether's values: eq. 3 or σ = Eε + ηε̇."""
    t = p.tether
    l = LINE_M / (p.tether.nodes - 1)
    k = t.E_pa * t.area_m2 / l
    if t.damping_model == "paper":
        return 2.0 * t.xi * math.sqrt(t.rho_kg_m3 * t.area_m2 * l * k) / k  # eq. 3, m_e = ρAl
    return t.viscosity * t.area_m2 / l / k  # d = ηA/l


def free_line_decay(nodes: int, form: str) -> dict:
    """Release the pre-stretched free line and measure its lowest axial mode's decay rate."""
    p = _line_problem(nodes, form)
    sim = Simulator(p)
    m, s = sim.model, sim.state
    h = p.sim.dt_s
    a, b = s.pos[m.robot_nodes[0]].copy(), s.pos[m.robot_nodes[1]].copy()
    u = (b - a) / np.linalg.norm(b - a)
    c = 0.5 * (a + b)
    F = STRAIN * float(m.EA[0])
    eq = c + (1.0 + F / float(m.EA[0])) * (s.pos - c)  # the equilibrium: every element at F
    s.pos[:] = c + (1.0 + (1.0 + OVER) * F / float(m.EA[0])) * (s.pos - c)
    s.vel[:] = 0.0
    s.thrust[:] = np.array([-F * u, F * u])  # held by advance (within robots.max_thrust_n)
    w1, phi = _lowest_mode(m)
    every = max(1, int(round(2.0 * math.pi / w1 / 40.0 / h)))  # ~40 samples a period
    n_samples = int(DURATION_S / (every * h))
    q = np.empty(n_samples + 1)
    t_min = math.inf
    d_e = _damping_over_stiffness(p) * float(m.EA[0]) / float(m.rest_length0[0])
    i, j = m.edges[:, 0], m.edges[:, 1]
    for k in range(n_samples + 1):
        if k:
            assert sim.advance(every) >= 0
        y = (s.pos - eq) @ u
        q[k] = phi @ (m.node_mass * y)
        r = s.pos[j] - s.pos[i]
        L = np.linalg.norm(r, axis=1)
        rate = np.einsum("ea,ea->e", s.vel[j] - s.vel[i], r) / L
        t_min = min(t_min, float((m.EA / m.rest_length0 * (L - m.rest_length0) + d_e * rate).min()))
    A = np.stack([q[1:-1], q[:-2]], axis=1)
    (a1, a2), *_ = np.linalg.lstsq(A, q[2:], rcond=None)
    delta = every * h
    sigma = -math.log(-a2) / (2.0 * delta)
    predicted = 0.5 * _damping_over_stiffness(p) * w1 ** 2
    return dict(sigma=sigma, predicted=predicted, omega=w1, dt=h, min_tension=t_min, F=F, problem=p,
                decayed=abs(q[-1]) / abs(q).max())


def continuum_lowest_omega(p) -> float:
    """ω₁ of the continuum bar (length L, wave speed √(E/ρ)) with end masses α ρAL at both ends:
    u = cos βx − αβL sin βx, u'(L) EA = m ω² u(L) ⇒ (α²z² − 1) sin z − 2αz cos z = 0, z = βL."""
    t = p.tether
    alpha = p.robots.mass_kg / (t.rho_kg_m3 * t.area_m2 * LINE_M)
    f = lambda z: (alpha ** 2 * z ** 2 - 1.0) * math.sin(z) - 2.0 * alpha * z * math.cos(z)
    zs = np.linspace(1e-3, math.pi, 2000)
    fz = [f(z) for z in zs]
    k = next(n for n in range(len(zs) - 1) if fz[n] * fz[n + 1] <= 0.0)
    z = brentq(f, zs[k], zs[k + 1], xtol=1e-14)
    return z * math.sqrt(t.E_pa / t.rho_kg_m3) / LINE_M


@pytest.fixture(scope="module")
def decays():
    return {(n, form): free_line_decay(n, form) for form in ("paper", "material") for n in (31, 61, 121)}


def _report(decays):
    return "; ".join(f"{form} {n}: σ = {d['sigma']:.5g}/s (predicted {d['predicted']:.5g}, dt {d['dt'] * 1e6:.3g} µs)"
                     for (n, form), d in decays.items())


def test_free_line_stays_taut_and_decays(decays):
    """The measurement's premise: the line never goes slack (T > 0, the law is linear) and the
    lowest mode decays measurably over the run."""
    for (n, form), d in decays.items():
        assert d["min_tension"] > 0.1 * d["F"], (n, form, d["min_tension"])
        assert d["decayed"] < 0.9, (n, form, d["decayed"])


def test_paper_form_decay_follows_eq3_modal_rate(decays):
    """Eq. 3: each mode decays at σ₁ = (d/(2k)) ω₁² with d/k = 2ξ l √(ρ/E), the measured rate
    matches it on every mesh, and so doubles as the elements' length doubles (σ × (n − 1) ∝ ω₁²)."""
    for n in (31, 61, 121):
        d = decays[(n, "paper")]
        assert d["sigma"] == pytest.approx(d["predicted"], rel=RATE_TOL), _report(decays)
    # the mesh changes the material: the rate scales with the element length (ω₁ within 0.1 %)
    s = {n: decays[(n, "paper")]["sigma"] * (n - 1) / decays[(n, "paper")]["omega"] ** 2 for n in (31, 61, 121)}
    assert max(s.values()) / min(s.values()) - 1.0 < RATE_TOL, _report(decays)
    assert decays[(31, "paper")]["sigma"] / decays[(121, "paper")]["sigma"] > 3.9, _report(decays)


def test_material_form_decay_is_the_same_on_every_mesh(decays):
    """σ = Eε + ηε̇: d/k = η/E on every element, σ₁ = (η/(2E)) ω₁²: the measured rates at 31, 61
    and 121 nodes agree within 5 %, each matches its modal prediction, and the finest one the
    continuum Kelvin-Voigt bar's η ω₁²/(2E) (ω₁ of the bar with its end masses)."""
    rates = [decays[(n, "material")]["sigma"] for n in (31, 61, 121)]
    assert max(rates) / min(rates) - 1.0 < 0.05, _report(decays)
    for n in (31, 61, 121):
        d = decays[(n, "material")]
        assert d["sigma"] == pytest.approx(d["predicted"], rel=RATE_TOL), _report(decays)
    p = decays[(121, "material")]["problem"]
    wc = continuum_lowest_omega(p)
    continuum = p.tether.viscosity * wc ** 2 / (2.0 * p.tether.E_pa)
    assert decays[(121, "material")]["sigma"] == pytest.approx(continuum, rel=RATE_TOL), (continuum, _report(decays))


def test_both_forms_agree_on_the_paper_element(decays):
    """η defaults to eq. 3's at the paper's element (2 m / 30): on 31 nodes of a 2 m line the two
    forms are one law (the same d per element, the same measured rate)."""
    assert LINE_M / 30 == pytest.approx(PAPER_ELEMENT_LENGTH_M, rel=1e-15)
    mp, mm = (compile_model(decays[(31, f)]["problem"]) for f in ("paper", "material"))
    assert np.allclose(mp.damping, mm.damping, rtol=1e-14, atol=0.0)
    assert decays[(31, "material")]["sigma"] == pytest.approx(decays[(31, "paper")]["sigma"], rel=1e-9)


def test_material_form_converges_to_the_continuum_rate_at_241_nodes():
    """σ = Eε + ηε̇ on a mesh 8× finer than the paper's element (its explicit step shrinks as l²:
    0.18 µs): the modal and the continuum rate η ω₁²/(2E) hold there too."""
    d = free_line_decay(241, "material")
    p = d["problem"]
    continuum = p.tether.viscosity * continuum_lowest_omega(p) ** 2 / (2.0 * p.tether.E_pa)
    assert d["sigma"] == pytest.approx(d["predicted"], rel=RATE_TOL)
    assert d["sigma"] == pytest.approx(continuum, rel=RATE_TOL)


# ------------------------------------------------------------------- the element law itself

def test_element_damping_of_each_form():
    """Eq. 3: d = 2ξ√(m_e k) (m_e = ρAl, k = EA/l) is the same for every element length; the
    material form's d = ηA/l, with η = 2ξ l_p √(ρE) at the paper's element l_p unless
    ``tether.viscosity_pa_s`` sets it; the simulator's model and the planner's reduced tether
    read the same law."""
    from tetheropt.symbolic.model import FormationModel

    paper = load_problem("paper_capture")
    t = paper.tether
    A = t.area_m2
    for l in (PAPER_ELEMENT_LENGTH_M, 2.0 / 7.0, 0.01):
        k = t.E_pa * A / l
        assert t.element_damping_n_s_m(l) == pytest.approx(2.0 * t.xi * math.sqrt(t.rho_kg_m3 * A * l * k), rel=1e-14)
    mat = paper.with_overrides({"tether.damping_model": "material"}).tether
    assert mat.viscosity == pytest.approx(2.0 * t.xi * PAPER_ELEMENT_LENGTH_M * math.sqrt(t.rho_kg_m3 * t.E_pa))
    for l in (PAPER_ELEMENT_LENGTH_M, 2.0 / 7.0, 0.01):
        assert mat.element_damping_n_s_m(l) == pytest.approx(mat.viscosity * A / l, rel=1e-14)
    assert mat.retardation_s == pytest.approx(mat.viscosity / t.E_pa) and t.retardation_s == 0.0
    # the equivalent viscosity η = d l/A of eq. 3 grows with the element: 30/7 = 4.3× at 29 nodes against 121
    eta = {n: t.element_damping_n_s_m(1.0) * (2.0 / ((n - 1) // 4)) / A for n in (29, 121)}
    assert eta[29] / eta[121] == pytest.approx(30.0 / 7.0)
    set_eta = paper.with_overrides({"tether.damping_model": "material", "tether.viscosity_pa_s": 1e5}).tether
    assert set_eta.element_damping_n_s_m(0.5) == pytest.approx(1e5 * A / 0.5)
    # the simulator: eq. 3's constant d (kernel τ = 0); the material form's ηA/l0 and τ = η/E
    from tetheropt.sim.model import P_KV_TAU

    for nodes in (29, 121):
        mp = compile_model(paper.with_overrides({"tether.nodes": nodes}), check_dt=False)
        mm = compile_model(paper.with_overrides({"tether.nodes": nodes, "tether.damping_model": "material"}),
                           check_dt=False)
        assert np.all(mp.damping == 2.0 * t.xi * A * math.sqrt(t.rho_kg_m3 * t.E_pa)) and mp.prm[P_KV_TAU] == 0.0
        assert np.allclose(mm.damping, mat.viscosity * A / mm.rest_length0, rtol=1e-14)
        assert mm.prm[P_KV_TAU] == pytest.approx(mat.viscosity / t.E_pa)
        for form, prob in (("paper", paper), ("material", paper.with_overrides({"tether.damping_model": "material"}))):
            fm = FormationModel(prob.with_overrides({"tether.nodes": nodes}), 2)
            e = fm.elements[0]
            assert e.damping_n_s_m == pytest.approx(float(prob.tether.element_damping_n_s_m(e.rest_length_m)),
                                                    rel=1e-14), form


@pytest.mark.parametrize("over, path, word", [
    ({"tether.damping_model": "viscous"}, "tether.damping_model", "must be one of"),
    ({"tether.viscosity_pa_s": 1e5}, "tether.viscosity_pa_s", "only with damping_model 'material'"),
    ({"tether.damping_model": "material", "tether.viscosity_pa_s": -1.0}, "tether.viscosity_pa_s", ">= 0"),
])
def test_bad_damping_keys_are_refused_naming_the_key(over, path, word):
    with pytest.raises(ProblemError) as info:
        load_problem("paper_capture", over)
    assert info.value.path == path and word in info.value.reason, str(info.value)


# ------------------------------------------------------------------- reels: d at the current length

def _reel_run(form: str):
    """A free 4 m line of 17 nodes (0.25 m elements) held taut by ±1 N (0.67 m/s² apart), robot 0
    reeling in for 1.5 s with its motor slewing at 0.3 m/s² (the line stays taut): 0.34 m, so its
    reel element shrinks to half its length, a node is taken in, the next element becomes the reel's."""
    p = base_problem({"tether.topology": "line", "tether.nodes": 17, "tether.arm_length_m": 4.0, "robots.count": 2,
                      "reels.enabled": True, "reels.max_accel_m_s2": 0.3, "sim.dt_s": 5e-6, "sim.duration_s": 1.5,
                      "sim.output_rate_hz": 200.0,
                      "tether.damping_model": form})
    sim = Simulator(p)
    s, m = sim.state, sim.model
    a, b = s.pos[m.robot_nodes[0]].copy(), s.pos[m.robot_nodes[1]].copy()
    u = (b - a) / np.linalg.norm(b - a)
    c = 0.5 * (a + b)
    s.pos[:] = c + (1.0 + 1.0 / float(m.EA[0])) * (s.pos - c)
    traj = sim.run(lambda t, obs: Command(np.array([-u, u]), np.array([0.5, 0.0])), progress=False)
    return traj, sim.model, p


@pytest.mark.parametrize("form", ["paper", "material"])
def test_reel_element_damping_follows_its_current_length(form):
    """The element at a reel whose rest length l changes at l̇ carries T = k(L − l) + d (L̇ − l̇)
    with k = EA/l and d of the form at that l: eq. 3's fixed 2ξA√(ρE), or ηA/l (σ = Eε + ηε̇);
    and the energy audit closes (within 1e-3 of the motor's work, as the reels' own check)."""
    traj, m, p = _reel_run(form)
    t = p.tether
    r_e = [int(m.arm_edges[0, k]) for k in traj.reel_k[:, 0]]
    rows = np.arange(len(r_e))
    i, j = m.edges[r_e, 0], m.edges[r_e, 1]
    r = traj.node_pos[rows, j] - traj.node_pos[rows, i]
    L = np.linalg.norm(r, axis=1)
    Ldot = np.einsum("ta,ta->t", traj.node_vel[rows, j] - traj.node_vel[rows, i], r) / L
    l = traj.rest_length[rows, r_e]
    ldot = -traj.reel_speed[:, 0]
    k = t.E_pa * t.area_m2 / l
    d = np.broadcast_to(t.element_damping_n_s_m(l), l.shape)
    T = k * (L - l) + d * (Ldot - ldot)
    # the drum turns with the motor (no stall, no slip: l̇ = −its rate), the element taut
    moving = (ldot < -0.05) & (traj.reel_tension[:, 0] < min(p.reels.max_tension_n, p.reels.clutch_tension_n))
    taut = moving & (L > l) & (T > 0.0)  # (slack, eq. 1 is clamped at 0: a rope cannot push)
    assert taut.sum() > 100
    tension = traj.tension[rows, r_e]
    assert np.allclose(tension[moving], np.where(taut, T, 0.0)[moving], rtol=1e-9, atol=1e-9)
    assert l[taut].max() / l[taut].min() > 2.5  # d changed by that factor under the material form
    # the damping part alone, T − k(L − l) = d (L̇ − l̇): the law's d, not another
    visc = (tension - k * (L - l))[taut]
    rate = (Ldot - ldot)[taut]
    miss = np.abs(visc - d[taut] * rate).max()
    other = "material" if form == "paper" else "paper"
    d_other = np.broadcast_to(p.with_overrides({"tether.damping_model": other}).tether.element_damping_n_s_m(l), l.shape)
    assert miss < 1e-3 * np.abs(visc).max() and miss < 1e-2 * np.abs(visc - d_other[taut] * rate).max(), miss
    w = float(traj.energy["work_reel"][-1])
    assert w > 0.0 and traj.reel_k[-1, 0] > traj.reel_k[0, 0]
    assert float(np.abs(traj.energy_residual()).max()) <= 1e-3 * w
