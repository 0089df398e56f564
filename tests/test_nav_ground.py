"""Ground-supported navigation in the loop (``tetheropt.nav.ground``, ``tetheropt.nav.analysis``,
``tetheropt nav``): the stations' schedule and latency, the robots' accelerometers, the prior arc,
the tracker flying on the filter's estimates, and the analysis command."""

from __future__ import annotations

import json
import math
import time

import numpy as np
import pytest

from tetheropt import load_problem
from tetheropt.nav.ground import GroundNav, GroundTracking, _prior_covariance
from tetheropt.nav.orbits import ReferenceOrbit
from tetheropt.nav.stations import Station, passes
from tetheropt.orbit import hcw_input_matrix, hcw_stm

RADAR = {"name": "radar-texas", "latitude_deg": 31.9, "longitude_deg": -102.2, "altitude_m": 870.0,
         "kind": "radar", "range_sigma_m": 10.0, "angle_sigma_arcsec": 300.0, "range_rate_sigma_m_s": 0.05,
         "rate_hz": 1.0, "tracks": ["target", "robots"]}

# the short tracked approach of the studies: 30 m in 10 s, 30 N thrusters, a 21-node net at 20 µs
SHORT = {"tether.nodes": 21, "tether.damping_model": "material", "sim.dt_s": 2e-5, "sim.duration_s": 0.5,
         "robots.max_thrust_n": 30.0, "approach.start_position_m": [0.0, -30.0, 0.0],
         "approach.duration_s": 10.0, "approach.intervals": 20, "navigation.prior_arc_s": 86400.0}


def _first_pass(problem):
    return passes(problem, 86400.0)[0]


def test_a_late_measurement_gives_the_estimate_it_gives_on_time():
    """Latency changes when a measurement is applied, not what it says: a pass flown with 5 s of
    latency, once every measurement has arrived, leaves the filter where the same measurements
    (the same noise draws) applied on time leave it (the filter replays from its checkpoint)."""
    out = []
    for latency in (0.0, 5.0):
        p = load_problem("approach_leo", {"stations": [RADAR | {"latency_s": latency}]})
        orbit, stations = ReferenceOrbit.from_problem(p), Station.from_problem(p)
        pas = _first_pass(p)
        P0 = _prior_covariance(p.navigation, [0]) * 1e-4  # a tracked target: 10 m, 1 cm/s
        trk = GroundTracking(p, orbit, stations, [0], np.zeros((1, 6)) + 3.0, P0, pas.rise_s - 1.0,
                             np.random.default_rng(5), relative=False, accelerometers=False)
        times = np.arange(math.ceil(pas.rise_s), math.floor(pas.set_s) + 1.0)
        for t in trk.visits(np.concatenate([times, [times[-1] + 10.0]])):
            trk.step(t, np.zeros((1, 6)))
        assert trk.applied == trk.schedule.counts["taken"] > 100
        out.append(trk.estimate())
    (x0, P0), (x5, P5) = out
    assert np.allclose(x5, x0, rtol=1e-9, atol=1e-9)
    assert np.allclose(P5, P0, rtol=1e-9, atol=1e-12)


def test_accelerometers_measure_what_hcw_does_not_explain():
    """A robot pushed by a constant 0.3 m/s² (thrust and tether alike) on HCW: its accelerometer
    reads that acceleration, x(t) = Φ(t) x(0) + Γ(t) a, whatever the orbit's Coriolis and tidal terms."""
    p = load_problem("approach_leo", {"stations": [RADAR], "navigation.source": "ground",
                                      "navigation.accelerometer_noise_m_s2_rthz": 0.0})
    nav = GroundNav(p, np.random.default_rng(0))
    n = nav.orbit.mean_motion_rad_s
    a = np.array([0.1, -0.3, 0.2])
    x0 = np.zeros((2, 6))
    x0[1] = [5.0, -40.0, 2.0, 0.3, 1.0, -0.2]
    dt = 0.02
    x1 = x0.copy()
    x1[1] = hcw_stm(n, dt) @ x0[1] + hcw_input_matrix(n, dt) @ a
    nav._prev = (0.0, x0)
    acc = nav._accelerometers(dt, x1)
    assert np.allclose(acc[1], a, rtol=1e-8)
    assert np.all(acc[0] == 0.0)


