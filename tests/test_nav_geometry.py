"""Ground-navigation geometry: the reference orbit (SGP4, two-body, circular), station states,
topocentric angles, pass prediction, and the problem file's orbit, station and navigation keys."""

import math
import os
import time

import numpy as np
import pytest

from tetheropt import ProblemError, load_problem
from tetheropt.nav import frames
from tetheropt.nav.orbits import ReferenceOrbit, timescale
from tetheropt.nav.stations import Station, passes, topocentric
from tetheropt.orbit import MU_EARTH_M3_S2, R_EARTH_M
from tetheropt.problem import tle_checksum

from problem_errors import assert_error, load_error

# ISS (ZARYA), 2008-09-20, valid checksums
ISS = ("1 25544U 98067A   08264.51782528 -.00002182  00000-0 -11606-4 0  2927",
       "2 25544  51.6416 247.4627 0006703 130.5360 325.0288 15.72125391563537")
EARTH_ROTATION_RAD_S = 7.2921150e-5
EPOCH = "2026-03-20T12:00:00Z"





def _station(**kw):
    return {"name": "s", "latitude_deg": 40.0, "longitude_deg": -105.0, **kw}


def _with_checksum(line: str) -> str:
    return line[:68] + str(tle_checksum(line))


# ------------------------------------------------------------------- SGP4


def _verification_cases():
    """The sgp4 package's verification TLEs (SGP4-VER.TLE, columns 1-69) and its C++ reference
    output (tcppver.out: tsince min, TEME r km, v km/s), by catalogue number."""
    import sgp4

    folder = os.path.dirname(sgp4.__file__)
    lines = open(os.path.join(folder, "SGP4-VER.TLE")).read().splitlines()
    tles = {int(l[2:7]): (l[:69], lines[k + 1][:69]) for k, l in enumerate(lines) if l.startswith("1 ")}
    rows, current = {}, None
    for line in open(os.path.join(folder, "tcppver.out")).read().replace("\r", "").splitlines():
        if line.strip().endswith("xx"):
            current = int(line.split()[0])
            rows[current] = []
        elif line.strip():
            rows[current].append([float(x) for x in line.split()[:7]])
    return tles, {k: np.array(v) for k, v in rows.items() if v}


def test_sgp4_matches_the_verification_cases():
    """Law: SGP4 of ReferenceOrbit (TEME, tsince after the TLE epoch) reproduces Vallado's C++
    reference output tcppver.out for every verification TLE the problem schema accepts, to 1e-6 km
    and 1e-8 km/s (the file prints 8 and 9 decimals). The cases the schema refuses are the
    decaying ones (perigee below 100 km) and the three with wrong checksums."""
    tles, rows = _verification_cases()
    used, refused = [], {}
    for number, (l1, l2) in tles.items():
        try:
            problem = load_problem({"orbit": {"tle": [l1, l2]}})
        except ProblemError as exc:
            refused[number] = exc
            continue
        ref = rows[number]
        r, v = ReferenceOrbit.from_problem(problem).state_teme(ref[:, 0] * 60.0)
        np.testing.assert_allclose(r, ref[:, 1:4], rtol=0, atol=1e-6, err_msg=f"satellite {number}")
        np.testing.assert_allclose(v, ref[:, 4:7], rtol=0, atol=1e-8, err_msg=f"satellite {number}")
        used.append(number)
    assert len(used) >= 25, used
    assert {k for k, e in refused.items() if "checksum" in e.reason} == {33333, 33334, 33335}
    assert all("perigee" in e.reason or "checksum" in e.reason for e in refused.values()), refused


