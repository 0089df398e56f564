"""Ground navigation's measurement models and joint EKF (``tetheropt.nav.measurements``,
``tetheropt.nav.filter``).

The scene: a circular reference orbit at 500 km, inclination 51.6°; a spherical Earth turning at
7.2921159e-5 rad/s; a station placed 4° of latitude off the reference's ground track at the time
of closest approach, so that it sees a pass (elevation above 10°) of about 9 minutes.
"""

from __future__ import annotations

import functools
import math

import numpy as np
import pytest
from scipy.integrate import quad_vec, solve_ivp
from scipy.stats import chi2

from tetheropt.nav import measurements as meas
from tetheropt.nav.filter import NavFilter, _joseph_update, hcw_discrete
from tetheropt.nav.measurements import Geometry, measure, model
from tetheropt.orbit import R_EARTH_M, hcw_matrices, hcw_stm, mean_motion_rad_s

OMEGA_EARTH_RAD_S = 7.2921159e-5
ALT_M = 500e3
N_RAD_S = mean_motion_rad_s(ALT_M)
A_M = R_EARTH_M + ALT_M
INC_RAD = math.radians(51.6)
T_CLOSE_S = 1500.0  # the reference's closest approach to the station
SIGMA_RADAR = np.array([10.0, 2e-4, 2e-4, 0.05])  # m, rad, rad, m/s


def _rz(a):
    c, s = math.cos(a), math.sin(a)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def reference(t_s: float):
    """GCRS ``(r, v)`` of the circular reference orbit at ``t_s``."""
    th = N_RAD_S * t_s
    P = np.array([1.0, 0.0, 0.0])
    Q = np.array([0.0, math.cos(INC_RAD), math.sin(INC_RAD)])
    return A_M * (math.cos(th) * P + math.sin(th) * Q), A_M * N_RAD_S * (-math.sin(th) * P + math.cos(th) * Q)


def station_site(dlat_deg: float = 4.0):
    """(lat, lon) rad of the station: ``dlat_deg`` north of the sub-reference point at ``T_CLOSE_S``."""
    r, _ = reference(T_CLOSE_S)
    e = _rz(-OMEGA_EARTH_RAD_S * T_CLOSE_S) @ r
    lat = math.asin(e[2] / np.linalg.norm(e))
    return lat + math.radians(dlat_deg), math.atan2(e[1], e[0])


def geometry(t_s: float, site) -> Geometry:
    """The :class:`Geometry` at ``t_s`` of a station at ``site`` (lat, lon) on the spherical Earth."""
    lat, lon = site
    up = np.array([math.cos(lat) * math.cos(lon), math.cos(lat) * math.sin(lon), math.sin(lat)])
    east = np.array([-math.sin(lon), math.cos(lon), 0.0])
    north = np.cross(up, east)
    Rot = _rz(OMEGA_EARTH_RAD_S * t_s)
    r_s = Rot @ (R_EARTH_M * up)
    v_s = np.cross([0.0, 0.0, OMEGA_EARTH_RAD_S], r_s)
    r_ref, v_ref = reference(t_s)
    return Geometry(r_ref, v_ref, r_s, v_s, Rot @ np.column_stack([east, north, up]))


def _fd(f, x, steps):
    """Central differences of ``f`` (returning z, angles already wrapped by the caller) at ``x``."""
    cols = []
    for j, h in enumerate(steps):
        e = np.zeros_like(x)
        e.flat[j] = h
        cols.append(f(x + e, x - e) / (2 * h))
    return np.array(cols).T


# ---- the measurement models ----------------------------------------------------------------------------

@pytest.mark.parametrize("kind", ["radar", "optical", "laser"])
def test_station_jacobians_match_central_differences(kind):
    """H = ∂z/∂x of every station model (the chain rule through ∂r/∂p = C, ∂v/∂p = C[ω]×,
    ∂v/∂w = C) agrees with central differences of z to 1e-6 of each row's scale, over geometries
    across the pass and states km off the reference."""
    rng = np.random.default_rng(1)
    site = station_site()
    for t in np.linspace(T_CLOSE_S - 400, T_CLOSE_S + 400, 7):
        g = geometry(t, site)
        x = rng.standard_normal(6) * [5e3, 5e3, 5e3, 5.0, 5.0, 5.0]
        _, H = model(kind, x, g)
        Hn = _fd(lambda a, b: meas.residual(kind, model(kind, a, g)[0], model(kind, b, g)[0]), x,
                 [1.0] * 3 + [1e-3] * 3)
        scale = np.abs(H).max(axis=1, keepdims=True)
        np.testing.assert_allclose(H / scale, Hn / scale, rtol=0, atol=1e-6)