def test_prior_arc_covariance_grows_between_passes_and_holds_the_truth():
    """Between passes only the dynamics act. HCW is Hamiltonian (det Φ = 1, Liouville), so the
    prediction P -> Φ P Φᵀ + Q keeps the covariance's volume and the process noise adds to it:
    det P grows at every step of a gap, while √trace may shift between radial and along-track. At
    every sample of a 24 h arc from a TLE-grade prior the error stays within 3σ (√trace), and the
    passes bring it from kilometres to metres."""
    from tetheropt.nav.ground import _arc_times

    p = load_problem("approach_leo")
    orbit, stations = ReferenceOrbit.from_problem(p), Station.from_problem(p)
    rng = np.random.default_rng(2)
    P0 = _prior_covariance(p.navigation, [0])
    trk = GroundTracking(p, orbit, stations, [0], np.sqrt(np.diag(P0))[None] * rng.standard_normal((1, 6)), P0,
                         -86400.0, rng, relative=False, accelerometers=False)
    rows = []
    for t in trk.visits(_arc_times(p, orbit, stations, -86400.0, 0.0, 60.0)):
        trk.step(t, np.zeros((1, 6)))
        x, P = trk.estimate()
        rows.append((t, math.sqrt(np.trace(P[:3, :3])), float(np.linalg.norm(x[0, :3])),
                     np.linalg.slogdet(P)[1], trk.applied))
    t, sig, err, logdet, applied = (np.array(c) for c in zip(*rows))
    assert sig[0] > 1000.0 and sig[-1] < 20.0
    assert np.all(err < 3.0 * sig)
    quiet = np.diff(applied) == 0  # steps with no measurement applied: prediction alone
    assert quiet.sum() > 500
    assert np.all(np.diff(logdet)[quiet] > 0.0)


def test_a_geo_station_measures_every_sample_of_the_day():
    """A GEO object seen from a station 2 h of longitude from it never sets: over a whole day every
    sample of the station's 0.1 Hz cadence is taken, and the filter's σ ends at metres."""
    p = load_problem("approach_geo")
    orbit, stations = ReferenceOrbit.from_problem(p), Station.from_problem(p)[:1]
    P0 = _prior_covariance(p.navigation, [0])
    trk = GroundTracking(p, orbit, stations, [0], np.zeros((1, 6)), P0, 0.0, np.random.default_rng(1),
                         relative=False, accelerometers=False)
    times = np.arange(0.0, 86400.0 + 1.0, 10.0)
    for t in trk.visits(times):
        trk.step(t, np.zeros((1, 6)))
    assert trk.schedule.counts["taken"] == len(times)
    assert math.sqrt(np.trace(trk.estimate()[1][:3, :3])) < 50.0


@pytest.fixture(scope="module")
def short_plan():
    from tetheropt.plan import approach

    problem = load_problem("approach_leo", SHORT | {"stations": [RADAR]})
    return problem, approach(problem, "ipopt_fast")


def _fly(problem, plan, source):
    from tetheropt import mpc

    return mpc.fly(plan, problem.with_overrides({"navigation.source": source}), "mpc").metrics


def test_tracker_on_ground_and_relative_navigation(short_plan):
    """The tracker flies on what navigation gives it. With the onboard relative sensor (1 cm,
    36 arcsec) the relative state is known to millimetres and the miss stays at the truth's
    centimetres; the stations alone know it to metres (a radar's 10 m range, 300 arcsec angles),
    and the miss at the capture plane is metres: ground support alone cannot aim a capture."""
    problem, plan = short_plan
    truth = _fly(problem, plan, "truth")
    rel = _fly(problem, plan, "ground+relative")
    ground = _fly(problem, plan, "ground")
    assert rel["nav_relative_measurements"] > 100
    assert rel["nav_relative_error_m"] < 3.0 * rel["nav_relative_sigma_m"] + 1e-3
    assert rel["nav_relative_sigma_m"] < 0.01
    assert rel["miss_position_m"] < truth["miss_position_m"] + 0.05
    assert ground["nav_relative_sigma_m"] > 1.0
    assert ground["miss_position_m"] > 1.0