def test_tle_state_is_skyfields_gcrs():
    """Law: for a TLE, state(t_s) is skyfield's EarthSatellite GCRS position and velocity at the
    UTC time start + t_s (the start: the TLE epoch, or start_utc)."""
    from skyfield.api import EarthSatellite

    ts = timescale()
    sat = EarthSatellite(*ISS, ts=ts)
    orbit = ReferenceOrbit.from_problem(load_problem({"orbit": {"tle": list(ISS)}}))
    t_s = np.array([0.0, 600.0, 5000.0, 86400.0])
    r, v = orbit.state(t_s)
    g = sat.at(ts.tt_jd(sat.epoch.whole, sat.epoch.tt_fraction + t_s / 86400.0))
    np.testing.assert_allclose(r, g.position.m.T, atol=1e-6)
    np.testing.assert_allclose(v, g.velocity.m_per_s.T, atol=1e-9)
    later = ReferenceOrbit.from_problem(load_problem({"orbit": {"tle": list(ISS),
                                                                "start_utc": "2008-09-21T00:00:00Z"}}))
    g = sat.at(ts.utc(2008, 9, 21, 0, 0, 100.0))
    np.testing.assert_allclose(later.state(100.0)[0][0], g.position.m, atol=1e-3)
    assert later.start_utc.isoformat() == "2008-09-21T00:00:00+00:00"


def test_tle_mean_motion_is_the_hcw_mean_motion():
    """Law: for a TLE, altitude_m = a − R_EARTH_M with a = (μ/n²)^(1/3) of SGP4's mean motion, so
    problem.orbit.mean_motion_rad_s (the simulator's HCW n) equals the TLE's mean motion."""
    problem = load_problem({"orbit": {"tle": list(ISS)}})
    n_tle = problem.orbit.satrec.no_kozai / 60.0
    assert problem.orbit.mean_motion_rad_s == pytest.approx(n_tle, rel=1e-12)
    assert ReferenceOrbit.from_problem(problem).mean_motion_rad_s == pytest.approx(n_tle, rel=1e-12)
    assert 330e3 < problem.orbit.altitude_m < 370e3  # the ISS in September 2008


# ------------------------------------------------------------------- two-body


def test_circular_orbit_is_exactly_circular_with_period_2pi_over_n():
    """Law: the altitude-only orbit is circular of radius a = R_EARTH_M + altitude at speed √(μ/a),
    returns to its start after 2π/n with n the problem's HCW mean motion, starts at argument of
    latitude arg_latitude_deg on the node raan_deg of inclination inclination_deg, and its LVLH
    frame (frames.lvlh_basis) turns about its z axis at n."""
    problem = load_problem({"orbit": {"altitude_km": 500.0, "inclination_deg": 51.6, "raan_deg": 30.0}})
    orbit = ReferenceOrbit.from_problem(problem)
    n = problem.orbit.mean_motion_rad_s
    a = R_EARTH_M + 500e3
    assert orbit.mean_motion_rad_s == pytest.approx(n, rel=1e-14)
    t_s = np.linspace(0.0, 2 * math.pi / n, 97)
    r, v = orbit.state(t_s)
    np.testing.assert_allclose(np.linalg.norm(r, axis=1), a, rtol=1e-14)
    np.testing.assert_allclose(np.linalg.norm(v, axis=1), math.sqrt(MU_EARTH_M3_S2 / a), rtol=1e-14)
    np.testing.assert_allclose(np.einsum("ij,ij->i", r, v), 0.0, atol=1e-6 * a)
    np.testing.assert_allclose(r[-1], r[0], atol=1e-6)
    # at t = 0 on the ascending node (arg_latitude 0), Ω = 30° from the x axis, the plane at 51.6°
    np.testing.assert_allclose(r[0] / a, [math.cos(math.radians(30)), math.sin(math.radians(30)), 0.0], atol=1e-15)
    h = np.cross(r[0], v[0])
    assert math.degrees(math.acos(h[2] / np.linalg.norm(h))) == pytest.approx(51.6, abs=1e-12)
    C, omega = orbit.lvlh_basis(t_s)
    np.testing.assert_allclose(omega[:, 2], n, rtol=1e-13)
    rel = np.einsum("ji,njk->nik", C[0], C)  # LVLH(t) in LVLH(0) axes: a rotation n t about z
    np.testing.assert_allclose(rel[:, 0, 0], np.cos(n * t_s), atol=1e-12)
    np.testing.assert_allclose(rel[:, 1, 0], np.sin(n * t_s), atol=1e-12)
    np.testing.assert_allclose(rel[:, 2, 2], 1.0, atol=1e-12)


