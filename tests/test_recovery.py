"""Slip recovery (paper Section 5: a robot that slips dangles from its tether, swings back and
grips again). Each test names the law it checks."""

import warnings

import numpy as np
import pytest

from tetheropt.capture.docked import docked
from tetheropt.capture.recovery import SlipRecovery
from tetheropt.problem import load_problem
from tetheropt.sim import Command

# the paper's 1.15 m cube in deep space, its front face y = −0.575 m; robots near its corners; the
# thrusters raised so that the test can pull a robot off (SlipRecovery itself keeps to 1 N)
DOCK = {"tether.nodes": 29, "sim.dt_s": 1e-5, "reels.enabled": True, "orbit.dynamics": "free",
        "aero.density_kg_m3": 0.0, "robots.max_thrust_n": 500.0, "sim.control_rate_hz": 200.0}
FRONT = np.array([[0.4, -0.575, 0.4], [-0.4, -0.575, 0.4], [-0.4, -0.575, -0.4], [0.4, -0.575, -0.4]])
OUTWARD = np.array([0.0, -1.0, 0.0])  # the front face's normal
CONE_DEG = 30.0  # the pull's direction: uniform over this cone about the outward normal
PULL_S = (0.02, 0.03)  # its duration (a pull shorter than ~15 ms does not tear the 2 kN/m mount)
START_S = (0.1, 0.3)  # its start
BACK_WITHIN_S = 10.0  # the stated bound (measured 4.3-8.1 s over seeds 0-29, docs/servicing.md)
AT_ANCHOR_M = 0.3  # back at its anchor: the new one this close to the lost one (goal_radius_m 0.25)
RECOVERY_THRUST_N = 1.0  # the robots' own thrusters (robots.max_thrust_n of paper_capture)


def _pull(seed):
    """(victim, direction, start, duration) of seeded case ``seed``."""
    rng = np.random.default_rng(seed)
    victim = int(rng.integers(4))
    theta = np.arccos(1.0 - rng.random() * (1.0 - np.cos(np.deg2rad(CONE_DEG))))
    phi = 2.0 * np.pi * rng.random()
    across = np.cos(phi) * np.array([1.0, 0.0, 0.0]) + np.sin(phi) * np.array([0.0, 0.0, 1.0])
    d = np.cos(theta) * OUTWARD + np.sin(theta) * across
    return victim, d, rng.uniform(*START_S), rng.uniform(*PULL_S)


def _slip(seed, limit_s=BACK_WITHIN_S + 2.0, chunk_s=0.5, extra=None):
    """Case ``seed``: from the docked network, the victim pulled by 2 × robots.grip_strength_n
    (a force on its centre added to SlipRecovery's thrust, over whole 5 ms control intervals),
    then flown by SlipRecovery alone until it grips again (and 0.3 s more) or ``limit_s``;
    ``extra`` overrides problem keys. Returns (the controller, events, peak tension, the weakest
    element's load, victim, the pull's start)."""
    p = load_problem("paper_capture", {**DOCK, **(extra or {})})
    sim = docked(p, FRONT)
    rec = SlipRecovery(p, max_thrust_n=RECOVERY_THRUST_N)
    victim, d, t0, dur = _pull(seed)
    pull = 2.0 * p.robots.grip_strength_n * d

    def controller(t, obs):
        cmd = rec(t, obs)
        assert np.linalg.norm(cmd.thrust, axis=1).max() <= RECOVERY_THRUST_N * (1 + 1e-9)
        if t0 <= t < t0 + dur:
            cmd.thrust[victim] += pull
        return cmd

    events, peak, back_at = [], 0.0, None
    while sim.state.t < limit_s and (back_at is None or sim.state.t < back_at + 0.3):
        traj = sim.run(controller, duration_s=chunk_s)
        events += traj.events
        peak = max(peak, float(traj.peak_tension.max()))
        if back_at is None and rec.phase[victim] == rec.HOLD and rec.recoveries:
            back_at = sim.state.t
    return rec, events, peak, float(sim.model.break_load.min()), victim, t0


def _check(seed):
    """(back at its anchor within the bound, its time from the tear) of case ``seed``, asserting what must
    hold in every case: the grip tore, no other robot's grip was lost, no tension reached the
    breaking load."""
    rec, events, peak, load, victim, t0 = _slip(seed)
    torn = [e for e in events if e["kind"] == "release" and e["robot"] == victim]
    assert torn and torn[0]["t"] >= t0, (seed, events)
    assert not [e for e in events if e["kind"] in ("release", "open") and e["robot"] != victim], (seed, events)
    assert not [e for e in events if e["kind"] == "break"], (seed, events)
    assert peak < load, (seed, peak, load)
    regrip = [e for e in events if e["kind"] == "grip" and e["robot"] == victim and e["t"] > torn[-1]["t"]]
    if not regrip:
        return False, np.inf
    back = regrip[0]["t"] - torn[0]["t"]
    assert regrip[0]["value"] < 3.0  # touched down slower than robots.grip_max_speed_m_s
    assert rec.recovery_time[victim] == pytest.approx(back, abs=0.05)  # its own clock: noticed at the next call
    miss = float(np.linalg.norm(rec.anchor[victim] - rec.goal[victim]))  # body frame
    return back <= BACK_WITHIN_S and miss < AT_ANCHOR_M, back


@pytest.fixture(autouse=True)
def _quiet():
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        yield