def test_nav_command_writes_its_outputs_quickly(tmp_path, capsys):
    """`tetheropt nav approach_leo --hours 24`: the table, the plot and the files, in seconds."""
    from tetheropt.cli import main

    t0 = time.perf_counter()
    assert main(["nav", "approach_leo", "--hours", "24", "--out", str(tmp_path)]) == 0
    wall = time.perf_counter() - t0
    text = capsys.readouterr().out
    assert "relative position, worst robot" in text and "radar-texas" in text
    data = json.loads((tmp_path / "nav.json").read_text())
    rel = data["at_capture"]["ground+relative"]
    assert rel["relative_sigma_pos_m"] < 0.01 < data["at_capture"]["ground"]["relative_sigma_pos_m"]
    assert (tmp_path / "nav.png").stat().st_size > 10_000
    assert (tmp_path / "passes.csv").read_text().count("radar-") >= 6
    assert wall < 30.0


@pytest.mark.parametrize("args, words", [
    (["nav", "paper_capture"], "stations: paper-capture has no [[stations]]"),
    (["nav", "approach_leo", "--hours", "-1"], "--hours: must be > 0"),
])
def test_nav_command_refuses_bad_input(args, words, capsys):
    from tetheropt.cli import main

    assert main(args) == 2
    assert words in capsys.readouterr().err


def test_capture_timed_inside_a_pass(short_plan):
    """approach.capture_in_pass: the approach starts when its capture (arrival and the capture
    window) falls inside a pass of a station tracking the target, 60 s inside its rise and set;
    the flight then starts at that time on the same orbit, and the station measures during it."""
    from tetheropt import mpc
    from tetheropt.plan import approach

    problem = load_problem("approach_leo", SHORT | {"approach.capture_in_pass": True, "navigation.source": "ground"})
    plan = approach(problem, "ipopt_fast")
    cp = plan.meta["capture_pass"]
    assert cp["wait_s"] > 0.0
    later = problem.with_overrides(cp["orbit_overrides"])
    # the same orbit, later: the reference state at the new start is the old one's at wait_s
    r0, v0 = ReferenceOrbit.from_problem(problem).state(cp["wait_s"])
    r1, v1 = ReferenceOrbit.from_problem(later).state(0.0)
    assert np.allclose(r1, r0, atol=1e-3) and np.allclose(v1, v0, atol=1e-6)
    T, window = plan.duration_s, problem.sim.duration_s
    inside = [q for q in passes(later, T + window + 1200.0, start_s=-600.0) if q.station == cp["station"]
              and q.rise_s + 60.0 - 1e-3 <= T and T + window <= q.set_s - 60.0 + 1e-3]
    assert len(inside) == 1
    flight = mpc.fly(plan, problem, "mpc").metrics
    assert flight["nav_measurements"] > 0


def test_capture_in_pass_needs_a_station_tracking_the_target():
    from tetheropt.errors import ProblemError

    with pytest.raises(ProblemError, match=r"^approach.capture_in_pass: needs a station that tracks the target"):
        load_problem("approach_leo", {"approach.capture_in_pass": True, "stations": []})