def test_range_rate_depends_on_position_through_the_frame_rate():
    """The range rate's position columns include ∂v/∂p = C[ω]× (ω × p: the LVLH frame turns): the
    differences match H with it, and differ from H without it by more than 10 % of the row."""
    site = station_site()
    g = geometry(T_CLOSE_S - 100, site)
    x = np.array([300.0, -2000.0, 800.0, 0.5, -0.2, 0.1])
    _, H = meas.radar(x, g)
    Hn = _fd(lambda a, b: meas.radar(a, g)[0] - meas.radar(b, g)[0], x, [1.0] * 3 + [1e-3] * 3)
    np.testing.assert_allclose(H[3], Hn[3], rtol=0, atol=1e-7 * np.abs(H[3]).max())
    los = (g.r_ref + g.C @ x[:3]) - g.r_station
    los /= np.linalg.norm(los)
    without = H[3, :3] - los @ g.C_omega  # the row without the ω × p term
    assert np.abs(without - Hn[3, :3]).max() > 0.1 * np.abs(Hn[3, :3]).max()


def test_relative_jacobian_matches_central_differences():
    """The relative sensor's H (3, 12) over [x_robot, x_target] agrees with central differences,
    in every octant of the line of sight (azimuth across ±π included)."""
    rng = np.random.default_rng(2)
    for d in ([30, 40, 20], [-30, 1e-3, 5], [-30, -1e-3, -5], [0.5, -60, 1], [2, 2, -40]):
        xr = rng.standard_normal(6) * 100
        xt = xr.copy()
        xt[:3] += d
        X = np.array([xr, xt])
        _, H = model("relative", X)
        Hn = _fd(lambda a, b: meas.residual("relative", model("relative", a)[0], model("relative", b)[0]), X,
                 [1e-5] * 12)
        np.testing.assert_allclose(H, Hn, rtol=0, atol=1e-6 * np.abs(H).max())
        assert np.all(H[:, 3:6] == 0) and np.all(H[:, 9:12] == 0)  # no velocity dependence


def test_station_models_see_the_object_where_the_frames_put_it():
    """The compiled station models use the transform of ``tetheropt.nav.frames``: range and range
    rate equal |ρ| and ρ·ρ̇/|ρ| of ``lvlh_to_inertial`` minus the station, azimuth and elevation
    the ENU angles of ρ (to 1e-12 relative)."""
    from tetheropt.nav.frames import lvlh_to_inertial

    g = geometry(T_CLOSE_S - 50, station_site())
    x = np.array([1200.0, -800.0, 300.0, 1.5, -0.7, 0.2])
    r, v = lvlh_to_inertial(g.r_ref, g.v_ref, x[:3], x[3:])
    rho, rho_dot = r - g.r_station, v - g.v_station
    e, n, u = g.enu.T @ rho
    rng = np.linalg.norm(rho)
    expect = [rng, math.atan2(e, n), math.atan2(u, math.hypot(e, n)), rho @ rho_dot / rng]
    np.testing.assert_allclose(meas.radar(x, g)[0], expect, rtol=1e-12)


