"""Sensor and actuator error models and the initial-state dispersion (see the package docstring).

Random streams: one ``numpy.random.SeedSequence(disturbances.seed)`` spawns three independent
generators, for (0) the initial dispersion, (1) the thrusters (bias and misalignment first, then
the per-step noise) and (2) navigation. A controller's behaviour therefore never shifts another
stream: open loop and closed loop on one seed get the same start errors, the same thruster
biases and misalignments and the same noise sequence, step for step.
"""

from __future__ import annotations

import copy
import dataclasses
import math

import numpy as np

from ..errors import TetheroptError
from ..sim.simulator import Command


class Truth:
    """Perfect navigation: the observation as the simulator made it."""

    def __call__(self, obs):
        return obs


class GaussianNav:
    """Gaussian navigation errors on the robots' positions (m) and velocities (m/s), each axis,
    each robot; the target's state and the tether nodes are left at truth.

    ``correlation_s = 0``: white, redrawn at every call. ``correlation_s = τ > 0``: first-order
    Gauss-Markov, ``e(t + Δt) = φ e(t) + σ √(1 − φ²) ε`` with ``φ = exp(−Δt/τ)`` over the time
    between calls, stationary at σ (the error a tracker cannot average away within τ)."""

    def __init__(self, position_sigma_m: float, velocity_sigma_m_s: float, rng: np.random.Generator,
                 correlation_s: float = 0.0):
        self.position_sigma_m = float(position_sigma_m)
        self.velocity_sigma_m_s = float(velocity_sigma_m_s)
        self.correlation_s = float(correlation_s)
        self.rng = rng
        self._err = None  # (2, R, 3) standard-normal state of the Gauss-Markov process
        self._t = None

    def _draw(self, t, R):
        eps = self.rng.standard_normal((2, R, 3))
        if self.correlation_s <= 0.0 or self._err is None or self._err.shape[1] != R:
            self._err = eps
        else:
            phi = math.exp(-max(float(t) - self._t, 0.0) / self.correlation_s)
            self._err = phi * self._err + math.sqrt(1.0 - phi * phi) * eps
        self._t = float(t)
        return self.position_sigma_m * self._err[0], self.velocity_sigma_m_s * self._err[1]

    def __call__(self, obs):
        dp, dv = self._draw(getattr(obs, "t", 0.0), obs.robot_pos.shape[0])
        if dataclasses.is_dataclass(obs):
            return dataclasses.replace(obs, robot_pos=obs.robot_pos + dp, robot_vel=obs.robot_vel + dv)
        out = copy.copy(obs)  # any object with robot_pos / robot_vel (benchmarks, tests)
        out.robot_pos, out.robot_vel = obs.robot_pos + dp, obs.robot_vel + dv
        return out


def _rotation(axis: np.ndarray, angle: float) -> np.ndarray:
    a = axis / np.linalg.norm(axis)
    K = np.array([[0, -a[2], a[1]], [a[2], 0, -a[0]], [-a[1], a[0], 0]])
    return np.eye(3) + math.sin(angle) * K + (1 - math.cos(angle)) * K @ K


class ThrusterErrors:
    """Commanded -> delivered thrust of each robot: ``F = (1 + b_r) · M_r · (F_cmd ∘ (1 + σ ε))``.

    - ``σ ε``: relative noise, ``ε ~ N(0, 1)`` per robot and axis, redrawn every control step;
    - ``b_r = ± thrust_bias``, the sign drawn once per robot (a scale error of known size);
    - ``M_r``: rotation by ``thrust_misalignment_deg`` about a random axis, drawn once per robot.

    The delivered thrust is limited to ``max_thrust_n`` (a thruster cannot give more); every
    limited command is counted in :attr:`saturations`, never hidden.
    """

    def __init__(self, robots: int, noise_sigma: float, bias: float, misalignment_deg: float,
                 max_thrust_n: float, rng: np.random.Generator):
        self.rng = rng
        self.noise_sigma = float(noise_sigma)
        self.bias = float(bias) * rng.choice([-1.0, 1.0], size=robots)  # (R,) relative scale error
        axes = rng.standard_normal((robots, 3))
        self.rotation = np.stack([_rotation(ax, math.radians(misalignment_deg)) for ax in axes])  # (R,3,3)
        self.max_thrust_n = float(max_thrust_n)
        self.saturations = 0

    def __call__(self, thrust: np.ndarray) -> np.ndarray:
        thrust = np.asarray(thrust, float)
        noisy = thrust * (1.0 + self.noise_sigma * self.rng.standard_normal(thrust.shape))
        out = (1.0 + self.bias)[:, None] * np.einsum("rij,rj->ri", self.rotation, noisy)
        norm = np.linalg.norm(out, axis=1)
        over = norm > self.max_thrust_n
        if np.any(over):
            self.saturations += int(over.sum())
            out[over] *= (self.max_thrust_n / norm[over])[:, None]
        return out


