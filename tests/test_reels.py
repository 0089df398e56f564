"""Reels: bad inputs are refused in one line naming what is wrong; reel series survive a file and
a restart. The physics of the reels (momentum, mass, audit, clutch, stall, split/merge, restart) is
verified by the ``reel_*`` cases of :mod:`tetheropt.validation` (tests/test_sim_physics.py)."""

import numpy as np
import pytest

from tetheropt.validation.problems import base_problem
from tetheropt.errors import ProblemError, TetheroptError
from tetheropt.sim import Command, Simulator, Trajectory, restart

LINE = {"tether.topology": "line", "tether.nodes": 9, "tether.arm_length_m": 2.0, "robots.count": 2,
        "reels.enabled": True, "reels.stored_length_m": 0.5, "sim.duration_s": 0.01}


def _problem(**extra):
    return base_problem({**LINE, **extra})


def _problem_error(**extra) -> ProblemError:
    with pytest.raises(ProblemError) as info:
        _problem(**extra)
    err = info.value
    assert "\n" not in str(err), str(err)
    return err


# ------------------------------------------------------------------- problem inputs


def test_clutch_above_the_breaking_load_is_refused():
    """A clutch that slips only above the tether's breaking load protects nothing."""
    breaking = _problem().tether.breaking_load_n
    err = _problem_error(**{"reels.clutch_tension_n": 1.5 * breaking})
    assert err.path == "reels.clutch_tension_n", str(err)
    assert "breaking load" in err.reason and f"{breaking:.4g}" in err.reason, str(err)


@pytest.mark.parametrize("rate", [0.0, -0.5])
def test_reel_rate_bound_must_be_positive(rate):
    err = _problem_error(**{"reels.max_rate_m_s": rate})
    assert err.path == "reels.max_rate_m_s" and "> 0" in err.reason, str(err)


def test_min_length_above_the_arm_is_refused():
    """Each reel of a 2 m 'line' pays out half of it, 1 m: a 1.5 m minimum cannot be met."""
    err = _problem_error(**{"reels.min_length_m": 1.5})
    assert err.path == "reels.min_length_m", str(err)
    assert "arm length 1 m" in err.reason, str(err)


def test_reels_without_a_tether_are_refused():
    err = _problem_error(**{"tether.topology": "none", "robots.count": 1, "tether.nodes": 1})
    assert err.path == "reels.enabled" and "'none'" in err.reason, str(err)


# ------------------------------------------------------------------- commands


def _command_error(problem, command) -> TetheroptError:
    sim = Simulator(problem)
    with pytest.raises(TetheroptError) as info:
        sim.run(lambda t, obs: command, duration_s=1e-3)
    err = info.value
    assert "\n" not in str(err), str(err)
    return err


@pytest.mark.parametrize("rate", [np.zeros(3), np.zeros((2, 1)), np.zeros(1)])
def test_reel_rate_of_the_wrong_shape_is_refused(rate):
    err = _command_error(_problem(), Command(np.zeros((2, 3)), reel_rate=rate))
    assert f"reel_rate of shape {rate.shape}" in str(err) and "(2,)" in str(err), str(err)


@pytest.mark.parametrize("grip", [np.ones(3), np.ones((2, 2))])
def test_grip_of_the_wrong_shape_is_refused(grip):
    err = _command_error(_problem(), Command(np.zeros((2, 3)), grip=grip))
    assert f"grip of shape {grip.shape}" in str(err) and "(2,)" in str(err), str(err)


def test_reel_rate_without_reels_is_refused():
    command = Command(np.zeros((2, 3)), reel_rate=np.array([0.1, 0.0]))
    err = _command_error(_problem(**{"reels.enabled": False}), command)
    assert "reel rate" in str(err) and "reels" in str(err), str(err)


def test_zero_reel_rate_without_reels_is_accepted():
    """Holding (rate 0) is what a robot without a reel does anyway: no error."""
    sim = Simulator(_problem(**{"reels.enabled": False}))
    traj = sim.run(lambda t, obs: Command(np.zeros((2, 3)), reel_rate=np.zeros(2)), duration_s=1e-3)
    assert traj.status == "completed"


# ------------------------------------------------------------------- files and restarts


def test_reel_series_survive_a_file_and_restart_from_it(tmp_path):
    """Arm length, tension, stored length, stowed count, motor rate and command are saved; a restart
    from the loaded file resumes the motor at its recorded rate (mid-slew), not from rest."""
    p = _problem(**{"sim.duration_s": 0.04, "sim.output_rate_hz": 1000.0})
    sim = Simulator(p)
    traj = sim.run(lambda t, obs: Command(np.zeros((2, 3)), reel_rate=np.array([0.5, -0.5])))
    back = Trajectory.load(traj.save(tmp_path / "reel.h5"))
    for name in ("arm_length", "reel_tension", "stored_length", "reel_k", "reel_speed", "reel_command", "arm_nodes"):
        np.testing.assert_array_equal(getattr(traj, name), getattr(back, name), err_msg=name)
    # the motors slew at reels.max_accel_m_s2 (5 m/s²): 0.1 m/s after 0.02 s
    k = int(np.argmin(np.abs(back.t - 0.02)))
    np.testing.assert_allclose(back.reel_speed[k], [0.1, -0.1], rtol=1e-9)
    np.testing.assert_array_equal(back.reel_command[k], [0.5, -0.5])
    again = restart(p, back, 0.02)
    np.testing.assert_array_equal(again.state.reel_speed, back.reel_speed[k])
    np.testing.assert_array_equal(again.observe().reel_tension, back.reel_tension[k])