def test_lvlh_convenience_round_trip():
    """Law: ReferenceOrbit.lvlh_to_inertial is frames.lvlh_to_inertial at the orbit's state, and
    inertial_to_lvlh inverts it; the LVLH origin moves with the orbit."""
    orbit = ReferenceOrbit.from_problem(load_problem({}))
    t_s = np.array([0.0, 100.0, 2000.0])
    p = np.array([[1.0, -1000.0, 3.0]] * 3)
    w = np.array([[0.1, 0.0, -0.2]] * 3)
    r, v = orbit.lvlh_to_inertial(t_s, p, w)
    np.testing.assert_allclose(r, frames.lvlh_to_inertial(*orbit.state(t_s), p, w)[0])
    p2, w2 = orbit.inertial_to_lvlh(t_s, r, v)
    np.testing.assert_allclose(p2, p, atol=1e-6)
    np.testing.assert_allclose(w2, w, atol=1e-9)


def test_elements_two_body_conserves_energy_and_momentum():
    """Law: two-body Kepler motion from elements keeps the energy −μ/2a and the angular momentum
    √(μ a (1−e²)); the mean anomaly 0 at the epoch is the perigee a (1−e); start_utc later than
    the epoch advances the mean anomaly by n Δt."""
    el = {"a_km": 7500.0, "e": 0.1, "i_deg": 63.4, "raan_deg": 10.0, "argp_deg": 270.0,
          "mean_anomaly_deg": 0.0, "epoch_utc": "2026-03-20T12:00:00Z"}
    orbit = ReferenceOrbit.from_problem(load_problem({"orbit": {"elements": el}}))
    a = 7500e3
    r, v = orbit.state(np.linspace(0.0, 20000.0, 201))
    energy = 0.5 * np.einsum("ij,ij->i", v, v) - MU_EARTH_M3_S2 / np.linalg.norm(r, axis=1)
    np.testing.assert_allclose(energy, -MU_EARTH_M3_S2 / (2 * a), rtol=1e-12)
    np.testing.assert_allclose(np.linalg.norm(np.cross(r, v), axis=1), math.sqrt(MU_EARTH_M3_S2 * a * 0.99), rtol=1e-12)
    assert np.linalg.norm(r[0]) == pytest.approx(a * 0.9, rel=1e-14)
    later = ReferenceOrbit.from_problem(load_problem({"orbit": {"elements": el, "start_utc": "2026-03-20T12:10:00Z"}}))
    np.testing.assert_allclose(later.state(0.0)[0], orbit.state(600.0)[0], atol=1e-6)


# ------------------------------------------------------------------- stations


def test_station_state_is_skyfields_geographic_position():
    """Law: a station's GCRS position and velocity are skyfield's wgs84.latlon(...).at(t); its ENU
    columns are orthonormal, right-handed (east × north = up), up along the geodetic vertical
    (a point straight above is at elevation 90°) and north towards the pole's side."""
    from skyfield.api import wgs84

    problem = load_problem({"stations": [_station(altitude_m=1500.0)]})
    orbit = ReferenceOrbit.from_problem(problem)
    station = Station.from_problem(problem)[0]
    t_s = np.array([0.0, 3600.0, 40000.0])
    r, v, enu = station.state(orbit, t_s)
    g = wgs84.latlon(40.0, -105.0, elevation_m=1500.0).at(orbit.times(t_s))
    np.testing.assert_allclose(r, g.position.m.T, atol=1e-6)
    np.testing.assert_allclose(v, g.velocity.m_per_s.T, atol=1e-9)
    np.testing.assert_allclose(np.einsum("nji,njk->nik", enu, enu), np.broadcast_to(np.eye(3), (3, 3, 3)), atol=1e-12)
    np.testing.assert_allclose(np.cross(enu[:, :, 0], enu[:, :, 1]), enu[:, :, 2], atol=1e-12)
    above = r + 1e5 * enu[:, :, 2]
    np.testing.assert_allclose(topocentric(r, enu, above)[2], math.pi / 2, atol=1e-9)
    high = wgs84.latlon(40.0, -105.0, elevation_m=101500.0).at(orbit.times(t_s)).position.m.T
    np.testing.assert_allclose(topocentric(r, enu, high)[2], math.pi / 2, atol=1e-9)
    assert np.all(enu[:, 2, 1] > 0)  # north has a GCRS +z component in the northern hemisphere