class Sensed:
    """``controller(t, sensor(obs))``, then ``actuator(thrust)``: the controller as the plant sees it.

    A controller may return a thrust array or a :class:`~tetheropt.sim.Command` (whose thrust the
    actuator acts on; its reel, clutch and gripper commands pass unchanged). Exposes the
    commanded thrust in :attr:`commands` (list of (t, (R, 3))) and the delivered thrust in
    :attr:`delivered`, so that tests and reports can check both.
    """

    def __init__(self, controller, sensor=None, actuator=None, record: bool = True):
        self.controller = controller
        self.sensor = sensor if sensor is not None else Truth()
        self.actuator = actuator
        self.record = record
        self.commands: list = []
        self.delivered: list = []

    def __call__(self, t, obs):
        got = self.controller(t, self.sensor(obs))
        command = got if isinstance(got, Command) else None
        cmd = np.asarray(got.thrust if command is not None else got, float)
        out = self.actuator(cmd) if self.actuator is not None else cmd
        if self.record:
            self.commands.append((float(t), cmd.copy()))
            self.delivered.append((float(t), out.copy()))
        return dataclasses.replace(command, thrust=out) if command is not None else out


def initial_dispersion(robots: int, position_sigma_m: float, velocity_sigma_m_s: float,
                       rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    """Start-state errors of the robots, ``(dpos (R,3) m, dvel (R,3) m/s)``, Gaussian per axis."""
    return (position_sigma_m * rng.standard_normal((robots, 3)),
            velocity_sigma_m_s * rng.standard_normal((robots, 3)))


def apply_initial_dispersion(sim, dpos: np.ndarray, dvel: np.ndarray) -> dict:
    """Move the robots of a :class:`~tetheropt.sim.Simulator` (before ``run``) by ``dpos, dvel``.

    Topology 'none': each robot node moves by its own offset. Tethered formations: a robot cannot
    start beyond its arm's length, so each arm is moved as a whole, consistently: the hub gets the
    robots' mean offset, the arm's nodes the offset interpolated linearly (by rest length from the
    hub) between the hub's and the robot's, and the outward component of a robot's offset relative
    to the hub along its (straight, unstretched) arm is reflected inward (same size, so the arm
    goes slightly slack instead of stretching by metres); where the sideways part still makes the
    chord longer than the arm's start length, the robot is drawn in along its line to the hub to
    that length (no element starts more stretched than planned). Returns what was applied:
    ``{"robot_dpos": (R,3), "robot_dvel": (R,3), "reflected": int}``.
    """
    m, s = sim.model, sim.state
    rn = np.asarray(m.robot_nodes)
    dpos = np.array(dpos, float)
    dvel = np.array(dvel, float)
    reflected = 0
    edges = np.asarray(m.edges)
    if edges.size == 0:
        s.pos[rn] += dpos
        s.vel[rn] += dvel
        return {"robot_dpos": dpos, "robot_dvel": dvel, "reflected": 0}
    if sim.problem.tether.topology not in ("x", "star"):
        raise TetheroptError(f"initial dispersion: topology {sim.problem.tether.topology!r} not supported")
    hub = 0  # the simulator's hub is node 0 (topology module)
    mean_p, mean_v = dpos.mean(axis=0), dvel.mean(axis=0)
    for r, node in enumerate(rn):
        arm = s.pos[node] - s.pos[hub]
        length = np.linalg.norm(arm)
        u = arm / max(length, 1e-12)
        rel = dpos[r] - mean_p
        out = rel @ u
        if out > 0:
            rel = rel - 2 * out * u
            reflected += 1
        # a sideways offset alone lengthens the chord (0.5 m on a 2 m arm: +3 %, ~900 N): the robot
        # is kept within the arm's start length, on the line from the hub to where it was drawn
        chord = np.linalg.norm(arm + rel)
        if chord > length:
            rel = (arm + rel) * (length / chord) - arm
        dpos[r] = mean_p + rel
    # per node, its fraction along the chain from the hub to its robot
    frac, arm_of = _arm_fractions(edges, hub, rn, np.asarray(s.rest, float), s.pos.shape[0])
    for i in range(s.pos.shape[0]):
        if arm_of[i] < 0:
            s.pos[i] += mean_p
            s.vel[i] += mean_v
        else:
            a = arm_of[i]
            s.pos[i] += mean_p + frac[i] * (dpos[a] - mean_p)
            s.vel[i] += mean_v + frac[i] * (dvel[a] - mean_v)
    return {"robot_dpos": dpos, "robot_dvel": dvel, "reflected": reflected}


def _arm_fractions(edges, hub, robot_nodes, rest, n_nodes):
    """For each node: the robot arm it belongs to (−1 for the hub) and its rest-length fraction."""
    adj: dict[int, list[tuple[int, float]]] = {i: [] for i in range(n_nodes)}
    for e, (i, j) in enumerate(edges):
        adj[int(i)].append((int(j), float(rest[e])))
        adj[int(j)].append((int(i), float(rest[e])))
    dist = np.full(n_nodes, np.inf)
    dist[hub] = 0.0
    parent = np.full(n_nodes, -1)
    stack = [hub]
    while stack:
        i = stack.pop()
        for j, w in adj[i]:
            if not np.isfinite(dist[j]):
                dist[j] = dist[i] + w
                parent[j] = i
                stack.append(j)
    arm_of = np.full(n_nodes, -1)
    frac = np.zeros(n_nodes)
    for a, rnode in enumerate(robot_nodes):
        L = dist[rnode]
        i = int(rnode)
        while i != hub and i >= 0:
            arm_of[i] = a
            frac[i] = dist[i] / L
            i = int(parent[i])
    return frac, arm_of


class DisturbedCase:
    """The disturbed case of a problem's ``[disturbances]`` (zeros when the section is absent).

    ``case.wrap(controller)`` -> a controller for the simulator (nav errors in, thruster errors
    out); ``case.prepare(sim)`` applies the initial dispersion to a fresh simulator. Build a new
    case (same seed) for every flight: each holds its own random streams.
    """

    def __init__(self, problem, seed: int | None = None):
        from ..problem import Disturbances

        d = problem.disturbances if problem.disturbances is not None else Disturbances()
        self.disturbances = d
        self.seed = int(d.seed if seed is None else seed)
        R = problem.robots.count
        g_init, g_thr, g_nav = (np.random.default_rng(s) for s in np.random.SeedSequence(self.seed).spawn(3))
        self.dpos, self.dvel = initial_dispersion(R, d.initial_position_sigma_m, d.initial_velocity_sigma_m_s, g_init)
        self.thrusters = ThrusterErrors(R, d.thrust_noise_sigma, d.thrust_bias, d.thrust_misalignment_deg,
                                        problem.robots.max_thrust_n, g_thr)
        source = problem.navigation.source
        self.source = source
        if source in ("ground", "ground+relative"):
            from .ground import GroundNav

            self.sensor = GroundNav(problem, g_nav)
        elif source == "noise" and (d.nav_position_sigma_m > 0 or d.nav_velocity_sigma_m_s > 0):
            self.sensor = GaussianNav(d.nav_position_sigma_m, d.nav_velocity_sigma_m_s, g_nav,
                                      problem.navigation.noise_correlation_s)
        else:
            self.sensor = Truth()
        self.applied: dict = {}

    @property
    def any(self) -> bool:
        d = self.disturbances
        if self.source in ("ground", "ground+relative"):
            return True
        return any(getattr(d, k) > 0 for k in ("initial_position_sigma_m", "initial_velocity_sigma_m_s",
                                               "thrust_noise_sigma", "thrust_bias", "thrust_misalignment_deg",
                                               "nav_position_sigma_m", "nav_velocity_sigma_m_s"))

    def wrap(self, controller, record: bool = True) -> Sensed:
        return Sensed(controller, self.sensor, self.thrusters, record=record)

    def prepare(self, sim) -> dict:
        self.applied = apply_initial_dispersion(sim, self.dpos, self.dvel)
        return self.applied
