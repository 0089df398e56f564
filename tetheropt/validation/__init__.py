"""Verification of the simulator against physical laws with known answers (``tetheropt validate``).

Each case builds a small problem, runs the simulator and compares one measured number with the
reference it must reproduce (a conservation law, a closed-form solution, the contact law's own
prediction), within a tolerance derived from the integrator's known error where one applies.
``run_checks()`` runs them; ``format_checks()`` prints the table the CLI shows. The tests assert
``passed`` on the same :class:`Check` objects, so the numbers a user sees are the tested ones.

Layout: :mod:`.check` (the :class:`Check` record), :mod:`.problems` (the problems the cases run,
shared with the tests), :mod:`.cases` (one module a law: ``momentum``, ``energy``, ``tether``,
``hcw``, ``contact``, ``friction``, ``grip``, ``reels``, ``time_step``; :data:`CHECKS` in table
order) and :mod:`.runner` (:func:`run_checks`, :func:`format_checks`, :func:`validate`).

Cases (name: law — reference):

- ``momentum_linear``, ``momentum_angular``: Σ m v and Σ r × m v + R I ω of nodes + target are
  conserved through a capture with contact and friction (free dynamics, no drag, no thrust).
- ``energy_conservative``: with every damping off, total mechanical energy is conserved to the
  O(h) fluctuation of symplectic Euler, ½ h ω_max.
- ``energy_audit``: with damping, drag, HCW and grips on (paper-like case) the audit closes:
  ΔE = work in − dissipated.
- ``slack_time``, ``slack_time_damped``: a released pre-stretched two-mass line goes slack after a
  quarter period π/2 √(μ/k) (undamped) / at the zero of k s + d ṡ of the damped oscillator.
- ``tension_wave``: a velocity step at one end of a long line reaches a distant element after
  x / √(E/ρ) (the lumped chain's long-wave speed l0 √(k/m) = √(E/ρ)).
- ``hcw_drift``: a lone robot drifts as the closed-form HCW state-transition matrix says.
- ``restitution_*``: a sphere bouncing off a (very heavy) face rebounds with the restitution each
  damping law predicts.
- ``sliding_friction``: a robot pressed onto a face by a force F and sliding decelerates at μ_d F/m.
- ``compression_force_free``: a line shorter than its rest length carries no force.
- ``grip_follow``, ``grip_release``: a gripper closes on a slow touch, rides the tumbling target's
  surface point, and lets go once its load exceeds ``robots.grip_strength_n`` (not before).
- ``reel_momentum_mass``: a drifting line reeled in (nodes taken onto the reel) keeps Σ m v to
  round-off, and the robots' body masses with their stowed nodes add up to the node masses exactly.
- ``reel_audit``: reeling in against the robots' pull, the audit closes with the motor's work
  booked (residual ≤ 1e-3 of it, O(h)).
- ``reel_clutch``: a slipping clutch never lets the tension exceed ``reels.clutch_tension_n``; its
  heat is ∫T dl over the length paid out.
- ``reel_stall``: a motor reeling in against a pull above ``reels.max_tension_n`` holds the arm,
  and reels in at the commanded rate once the pull is below.
- ``reel_split_merge_stable``: reel-in to ``reels.min_length_m`` and pay-out of the whole stored
  length end at those lengths exactly, with one node taken in or let out per nominal element,
  stable and audited at the shipped problems' step.
- ``reel_restart``: ``sim.restart`` from a sample of a reeling run repeats the run's next samples.
- ``dt_bound``: an unstable ``sim.dt_s`` is refused; the bound equals 2(√(1+ζ²) − ζ)/ω of the
  two-mass line, and it is the true stability limit of the integrator.
"""

from .check import Check
from .cases import CHECKS
from .runner import format_checks, run_checks, validate

__all__ = ["Check", "CHECKS", "run_checks", "format_checks", "validate"]