def test_angle_residuals_wrap_and_zenith_is_finite():
    """Angle residuals lie in (−π, π] (azimuth −179° measured, 179° predicted: +2°, not −358°);
    exactly at the zenith (station) or along the orbit normal (relative sensor) the models return
    azimuth 0, elevation ±π/2 and zero angle rows; next to it, finite values."""
    y = meas.residual("optical", np.array([math.radians(-179), 0.1]), np.array([math.radians(179), 0.1]))
    assert y[0] == pytest.approx(math.radians(2))
    assert meas.wrap_angle(math.pi) == pytest.approx(math.pi) and meas.wrap_angle(-math.pi) == pytest.approx(math.pi)
    r_ref, v_ref = np.array([A_M, 0.0, 0.0]), np.array([0.0, A_M * N_RAD_S, 0.0])
    g = Geometry(r_ref, v_ref, r_ref - [5e5, 0.0, 0.0], np.zeros(3), np.array([[0.0, 0, 1], [1, 0, 0], [0, 1, 0]]))
    z, H = meas.optical(np.zeros(6), g)  # up = radial: straight above, exactly
    assert z[0] == 0.0 and z[1] == math.pi / 2 and np.all(H == 0.0)
    z, H = meas.relative(np.zeros(6), np.r_[0.0, 0.0, -40.0, 0, 0, 0])
    assert z[1] == 0.0 and z[2] == -math.pi / 2 and np.all(H[1:] == 0.0) and z[0] == 40.0
    g = geometry(T_CLOSE_S, station_site())
    p = g.C.T @ (g.r_station + 5e5 * g.enu[:, 2] - g.r_ref)  # 500 km above, to rounding
    z, H = meas.optical(np.r_[p, 0, 0, 0], g)
    assert z[1] == pytest.approx(math.pi / 2, abs=1e-6) and np.all(np.isfinite(z)) and np.all(np.isfinite(H))


def test_measure_adds_bias_and_noise_of_the_given_sigma():
    """measure(): z − h(x) has mean = bias and standard deviation = sigma per component (10 000 draws,
    within 5 standard errors)."""
    g = geometry(T_CLOSE_S, station_site())
    x = np.array([100.0, -500.0, 50.0, 0.1, 0.0, 0.0])
    z0, _ = meas.radar(x, g)
    rng = np.random.default_rng(3)
    bias = np.array([5.0, 1e-4, -1e-4, 0.01])
    d = np.array([meas.residual("radar", measure("radar", x, g, SIGMA_RADAR, bias, rng).z, z0) for _ in range(10000)])
    np.testing.assert_array_less(np.abs(d.mean(0) - bias), 5 * SIGMA_RADAR / 100)
    np.testing.assert_allclose(d.std(0), SIGMA_RADAR, rtol=0.05)
    m = measure("laser", x, g, 0.01, 0.0, rng, t_s=3.0, latency_s=0.25, station="S", obj=2)
    assert (m.t_s, m.arrival_s, m.kind, m.station, m.obj, m.z.shape) == (3.0, 3.25, "laser", "S", 2, (1,))


def test_radar_curvature_over_the_prior_is_small():
    """The ground for an EKF (``tetheropt.nav.filter``): over the Monte-Carlo prior below (300 m,
    0.3 m/s per axis), the radar's second-order term ½ δᵀ∇²h δ (δ ~ N(0, P): mean ½ tr(∇²h P),
    standard deviation √(½ tr((∇²h P)²)), Hessians by central differences) is below 5 % of each
    component's σ at the pass's start, middle and closest approach."""
    site = station_site()
    x = np.array([200.0, -3000.0, 100.0, 0.2, 0.0, 0.1])
    P = np.diag(P0_DIAG)
    h = np.r_[[10.0] * 3, [1e-2] * 3]
    for t in (T_CLOSE_S - 230, T_CLOSE_S - 100, T_CLOSE_S):
        g = geometry(t, site)

        def f(v):
            return meas.radar(v, g)[0]

        Hs = np.zeros((4, 6, 6))
        for i in range(6):
            for j in range(6):
                ei, ej = np.eye(6)[i] * h[i], np.eye(6)[j] * h[j]
                d1 = meas.residual("radar", f(x + ei + ej), f(x + ei - ej))
                d2 = meas.residual("radar", f(x - ei + ej), f(x - ei - ej))
                Hs[:, i, j] = meas.residual("radar", d1, d2) / (4 * h[i] * h[j])
        for c in range(4):
            M = Hs[c] @ P
            assert abs(0.5 * np.trace(M)) + math.sqrt(0.5 * np.trace(M @ M)) < 0.05 * SIGMA_RADAR[c]


# ---- the discrete model and the update ------------------------------------------------------------------