def test_topocentric_azimuth_from_north_towards_east():
    """Law: range is the distance; azimuth is measured from north towards east in [0, 2π);
    elevation is the angle above the local horizontal plane."""
    enu = np.eye(3)  # east = x, north = y, up = z
    pts = np.array([[0.0, 10.0, 0.0], [10.0, 0.0, 0.0], [0.0, -10.0, 10.0], [-10.0, 0.0, -10.0]])
    rng, az, el = topocentric(np.zeros(3), enu, pts)
    np.testing.assert_allclose(rng, [10.0, 10.0, math.sqrt(200.0), math.sqrt(200.0)])
    np.testing.assert_allclose(np.degrees(az), [0.0, 90.0, 180.0, 270.0], atol=1e-12)
    np.testing.assert_allclose(np.degrees(el), [0.0, 0.0, 45.0, -45.0], atol=1e-12)


# ------------------------------------------------------------------- passes


@pytest.mark.parametrize("min_elevation_deg", [0.0, 10.0])
def test_passes_agree_with_skyfield_find_events(min_elevation_deg):
    """Law: rise, culmination and set of an ISS TLE over 24 h seen from a station agree with
    skyfield's EarthSatellite.find_events within 1 s, pass by pass, and the maximum elevation is
    the elevation at culmination."""
    from skyfield.api import EarthSatellite, wgs84

    problem = load_problem({"orbit": {"tle": list(ISS)},
                            "stations": [_station(min_elevation_deg=min_elevation_deg)]})
    orbit = ReferenceOrbit.from_problem(problem)
    found = passes(problem, 86400.0, orbit=orbit)
    sat = EarthSatellite(*ISS, ts=timescale())
    t, events = sat.find_events(wgs84.latlon(40.0, -105.0), orbit.start, orbit.times(86400.0),
                                altitude_degrees=min_elevation_deg)
    sec = (t.whole - orbit.start.whole) * 86400.0 + (t.tt_fraction - orbit.start.tt_fraction) * 86400.0
    assert events[0] == 0 and events[-1] == 2  # no pass in progress at either end
    expected = sec.reshape(-1, 3)
    assert len(found) == len(expected) >= 3
    got = np.array([[p.rise_s, p.culmination_s, p.set_s] for p in found])
    np.testing.assert_allclose(got, expected, atol=1.0)
    for p in found:
        el = Station(problem.stations[0]).look(orbit, [p.culmination_s], orbit.state(p.culmination_s)[0])[2][0]
        assert p.max_elevation_deg == pytest.approx(math.degrees(el), abs=1e-9)
        assert p.max_elevation_deg >= min_elevation_deg and not (p.rise_clipped or p.set_clipped)
        assert p.rise_utc.startswith("2008-09-2") and p.rise_utc.endswith("Z")


