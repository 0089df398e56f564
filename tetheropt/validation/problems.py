"""The problems the verification cases run: deep space with nothing moving unless a case says so
(:func:`base_problem`), a shipped problem with overrides, the tumbling-box capture and the gripper
set-up several cases and tests share, and the simulator of a problem."""

from __future__ import annotations

from ..problem import Problem, load_problem

__all__ = ["BASE", "GRIP", "base_problem", "shipped_problem", "capture_problem", "simulator",
           "simulator_unchecked"]

# Deep space, no air, nothing moving unless a case says so: the laws the cases check hold exactly there.
BASE = {
    "name": "validation",
    "orbit": {"dynamics": "free"},
    "aero": {"density_kg_m3": 0.0},
    "target": {"shape": "none"},
    "initial": {"position_m": [0.0, 0.0, 0.0], "velocity_m_s": [0.0, 0.0, 0.0], "normal": [0.0, 0.0, 1.0]},
    "robots": {"grip": False},
    "sim": {"output_rate_hz": 1000.0, "control_rate_hz": 100.0},
}


def base_problem(overrides: dict) -> Problem:
    """:data:`BASE` with ``overrides`` (dotted keys, as ``--set`` takes them)."""
    return load_problem(BASE, overrides)


def shipped_problem(stem: str, overrides: dict) -> Problem:
    """The shipped problem ``problems/<stem>.toml`` with ``overrides`` (found by name, :mod:`tetheropt.resources`)."""
    return load_problem(stem, overrides)


def simulator(problem: Problem):
    """The simulator of ``problem``."""
    from ..sim.simulator import Simulator

    return Simulator(problem)


def simulator_unchecked(problem: Problem):
    """The simulator of ``problem`` without the refusal of an unstable ``sim.dt_s``."""
    from ..sim.model import compile_model
    from ..sim.simulator import Simulator

    return Simulator(problem, compile_model(problem, check_dt=False))


def capture_problem(**extra) -> Problem:
    """A 5-node line swinging into a tumbling, non-cubic box (robots and tether both touch it)."""
    o = {
        "tether.topology": "line", "tether.nodes": 5, "tether.arm_length_m": 1.6, "robots.count": 2,
        "robots.radius_m": 0.1,
        "target.shape": "box", "target.size_m": [0.8, 0.6, 0.5], "target.mass_kg": 20.0,
        "target.angular_velocity_deg_s": [20.0, -15.0, 30.0],
        "initial.position_m": [0.2, -1.0, 0.05], "initial.velocity_m_s": [0.0, 2.0, 0.0],
        "initial.normal": [0.0, 1.0, 0.0],
        "contact.stiffness": 1e5, "contact.restitution": 0.5, "contact.damping_model": "calibrated",
        "sim.dt_s": 1e-5, "sim.duration_s": 1.0, "sim.output_rate_hz": 500.0,
    }
    o.update(extra)
    return base_problem(o)


# One gripping robot just off a tumbling 1 m box.
GRIP = {"tether.topology": "none", "tether.nodes": 1, "robots.count": 1, "robots.grip": True,
        "robots.grip_strength_n": 50.0, "robots.max_thrust_n": 100.0,
        "target.shape": "box", "target.size_m": 1.0, "target.mass_kg": 50.0,
        "target.angular_velocity_deg_s": [0.0, 0.0, 20.0],
        "contact.stiffness": 1e6, "contact.damping_model": "calibrated",
        "sim.dt_s": 1e-4, "sim.output_rate_hz": 1000.0, "sim.control_rate_hz": 100.0}
