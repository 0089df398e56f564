"""Navigation noise of ``navigation.source = "noise"``: white and first-order Gauss-Markov errors."""

import numpy as np

from tetheropt.nav import GaussianNav


class _Obs:
    def __init__(self, t, R=4):
        self.t = t
        self.robot_pos = np.zeros((R, 3))
        self.robot_vel = np.zeros((R, 3))


def _errors(nav, times):
    return np.array([nav(_Obs(t)).robot_pos[:, 0] for t in times])  # (n, R)


def test_gauss_markov_is_stationary_with_exponential_autocorrelation():
    """A first-order Gauss-Markov process e' = -e/τ + w keeps its variance σ² and correlates as
    exp(-Δt/τ): the lag-one correlation at Δt = 0.02 s, τ = 0.5 s is exp(-0.04) = 0.961."""
    sigma, tau, dt = 0.05, 0.5, 0.02
    nav = GaussianNav(sigma, 0.0, np.random.default_rng(3), correlation_s=tau)
    e = _errors(nav, np.arange(40000) * dt).ravel(order="F").reshape(4, -1)  # per robot, in time order
    std = e.std()
    rho = np.mean([np.corrcoef(x[:-1], x[1:])[0, 1] for x in e])
    assert abs(std / sigma - 1.0) < 0.03
    assert abs(rho - np.exp(-dt / tau)) < 0.005


def test_white_noise_is_uncorrelated_and_keeps_its_random_stream():
    """τ = 0: white errors (lag-one correlation ~ 0), drawn as the robots' position then velocity
    errors from one stream, so a seed gives the same sequence as the white model always did."""
    rng = np.random.default_rng(11)
    nav = GaussianNav(0.05, 0.005, np.random.default_rng(11))
    out = nav(_Obs(0.0))
    assert np.array_equal(out.robot_pos, 0.05 * rng.standard_normal((4, 3)))
    assert np.array_equal(out.robot_vel, 0.005 * rng.standard_normal((4, 3)))
    e = _errors(nav, np.arange(20000) * 0.02)[:, 0]
    assert abs(np.corrcoef(e[:-1], e[1:])[0, 1]) < 0.03