@pytest.mark.parametrize("min_elevation_deg, ideal_min", [(0.0, 11.55), (10.0, 7.38)])
def test_pass_durations_and_count_are_plausible(min_elevation_deg, ideal_min):
    """Law: over a spherical non-rotating Earth a 500 km circular orbit stays above elevation ε for
    at most 2λ/n, λ = acos(R cos ε / a) − ε (11.55 min at 0°, 7.38 min at 10°). Seen from a WGS84
    station at 40° (geocentric radius 6369 km: λ a little larger) and with the ground track slowed
    by the Earth's rotation to √(n² − 2nω⊕ cos i + ω⊕² cos² φ) for a 51.6° prograde orbit, the
    longest pass is at most 2λ/that rate (+0.5 %) and a near-overhead pass comes within 5 % of it;
    a station at 40° latitude sees about 6 passes a day."""
    for lon in (-105.0, 0.0, 150.0):
        problem = load_problem({"orbit": {"altitude_km": 500.0, "inclination_deg": 51.6},
                                "stations": [_station(longitude_deg=lon, min_elevation_deg=min_elevation_deg)]})
        orbit = ReferenceOrbit.from_problem(problem)
        found = passes(problem, 86400.0, orbit=orbit)
        r_sta = np.linalg.norm(Station(problem.stations[0]).state(orbit, 0.0)[0])
        a, n, eps = R_EARTH_M + 500e3, orbit.mean_motion_rad_s, math.radians(min_elevation_deg)
        lam = math.acos(r_sta * math.cos(eps) / a) - eps
        assert 2 * math.acos(R_EARTH_M * math.cos(eps) / a) - 2 * eps == pytest.approx(ideal_min * 60 * n, rel=1e-3)
        w, phi, inc = EARTH_ROTATION_RAD_S, math.radians(40.0), math.radians(51.6)
        rate = math.sqrt(n**2 - 2 * n * w * math.cos(inc) + (w * math.cos(phi))**2)
        longest = max(p.duration_s for p in found)
        assert longest <= 1.005 * 2 * lam / rate, (lon, longest / 60)
        if max(p.max_elevation_deg for p in found) > 60:
            assert longest >= 0.95 * 2 * lam / rate
        assert 5 <= len(found) <= 8, (lon, len(found))


def test_geo_object_above_its_station_is_one_pass_of_the_whole_day():
    """Law: a geostationary object (equatorial, a = 42164 km) stays above a station on the equator
    at its sub-satellite longitude: one pass of the whole interval, rise and set clipped, near 90°."""
    problem = load_problem({"orbit": {"altitude_km": 35786.0, "inclination_deg": 0.0}})
    orbit = ReferenceOrbit.from_problem(problem)
    from skyfield.framelib import itrs

    r_itrs = np.asarray(itrs.rotation_at(orbit.times(0.0)), float) @ orbit.state(0.0)[0][0]
    lon = math.degrees(math.atan2(r_itrs[1], r_itrs[0]))
    problem = load_problem({"orbit": {"altitude_km": 35786.0, "inclination_deg": 0.0},
                            "stations": [_station(name="below", latitude_deg=0.0, longitude_deg=lon)]})
    found = passes(problem, 86400.0)
    assert len(found) == 1
    p = found[0]
    assert (p.rise_s, p.set_s, p.rise_clipped, p.set_clipped) == (0.0, 86400.0, True, True)
    assert p.max_elevation_deg > 89.0


def test_pass_in_progress_at_the_start_is_clipped():
    """Law: an object already above the mask at t = 0 gives a pass from 0, flagged rise_clipped;
    its set agrees with the full search's."""
    problem = load_problem({"orbit": {"tle": list(ISS)}, "stations": [_station(min_elevation_deg=10.0)]})
    first = passes(problem, 86400.0)[0]
    mid = 0.5 * (first.rise_s + first.culmination_s)
    start = ReferenceOrbit.from_problem(problem).times(mid).utc_iso(places=3)
    later = load_problem({"orbit": {"tle": list(ISS), "start_utc": start},
                          "stations": [_station(min_elevation_deg=10.0)]})
    p = passes(later, 3600.0)[0]
    assert p.rise_clipped and p.rise_s == 0.0 and not p.set_clipped
    assert p.set_s == pytest.approx(first.set_s - mid, abs=0.2)