def test_hcw_discretisation_is_exact():
    """Φ = hcw_stm = expm(A Δt); Γ = ∫Φ(s)B ds and Q₁ = ∫Φ(s)BBᵀΦ(s)ᵀ ds (quadrature); Q composes,
    Q(a + b) = Φ(b) Q(a) Φ(b)ᵀ + Q(b)."""
    A, B = hcw_matrices(N_RAD_S)
    for dt in (0.02, 7.3, 900.0):
        phi, gam, q1 = hcw_discrete(N_RAD_S, dt)
        np.testing.assert_allclose(phi, hcw_stm(N_RAD_S, dt), atol=1e-12 * max(1, dt))
        g_ref = quad_vec(lambda s: hcw_stm(N_RAD_S, s) @ B, 0, dt, epsabs=0, epsrel=1e-13)[0]
        q_ref = quad_vec(lambda s: hcw_stm(N_RAD_S, s) @ B @ B.T @ hcw_stm(N_RAD_S, s).T, 0, dt, epsabs=0,
                         epsrel=1e-13)[0]
        np.testing.assert_allclose(gam, g_ref, rtol=1e-9, atol=1e-12 * np.abs(g_ref).max())
        np.testing.assert_allclose(q1, q_ref, rtol=1e-9, atol=1e-12 * np.abs(q_ref).max())
    pa, _, qa = hcw_discrete(N_RAD_S, 300.0)
    pb, _, qb = hcw_discrete(N_RAD_S, 500.0)
    _, _, qab = hcw_discrete(N_RAD_S, 800.0)
    np.testing.assert_allclose(qab, pb @ qa @ pb.T + qb, rtol=1e-9, atol=1e-12 * np.abs(qab).max())


def test_prediction_with_known_inputs_matches_integration():
    """predict() through piecewise-constant commanded accelerations gives the HCW solution
    (solve_ivp, rtol 1e-11) for the target and two robots."""
    rng = np.random.default_rng(4)
    x0 = rng.standard_normal((3, 6)) * [50, 50, 50, 0.05, 0.05, 0.05]
    f = NavFilter(N_RAD_S, x0, np.eye(18), 1e-4)
    cmds = [(0.0, rng.standard_normal((3, 3)) * 1e-3), (13.7, rng.standard_normal((3, 3)) * 1e-3),
            (40.0, np.zeros((3, 3)))]
    for t, a in cmds:
        f.set_input(t, a)
    f.predict(25.0)
    f.predict(61.0)
    A, B = hcw_matrices(N_RAD_S)
    x = x0.copy()
    bounds = [c[0] for c in cmds] + [61.0]
    for (t0, a), t1 in zip(cmds, bounds[1:]):
        for o in range(3):
            x[o] = solve_ivp(lambda _t, s: A @ s + B @ a[o], (t0, t1), x[o], rtol=1e-11, atol=1e-12).y[:, -1]
    np.testing.assert_allclose(f.estimate()[0], x, rtol=1e-8, atol=1e-8)


def test_joseph_kernel_matches_the_dense_joseph_form():
    """The sparse kernel's posterior equals the dense (I − KH)P(I − KH)ᵀ + KRKᵀ and x + K y to
    1e-12, with P exactly symmetric, for a one-object and a two-object (relative) H."""
    rng = np.random.default_rng(5)
    N = 30
    A = rng.standard_normal((N, N))
    P0 = A @ A.T + np.eye(N)
    for idx in (np.arange(12, 18), np.r_[6:12, 0:6]):
        m = 4 if len(idx) == 6 else 3
        Hb = rng.standard_normal((m, len(idx)))
        y = rng.standard_normal(m)
        r = rng.random(m) + 0.1
        x, P = np.zeros(N), P0.copy()
        nis = _joseph_update(x, P, idx, Hb, y, r)
        H = np.zeros((m, N))
        H[:, idx] = Hb
        S = H @ P0 @ H.T + np.diag(r)
        K = P0 @ H.T @ np.linalg.inv(S)
        I_KH = np.eye(N) - K @ H
        P_ref = I_KH @ P0 @ I_KH.T + K @ np.diag(r) @ K.T
        np.testing.assert_allclose(P, P_ref, rtol=0, atol=1e-12 * np.abs(P_ref).max())
        np.testing.assert_allclose(x, K @ y, rtol=0, atol=1e-12 * np.abs(K @ y).max())
        assert nis == pytest.approx(y @ np.linalg.solve(S, y), rel=1e-12)
        assert np.array_equal(P, P.T)


# ---- consistency over Monte-Carlo runs --------------------------------------------------------------------

MC_RUNS = 50
SIGMA_A = 1e-4  # m s^-3/2
P0_DIAG = np.array([300.0, 300.0, 300.0, 0.3, 0.3, 0.3]) ** 2
T0_S, T_GAP_END_S = T_CLOSE_S - 600.0, T_CLOSE_S + 2500.0