def test_a_torn_off_robot_is_back_and_gripped_in_9_of_10_cases():
    """A robot torn off by a pull of twice its grip strength (2 × robots.grip_strength_n on its
    centre for 20-30 ms, within 30° of the outward normal; seeded: victim, direction, duration,
    start) is caught by its tether and grips again within BACK_WITHIN_S of the tear in at least
    9 of 10 cases, touching down slower than robots.grip_max_speed_m_s; in every case the grip
    tears, no other grip is lost and every tension stays below the breaking load."""
    results = [_check(seed) for seed in range(10)]
    assert sum(ok for ok, _ in results) >= 9, results


def test_on_a_turning_target_the_robot_returns_to_its_anchor():
    """The goal is the lost anchor in the target's body frame, converted at each call: on a target
    turning at 5 deg/s about its front face's normal, the robot grips again within BACK_WITHIN_S,
    within AT_ANCHOR_M of the anchor it lost, measured in the body frame (3 seeded cases)."""
    for seed in range(3):
        rec, events, _, _, victim, _ = _slip(seed, extra={"target.angular_velocity_deg_s": [0.0, 5.0, 0.0]})
        torn = [e for e in events if e["kind"] == "release" and e["robot"] == victim]
        regrip = [e for e in events if e["kind"] == "grip" and e["robot"] == victim]
        assert torn and regrip and regrip[0]["t"] - torn[0]["t"] <= BACK_WITHIN_S, (seed, events)
        miss = np.linalg.norm(rec.anchor[victim] - rec.goal[victim])
        assert miss < AT_ANCHOR_M, (seed, rec.anchor[victim], rec.goal[victim])


def test_a_robot_that_keeps_its_grip_is_left_alone():
    """No slip, no recovery: the docked network held by SlipRecovery's hold for 1 s keeps every
    grip, every robot stays in phase hold with no thrust and no recovery recorded."""
    p = load_problem("paper_capture", DOCK)
    sim = docked(p, FRONT)
    rec = SlipRecovery(p)
    thrusts = []

    def controller(t, obs):
        cmd = rec(t, obs)
        thrusts.append(np.abs(cmd.thrust).max())
        return cmd

    traj = sim.run(controller, duration_s=1.0)
    assert traj.grip[-1].tolist() == [1, 1, 1, 1]
    assert rec.phase_names == ["hold"] * 4 and not rec.recoveries
    assert np.isnan(rec.recovery_time).all() and max(thrusts) == 0.0
    assert not [e for e in traj.events if e["kind"] in ("release", "open")]


def test_a_commanded_opening_is_not_a_slip():
    """A grip the base controller opens itself (Command.grip 0) is no slip: the robot is left to
    the base (phase hold, no recovery, no thrust)."""
    p = load_problem("paper_capture", DOCK)
    sim = docked(p, FRONT)

    def base(t, obs):
        grip = np.ones(4, np.int64)
        grip[0] = 0 if t >= 0.05 else 1
        return Command(np.zeros((4, 3)), grip=grip)

    rec = SlipRecovery(p, base=base)
    traj = sim.run(rec, duration_s=0.3)
    assert [e["robot"] for e in traj.events if e["kind"] == "open"] == [0]
    assert traj.grip[-1].tolist() == [0, 1, 1, 1]
    assert rec.phase_names == ["hold"] * 4 and not rec.recoveries


def test_the_base_keeps_the_other_robots_and_gets_the_victim_back():
    """SlipRecovery overrides the base's command for a recovering robot only: while the victim is
    arrested and returned the other robots get exactly the base's reel rate, clutch and grip; once
    it grips again the victim gets the base's command too."""
    p = load_problem("paper_capture", DOCK)
    sim = docked(p, FRONT)
    victim, d, t0, dur = _pull(0)

    def base(t, obs):
        return Command(np.zeros((4, 3)), reel_rate=np.full(4, 0.01), clutch=np.full(4, 77.0),
                       grip=np.ones(4, np.int64))

    rec = SlipRecovery(p, base=base, max_thrust_n=RECOVERY_THRUST_N)
    seen = []

    def controller(t, obs):
        cmd = rec(t, obs)
        seen.append((rec.phase[victim], cmd.clutch.copy(), cmd.reel_rate.copy(), cmd.grip.copy()))
        if t0 <= t < t0 + dur:
            cmd.thrust[victim] += 2.0 * p.robots.grip_strength_n * d
        return cmd

    while not rec.recoveries and sim.state.t < BACK_WITHIN_S:
        sim.run(controller, duration_s=0.5)
    sim.run(controller, duration_s=0.05)
    others = [r for r in range(4) if r != victim]
    recovering = [x for x in seen if x[0] != rec.HOLD]
    assert recovering and rec.recoveries
    for _, clutch, rate, grip in recovering:
        assert (clutch[others] == 77.0).all() and (rate[others] == 0.01).all() and (grip[others] == 1).all()
        assert clutch[victim] != 77.0
    _, clutch, rate, _ = seen[-1]
    assert clutch[victim] == 77.0 and rate[victim] == 0.01


def test_unknown_parameters_and_excess_thrust_are_refused():
    """A misspelt parameter, a recovery thrust above robots.max_thrust_n and an unknown mechanism
    are refused in one line each."""
    p = load_problem("paper_capture", {**DOCK, "robots.max_thrust_n": 1.0})
    with pytest.raises(TypeError, match="unknown parameter"):
        SlipRecovery(p, arrest_lenght_m=0.3)
    with pytest.raises(ValueError, match="exceeds robots.max_thrust_n"):
        SlipRecovery(p, max_thrust_n=2.0)
    with pytest.raises(ValueError, match="mechanism"):
        SlipRecovery(p, mechanism="jump")