def test_passes_are_fast():
    """Law (timing): 24 h of an LEO TLE over 6 stations is predicted well within 2 s."""
    sites = [(40, -105), (32, -106), (52, 0), (-30, 150), (10, 80), (64, -147)]
    stations = [_station(name=f"s{k}", latitude_deg=lat, longitude_deg=lon, min_elevation_deg=5.0)
                for k, (lat, lon) in enumerate(sites)]
    problem = load_problem({"orbit": {"tle": list(ISS)}, "stations": stations})
    passes(problem, 600.0)  # imports and the timescale once
    t0 = time.perf_counter()
    found = passes(problem, 86400.0)
    elapsed = time.perf_counter() - t0
    assert len(found) > 10 and {p.station for p in found} <= {s["name"] for s in stations}
    assert elapsed < 2.0, elapsed


# ------------------------------------------------------------------- problem keys


def test_orbit_keys_and_round_trip():
    """Law: today's altitude-only files load unchanged (500 km default); a TLE, elements, stations
    and navigation survive Problem.to_dict() -> load_problem; start_utc defaults to the epoch."""
    assert load_problem({}).orbit.altitude_km == 500.0
    assert load_problem({}).orbit.start_utc_or_default.isoformat() == "2000-01-01T12:00:00+00:00"
    data = {"orbit": {"tle": list(ISS)}, "robots": {"retroreflectors": True},
            "stations": [_station(kind="laser", tracks=["target", "robots"]), _station(name="t", kind="optical")],
            "target": {"retroreflectors": True}, "navigation": {"source": "ground+relative"}}
    p = load_problem(data)
    assert p.orbit.start_utc_or_default == p.orbit.epoch_utc
    assert p.orbit.epoch_utc.isoformat().startswith("2008-09-20T12:25:40.104")
    assert load_problem(p.to_dict()).to_dict() == p.to_dict()
    e = load_problem({"orbit": {"elements": {"a_km": 7000.0, "epoch_utc": "2026-03-20T12:00:00Z"},
                                "start_utc": "2026-03-21T00:00:00Z"}})
    assert e.orbit.altitude_m == pytest.approx(7000e3 - R_EARTH_M)
    assert load_problem(e.to_dict()).to_dict() == e.to_dict()
    assert e.to_dict()["orbit"]["start_utc"] == "2026-03-21T00:00:00Z"