@functools.lru_cache
def _truth_matrices(dt):
    phi, _, q1 = hcw_discrete(N_RAD_S, dt)
    return phi, np.linalg.cholesky(SIGMA_A**2 * q1)


def _truth_step(x, dt, rng):
    """One step of the truth: HCW with the filter's white acceleration noise (exact discretisation)."""
    phi, L = _truth_matrices(dt)
    return phi @ x + L @ rng.standard_normal(6)


@pytest.fixture(scope="module")
def monte_carlo():
    """50 runs of the target alone through the pass (radar at 1 Hz above 10° elevation) and a
    drift to T_CLOSE_S + 2500 s: per time, the state error and covariance; per update, the NIS."""
    site = station_site()
    times = np.r_[np.arange(T0_S, T_CLOSE_S + 700.0, 1.0), np.arange(T_CLOSE_S + 710.0, T_GAP_END_S + 1, 10.0)]
    geos = [geometry(t, site) for t in times]
    x_nom = np.array([200.0, -3000.0, 100.0, 0.2, 0.0, 0.1])
    err = np.zeros((MC_RUNS, len(times), 6))
    cov = np.zeros((MC_RUNS, len(times), 6, 6))
    nis = np.full((MC_RUNS, len(times)), np.nan)
    seen = np.zeros(len(times), bool)
    for run in range(MC_RUNS):
        rng = np.random.default_rng(1000 + run)
        x_true = x_nom + np.sqrt(P0_DIAG) * rng.standard_normal(6)
        f = NavFilter(N_RAD_S, x_nom[None], np.diag(P0_DIAG), SIGMA_A, t0_s=T0_S)
        t_prev = T0_S
        for k, (t, g) in enumerate(zip(times, geos)):
            if t > t_prev:
                x_true = _truth_step(x_true, t - t_prev, rng)
            t_prev = t
            z_true, _ = meas.radar(x_true, g)
            if z_true[2] > math.radians(10):
                seen[k] = True
                f.update(measure("radar", x_true, g, SIGMA_RADAR, 0.0, rng, t_s=t, station=0, obj=0))
                nis[run, k] = f.nis
                assert f.nis_dof == 4
            else:
                f.predict(t)
            x, P = f.estimate()
            err[run, k] = x[0] - x_true
            cov[run, k] = P
    return {"times": times, "err": err, "cov": cov, "nis": nis, "seen": seen}


def test_nees_and_nis_are_inside_the_95_percent_bounds(monte_carlo):
    """Consistency (Bar-Shalom): the 50-run average NEES (6 dof) at each time before and through
    the pass, and the average NIS (4 dof) at each update all runs made, lie inside the 95 % χ²
    bounds in at least 90 % of the times (about 5 % fall outside by chance); the NIS over all runs
    and updates, white if the filter is consistent, lies inside the 95 % bounds of its χ²(4 · runs
    · updates). After the pass the error only drifts, so its NEES is one sample carried along (no
    further information): the 3σ test below covers that part."""
    err, cov, nis, seen = monte_carlo["err"], monte_carlo["cov"], monte_carlo["nis"], monte_carlo["seen"]
    assert 300 < seen.sum() < 800  # a pass of 5..13 minutes
    upto = np.nonzero(seen)[0].max() + 1
    nees = np.einsum("rki,rki->rk", err[:, :upto], np.linalg.solve(cov[:, :upto], err[:, :upto, :, None])[..., 0])
    nees = nees.mean(0)
    lo, hi = chi2.ppf([0.025, 0.975], 6 * MC_RUNS) / MC_RUNS
    inside = (nees > lo) & (nees < hi)
    assert inside.mean() >= 0.9, (inside.mean(), nees.min(), nees.max())
    assert inside[seen[:upto]].mean() >= 0.9
    every = ~np.isnan(nis).any(0)
    assert every.sum() > 0.9 * seen.sum()
    nis_k = nis[:, every].mean(0)
    lo, hi = chi2.ppf([0.025, 0.975], 4 * MC_RUNS) / MC_RUNS
    assert ((nis_k > lo) & (nis_k < hi)).mean() >= 0.9
    total = np.nansum(nis)
    dof = 4 * np.count_nonzero(~np.isnan(nis))
    assert chi2.ppf(0.025, dof) < total < chi2.ppf(0.975, dof), (total / dof)