@pytest.mark.parametrize("prior_sigma_m", [0.1, 30000.0])
def test_relative_sensor_is_consistent_from_any_prior(prior_sigma_m):
    """A robot ranging the target at 30 m (1 cm, 36 arcsec) under a held 2 m/s² push: the
    relative estimate's NEES averaged over 20 runs lies inside its 95 % χ² bounds (6 dof), from a
    10 cm prior and from a 30 km one (the ground's before any pass: the relative state is then a
    difference of kilometre-scale absolute states)."""
    from scipy.stats import chi2

    p = load_problem("approach_leo", {"stations": [], "navigation.accelerometer_noise_m_s2_rthz": 1e-9,
                                      "navigation.process_noise_m_s2_rthz": 1e-9})
    orbit = ReferenceOrbit.from_problem(p)
    n = orbit.mean_motion_rad_s
    a = np.array([0.0, 2.0, 0.0])
    runs = 20
    nees = []
    for seed in range(runs):
        rng = np.random.default_rng(seed)
        x = np.zeros((2, 6))
        x[1, 1] = -30.0
        P0 = np.diag(([prior_sigma_m**2] * 3 + [(prior_sigma_m * 1e-2)**2] * 3) * 2)
        x0 = x + (np.sqrt(np.diag(P0)) * rng.standard_normal(12)).reshape(2, 6)
        trk = GroundTracking(p, orbit, [], [0, 1], x0, P0, 0.0, rng, relative=True)
        for k in range(1, 41):
            trk.sensed((k - 1) * 0.1, np.array([[0.0, 0.0, 0.0], a]))
            x[1] = hcw_stm(n, 0.1) @ x[1] + hcw_input_matrix(n, 0.1) @ a
            x[0] = hcw_stm(n, 0.1) @ x[0]
            trk.step(k * 0.1, x)
        d, C = trk.filter.relative(1)
        e = d - (x[1] - x[0])
        nees.append(e @ np.linalg.solve(C, e))
    lo, hi = chi2.ppf([0.025, 0.975], 6 * runs) / runs
    assert lo < np.mean(nees) < hi


def test_measurements_in_transit_at_the_release_are_not_lost():
    """The flight's filter continues the prior arc from one latency before the release: what the
    station measured in the last 20 s of the arc, still in transit at t = 0, is applied at its own
    time as it arrives, and once everything taken up to 30 s has arrived the estimate is the one a
    station without latency gives from the same measurements (a GEO object, always in view)."""
    from tetheropt.nav.ground import flight_tracking

    out = []
    for latency in (0.0, 20.0):
        p = load_problem("approach_geo", {"navigation.prior_arc_s": 7200.0, "navigation.source": "ground"})
        spec = p.to_dict()["stations"][0] | {"latency_s": latency, "rate_hz": 0.1, "tracks": ["target"]}
        p = p.with_overrides({"stations": [spec]})
        orbit, stations = ReferenceOrbit.from_problem(p), Station.from_problem(p)
        n = orbit.mean_motion_rad_s
        truth = np.zeros((5, 6))
        truth[1:, 1] = -1000.0
        trk = flight_tracking(p, orbit, stations, truth, np.random.default_rng(4), relative=False)
        for t in np.arange(0.0, 30.0 + 1e-9, 0.5):
            trk.step(t, truth @ hcw_stm(n, t).T)
        applied_30 = trk.applied
        for t in np.arange(30.5, 50.0 + 1e-9, 0.5):  # the station's samples of 40 and 50 s are left out
            trk.schedule.next_k = [10**9]
            trk.step(t, truth @ hcw_stm(n, t).T)
        out.append((applied_30, trk.applied, trk.estimate()))
    (a0_30, a0_50, e0), (a20_30, a20_50, e20) = out
    assert (a0_30, a0_50) == (3, 3)    # 10, 20, 30 s, each on time
    assert (a20_30, a20_50) == (4, 6)  # −20, −10, 0 s (in transit at the release) and 10 s by 30 s; 20, 30 s later
    # the target's estimate (the robots, which no station tracks here, start from prior draws made
    # at different times)
    assert np.allclose(e20[0][0], e0[0][0], rtol=1e-9, atol=1e-6)
    assert np.allclose(e20[1][:6, :6], e0[1][:6, :6], rtol=1e-6, atol=1e-9)