@pytest.mark.parametrize("data, path, words", [
    ({"stations": [_station(latitude_deg=95.0)]}, "stations[0].latitude_deg", ("<= 90", "95")),
    ({"stations": [_station(latitude_deg=-90.5)]}, "stations[0].latitude_deg", (">= -90",)),
    ({"stations": [_station(), _station(name="b", min_elevation_deg=90.0)]}, "stations[1].min_elevation_deg",
     ("< 90",)),
    ({"stations": [_station(min_elevation_deg=-1.0)]}, "stations[0].min_elevation_deg", (">= 0",)),
    ({"stations": [_station(rate_hz=0.0)]}, "stations[0].rate_hz", ("> 0",)),
    ({"stations": [_station(rate_hz=-1.0)]}, "stations[0].rate_hz", ("> 0",)),
    ({"stations": [_station(kind="laser", tracks=["target", "robots"])], "target": {"retroreflectors": True}},
     "stations[0].tracks", ("laser ranging", "retroreflectors", "robots.retroreflectors")),
    ({"stations": [_station(kind="laser")]}, "stations[0].tracks",
     ("laser ranging of the target", "target.retroreflectors")),
    ({"stations": [_station(kind="sonar")]}, "stations[0].kind", ("radar",)),
    ({"stations": [_station(), _station()]}, "stations[1].name", ("duplicate", "'s'")),
    ({"navigation": {"source": "ground"}}, "navigation.source", ("station",)),
    ({"navigation": {"source": "ground+relative"}}, "navigation.source", ("station",)),
    ({"navigation": {"source": "gps"}}, "navigation.source", ("truth",)),
    ({"orbit": {"altitude_km": 500.0, "tle": list(ISS)}}, "orbit.tle", ("one of", "altitude_km")),
    ({"orbit": {"tle": list(ISS), "elements": {"a_km": 7000.0, "epoch_utc": "2026-03-20T12:00:00Z"}}},
     "orbit.elements", ("one of", "orbit.tle")),
    ({"orbit": {"tle": [ISS[0][:68] + "8", ISS[1]]}}, "orbit.tle[0]", ("checksum of line 1 is 7",)),
    ({"orbit": {"tle": [ISS[0], ISS[1][:68] + "0"]}}, "orbit.tle[1]", ("checksum of line 2 is 7",)),
    ({"orbit": {"tle": [ISS[0], _with_checksum(ISS[1][:52] + "15.7x125391563537")]}}, "orbit.tle[1]",
     ("unparsable", "mean motion")),
    ({"orbit": {"tle": [ISS[0][:60], ISS[1]]}}, "orbit.tle[0]", ("69 characters",)),
    ({"orbit": {"tle": [ISS[1], ISS[0]]}}, "orbit.tle[0]", ("start with '1 '",)),
    ({"orbit": {"tle": list(ISS), "start_utc": "2008-10-21T00:00:00Z"}}, "orbit.start_utc", ("30 days", "epoch")),
    ({"orbit": {"elements": {"a_km": 7000.0, "epoch_utc": EPOCH}, "start_utc": "2026-01-01T00:00:00Z"}},
     "orbit.start_utc", ("30 days",)),
    ({"orbit": {"elements": {"a_km": 7000.0, "e": 1.0, "epoch_utc": EPOCH}}}, "orbit.elements.e", ("< 1",)),
    ({"orbit": {"elements": {"a_km": 7000.0, "e": -0.1, "epoch_utc": EPOCH}}}, "orbit.elements.e", (">= 0",)),
    ({"orbit": {"elements": {"a_km": 7000.0, "e": 0.1, "epoch_utc": "2026-03-20T12:00:00Z"}}}, "orbit.elements",
     ("perigee", "below 100 km")),
    ({"orbit": {"tle": [_with_checksum(ISS[0]), _with_checksum(ISS[1][:26] + "0500000" + ISS[1][33:])]}}, "orbit.tle",
     ("perigee", "below 100 km")),
    ({"orbit": {"tle": list(ISS), "inclination_deg": 10.0}}, "orbit.inclination_deg", ("circular",)),
    ({"stations": [_station(colour="red")]}, "stations[0].colour", ("unknown key", "latitude_deg")),
    ({"stations": [_station(), _station(name="b", rate=1.0)]}, "stations[1].rate", ("unknown key", "rate_hz")),
    ({"navigation": {"sigma": 1.0}}, "navigation.sigma", ("unknown key", "source")),
    ({"orbit": {"elements": {"a_km": 7000.0, "epoch_utc": "2026-03-20T12:00:00Z", "ecc": 0.1}}},
     "orbit.elements.ecc", ("unknown key", "mean_anomaly_deg")),
])
def test_bad_input_names_its_key_path(data, path, words):
    """Law: each bad orbit, station or navigation input is one ProblemError naming its key path."""
    assert_error(load_error(data), path, *words)


def test_bad_input_through_overrides():
    """Law: dotted overrides of these keys are validated the same way; a file's altitude_km is
    replaced by a TLE by overriding it with None."""
    assert_error(load_error("paper_capture", {"navigation.source": "ground"}), "navigation.source", "station")
    assert_error(load_error("paper_capture", {"orbit.tle": list(ISS)}), "orbit.tle", "one of")
    p = load_problem("paper_capture", {"orbit.altitude_km": None, "orbit.tle": list(ISS)})
    assert p.orbit.kind == "tle" and p.orbit.altitude_km is None