def test_between_passes_the_covariance_grows_and_holds_the_truth(monte_carlo):
    """After the pass's last update the position covariance grows at every step (and by more than
    10× to the end of the drift), and the truth stays within 3σ per component: at most 1 % of the
    (run, time, component) samples outside (0.27 % expected)."""
    times, err, cov, seen = monte_carlo["times"], monte_carlo["err"], monte_carlo["cov"], monte_carlo["seen"]
    k_last = np.nonzero(seen)[0].max()
    gap = slice(k_last, None)
    tr = np.trace(cov[0, gap, :3, :3], axis1=-2, axis2=-1)
    assert np.all(np.diff(tr) > 0)
    assert tr[-1] > 10 * tr[0]
    sig = np.sqrt(np.diagonal(cov[:, gap], axis1=-2, axis2=-1))
    assert (np.abs(err[:, gap]) > 3 * sig).mean() < 0.01
    assert times[-1] - times[k_last] > 1500


# ---- late measurements ---------------------------------------------------------------------------------------

def _late_scene(seed=6):
    """Target + 2 robots for 6 s at 50 Hz with inputs changing every 0.5 s; radar on the target and
    robot 1 (latency 0.35 s), laser on robot 2 (0.12 s), relative robot 1 -> target (0.01 s), at
    times off the control grid."""
    rng = np.random.default_rng(seed)
    site = station_site()
    t0 = T_CLOSE_S - 50.0
    X = np.array([[0.0, 0.0, 0.0, 0, 0, 0], [5.0, -40.0, 1.0, 0, 0, 0], [-3.0, 30.0, 2.0, 0, 0, 0]])
    steps = np.arange(1, 301) * 0.02 + t0
    accel = {t0: np.zeros((3, 3))}
    for k, t in enumerate(steps):
        if k % 25 == 24:
            accel[t] = rng.standard_normal((3, 3)) * 1e-3
    ms = []
    for t in np.sort(rng.uniform(t0 + 0.05, steps[-1] - 0.4, 120)):
        kind = ["radar", "radar", "laser", "relative"][len(ms) % 4]
        g = geometry(t, site)
        if kind == "radar":
            obj = len(ms) % 8 // 4
            ms.append(measure("radar", X[obj], g, SIGMA_RADAR, 0, rng, t_s=t, latency_s=0.35, obj=obj))
        elif kind == "laser":
            ms.append(measure("laser", X[2], g, 0.5, 0, rng, t_s=t, latency_s=0.12, obj=2))
        else:
            ms.append(measure("relative", X[[1, 0]], None, [0.02, 1e-3, 1e-3], 0, rng, t_s=t, latency_s=0.01,
                              obj=1))
    return t0, steps, accel, ms


def test_a_late_measurement_gives_the_same_estimate_as_on_time():
    """Measurements applied when they arrive (up to 0.35 s late, out of order, inputs changed in
    between) give the estimate of the same measurements applied at their own times: x and P equal to
    1e-9 relative."""
    t0, steps, accel, ms = _late_scene()
    P0 = np.diag(np.tile([100.0, 100, 100, 0.01, 0.01, 0.01], 3))
    x0 = np.zeros((3, 6))
    x0[1, :3] = [5, -40, 1]
    x0[2, :3] = [-3, 30, 2]
    on = NavFilter(N_RAD_S, x0, P0, 1e-4, t0_s=t0, max_latency_s=1.0)
    late = NavFilter(N_RAD_S, x0, P0, 1e-4, t0_s=t0, max_latency_s=1.0)
    for f in (on, late):
        f.set_input(t0, accel[t0])
    t_prev = t0
    for t in steps:
        for m in sorted((m for m in ms if t_prev < m.t_s <= t), key=lambda m: m.t_s):
            on.update(m)
        on.predict(t)
        late.predict(t)
        if t in accel:
            on.set_input(t, accel[t])
            late.set_input(t, accel[t])
        for m in sorted((m for m in ms if t_prev < m.arrival_s <= t), key=lambda m: m.arrival_s):
            late.update(m)
        t_prev = t
    assert late.replays > 100
    (xa, Pa), (xb, Pb) = on.estimate(), late.estimate()
    np.testing.assert_allclose(xb, xa, rtol=1e-9, atol=1e-9 * np.abs(xa).max())
    np.testing.assert_allclose(Pb, Pa, rtol=0, atol=1e-9 * np.abs(Pa).max())
    assert len(late._events) < 200  # the history is bounded by max_latency_s
    with pytest.raises(ValueError, match="older than the history"):
        late.update(ms[0])


# ---- the relative sensor ----------------------------------------------------------------------------------

def test_relative_sensor_brings_the_relative_covariance_to_its_level():
    """Radar on the target and a robot 60 m behind it (ground level: metres to tens of metres), then
    the robot's relative sensor at 10 Hz (the first update, from a relative prior of tens of metres
    at 60 m, iterated): the relative position covariance (J P Jᵀ, cross terms
    included) shrinks below the sensor's single-shot level (0.06 m at 60 m), the absolute ones stay
    at ground level (σ > 10× that along the line of sight, > 100× across), and the relative error
    stays within 3σ."""
    rng = np.random.default_rng(7)
    site = station_site()
    t0 = T_CLOSE_S - 200.0
    X = np.array([[100.0, -1000.0, 50.0, 0.0, 0.0, 0.0], [100.0, -1060.0, 50.0, 0.0, 0.0, 0.0]])
    P0 = np.diag(np.tile([300.0**2] * 3 + [0.3**2] * 3, 2))
    x_hat = X + np.sqrt(np.diag(P0)).reshape(2, 6) * rng.standard_normal((2, 6))
    f = NavFilter(N_RAD_S, x_hat, P0, 1e-6, t0_s=t0)
    phi = hcw_stm(N_RAD_S, 0.1)
    sig_rel = np.array([0.02, 1e-3, 1e-3])
    for k in range(1, 1201):  # 120 s
        t = t0 + 0.1 * k
        X = X @ phi.T
        if k % 10 == 0:
            g = geometry(t, site)
            f.update(measure("radar", X[k // 10 % 2], g, SIGMA_RADAR, 0, rng, t_s=t, obj=k // 10 % 2))
        if k > 600:
            f.update(measure("relative", X[[1, 0]], None, sig_rel, 0, rng, t_s=t, obj=1))
        else:
            f.predict(t)
    x_rel, P_rel = f.relative(1)
    _, P = f.estimate()
    J = np.hstack([-np.eye(6), np.eye(6)])
    np.testing.assert_allclose(P_rel, J @ P @ J.T, rtol=0, atol=1e-13 * np.abs(P).max())  # cancellation: P's scale
    level = max(sig_rel[0], 60.0 * sig_rel[1])
    sd_rel = math.sqrt(np.linalg.eigvalsh(P_rel[:3, :3]).max())
    assert sd_rel < level
    for o in (0, 1):  # the radar's: about 1 m along the line of sight, tens of metres across it
        ev = np.linalg.eigvalsh(P[6 * o:6 * o + 3, 6 * o:6 * o + 3])
        assert math.sqrt(ev.min()) > 10 * level and math.sqrt(ev.max()) > 100 * level
    e = x_rel - (X[1] - X[0])
    assert np.all(np.abs(e) < 3 * np.sqrt(np.diag(P_rel)))


def test_azimuth_is_left_out_near_the_zenith():
    """Over a zenith pass (station on the ground track) the filter leaves the azimuth out at the
    top, where its curvature over the position uncertainty exceeds the rule's fraction of its σ,
    keeps it elsewhere, and the error stays within 3σ."""
    rng = np.random.default_rng(8)
    site = station_site(0.0)
    x_true = np.zeros(6)
    f = NavFilter(N_RAD_S, x_true[None] + [30, 30, 30, 0, 0, 0], np.diag([100.0**2] * 3 + [0.1**2] * 3), 1e-6,
                  t0_s=T_CLOSE_S - 60)
    dofs = []
    for t in np.arange(T_CLOSE_S - 60, T_CLOSE_S + 60, 1.0):
        x_true = hcw_stm(N_RAD_S, 1.0) @ x_true if dofs else x_true
        f.update(measure("radar", x_true, geometry(t, site), SIGMA_RADAR, 0, rng, t_s=t))
        dofs.append(f.nis_dof)
    assert 3 in dofs and dofs[0] == 4 and dofs[-1] == 4
    x, P = f.estimate()
    assert np.all(np.abs(x[0] - x_true) < 3 * np.sqrt(np.diag(P)))

