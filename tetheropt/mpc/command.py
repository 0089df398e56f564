"""``tetheropt track``: fly a plan closed loop (OSQP MPC) or open loop through the capture."""

from __future__ import annotations

import argparse
import json
import math
import warnings
from pathlib import Path

import numpy as np

DESCRIPTION = """\
Fly PLAN (a plan.h5 from `tetheropt plan`) for PROBLEM in the high-fidelity simulator, from the
approach start through the capture window (sim.duration_s after arrival), under the OSQP MPC
tracker (or, with --open-loop, the plan's thrust alone), with PROBLEM's [disturbances]: initial
dispersion of the robots, thrust noise, bias and misalignment, navigation errors (one seed: the
same disturbed case for closed and open loop).

Prints the miss at the capture plane (position, velocity, formation shape, arrival time), the
capture metrics, Δv per robot against the plan's and the MPC's solve-time statistics; writes
into --out: trajectory.h5 (simulator layout, docs/files.md), track.json (all numbers),
tracking_error.png and thrust.png.

A reel-in plan (`tetheropt plan reel-in`) is flown from the state it was planned from (the
trajectory and time it names, or --from TRAJECTORY --at T) for its duration plus 1 s: each
20 ms the tracker solves a QP on the planner's reduced model linearised along the plan, inputs
thrust and arm tension (T_min <= T <= T_max), the reel rate (|rate| <= reels.max_rate_m_s) and
arm length (>= reels.min_length_m) as soft rows, and commands the thrust, the reel rate of its
predicted state and the grippers (armed within mpc.grip_arm_distance_m of the docking point,
slower than robots.grip_max_speed_m_s); its weights are the settings file's [reel_in] keys.
Prints per robot the docking miss, docking speed, peak arm tension against its bound and the
grip; no [disturbances] (pass --no-disturbances when the problem has them).
"""

EPILOG = """\
examples:
  tetheropt plan problems/approach_leo.toml --out out/plan/leo
  tetheropt track problems/approach_leo.toml --plan out/plan/leo/plan.h5
  tetheropt track problems/approach_leo.toml --plan out/plan/leo/plan.h5 --open-loop
  tetheropt track problems/approach_leo.toml --plan plan.h5 --set disturbances.seed=3 \\
      --settings solvers/osqp_mpc.toml --out out/track/seed3
  tetheropt plan reel-in paper_capture --set capture.mode='"active"' --from out/capture/trajectory.h5 \\
      --at 2.365 --out out/reel_in
  tetheropt track paper_capture --set capture.mode='"active"' --plan out/reel_in/plan.h5   (reel-in, tracked)
  tetheropt track paper_capture --set capture.mode='"active"' --plan out/reel_in/plan.h5 --open-loop
"""

CAPTURE_KEYS = ("captured", "capture_time_s", "enclosure", "max_enclosure", "robots_gripping", "relative_speed_m_s",
                "max_tension_n", "tension_margin", "max_penetration_m", "peak_contact_force_n")


def register(subparsers) -> None:
    p = subparsers.add_parser("track", help="fly a plan closed loop (OSQP MPC) or --open-loop, with disturbances",
                              description=DESCRIPTION, epilog=EPILOG,
                              formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("problem", help="the plan's problem file (an approach: with [approach], [disturbances]); a path or a"
                   " name in problems/")
    p.add_argument("--plan", required=True, metavar="H5", help="plan file written by `tetheropt plan`")
    p.add_argument("--settings", default="solvers/osqp_mpc.toml", metavar="TOML",
                   help="MPC settings file (default: solvers/osqp_mpc.toml)")
    p.add_argument("--set", action="append", metavar="KEY=VALUE", help="override a problem key (repeatable)")
    p.add_argument("--out", help="output folder (default: out/track/<problem name>[-open-loop])")
    p.add_argument("--open-loop", action="store_true", help="fly the same disturbed case without feedback")
    p.add_argument("--no-disturbances", action="store_true", help="ignore [disturbances] (nominal flight)")
    p.add_argument("--from", dest="from_trajectory", metavar="TRAJECTORY",
                   help="(reel-in plan) trajectory.h5 to start from (default: the one the plan names)")
    p.add_argument("--at", type=float, metavar="T", help="(reel-in plan) the time (s) of the start in --from")
    p.add_argument("--no-plots", action="store_true", help="skip the PNG plots")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.set_defaults(func=run)


def _f(v, unit="", digits=4) -> str:
    if isinstance(v, bool):
        return "yes" if v else "no"
    if isinstance(v, (int, np.integer)):
        return f"{v}{unit}"
    if isinstance(v, float) and (math.isnan(v) or math.isinf(v)):
        return "-" if math.isnan(v) else "inf"
    return f"{v:.{digits}g}{unit}"


def report(m: dict) -> str:
    """The text the command prints, from a flight's metrics."""
    lines = [f"mode: {m['mode']}   disturbed: {_f(m['disturbed'])} (seed {m['seed']})   sim: {m['sim_status']}"]
    lines.append("miss at the capture plane (simulator vs plan):")
    lines.append(f"  position {_f(m['miss_position_m'], ' m')}   velocity {_f(m['miss_velocity_m_s'], ' m/s')}"
                 f"   shape {_f(m['miss_shape_m'], ' m')}   arrival time {_f(m['arrival_time_error_s'], ' s')}"
                 f"   crossed: {_f(m['crossed_capture_plane'])}")
    lines.append(f"  speed {_f(m['sim_speed_m_s'], ' m/s')} (plan {_f(m['plan_speed_m_s'], ' m/s')})   arm chord"
                 f" {_f(m['sim_arm_chord_m'], ' m')} (plan {_f(m['plan_arm_chord_m'], ' m')})")
    if "tracking_error_max_m" in m:
        lines.append(f"  tracking error along the approach: max {_f(m['tracking_error_max_m'], ' m')},"
                     f" rms {_f(m['tracking_error_rms_m'], ' m')}")
    lines.append("capture: " + "   ".join(f"{k} {_f(m[k])}" for k in CAPTURE_KEYS if k in m))
    dv, pdv = m["delta_v_m_s"], m["plan_delta_v_m_s"]
    lines.append("Δv per robot, m/s (flown / plan): " + "   ".join(f"{a:.3f}/{b:.3f}" for a, b in zip(dv, pdv)))
    lines.append(f"thrust: max command {_f(m['max_command_n'], ' N')}, actuator saturations"
                 f" {m['actuator_saturations']}")
    if m["mode"] == "closed-loop":
        lines.append(f"MPC (horizon {m['mpc_horizon']}, {m['mpc_rate_hz']:g} Hz, {m['mpc_variables']} variables,"
                     f" {m['mpc_constraints']} constraints, {m['mpc_thrust_facets']}-facet thrust polytope):"
                     f" {m['mpc_steps']} steps")
        lines.append(f"  step ms: median {_f(m['mpc_step_median_ms'])}  p99 {_f(m['mpc_step_p99_ms'])}"
                     f"  max {_f(m['mpc_step_max_ms'])}   (OSQP solve: median {_f(m['mpc_solve_median_ms'])}"
                     f"  p99 {_f(m['mpc_solve_p99_ms'])})   iterations median {_f(m['mpc_iterations_median'])}"
                     f"   warm starts from the prediction {m.get('mpc_predicted_warm_starts', 0)}")
        lines.append(f"  failures (fallback to plan + LQR) {m['mpc_failures']}   statuses {m['mpc_status_counts']}"
                     f"   keep-out slack max {_f(m['mpc_keep_out_slack_max_m'], ' m')}")
    return "\n".join(lines)


def plot_flight(flight, plan, fmax: float, out: Path) -> list[Path]:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    paths = []
    fig, ax = plt.subplots(figsize=(8, 4))
    if flight.tracking_error_m.size:
        for r in range(flight.tracking_error_m.shape[1]):
            ax.semilogy(flight.tracking_t, np.maximum(flight.tracking_error_m[:, r], 1e-9), label=f"robot {r}")
    ax.set_xlabel("t (s)")
    ax.set_ylabel("|position − reference| (m)")
    ax.set_title(f"tracking error ({flight.mode})")
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize=8)
    fig.tight_layout()
    paths.append(out / "tracking_error.png")
    fig.savefig(paths[-1], dpi=110)
    plt.close(fig)

    fig, ax = plt.subplots(figsize=(8, 4))
    for r in range(flight.delivered.shape[1]):
        ax.step(flight.times, np.linalg.norm(flight.commands[:, r], axis=1), where="post", lw=0.8,
                label=f"robot {r} command")
    tp = np.concatenate([plan.t[:-1], plan.t[-1:]])
    pn = np.linalg.norm(plan.thrust, axis=2)
    for r in range(pn.shape[1]):
        ax.step(tp, np.r_[pn[:, r], pn[-1, r]], where="post", ls="--", lw=0.8, color="k", alpha=0.5,
                label="plan" if r == 0 else None)
    ax.axhline(fmax, color="r", lw=0.8, label="max_thrust_n")
    ax.set_xlabel("t (s)")
    ax.set_ylabel("|thrust| (N)")
    ax.set_title(f"thrust ({flight.mode})")
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize=7, ncol=2)
    fig.tight_layout()
    paths.append(out / "thrust.png")
    fig.savefig(paths[-1], dpi=110)
    plt.close(fig)
    return paths


def reel_in_report(m: dict) -> str:
    """The text the command prints for a reel-in flight, from its metrics."""
    lines = [f"mode: {m['mode']}   sim: {m['sim_status']}   from t = {m['start_time_s']:.4g} s for"
             f" {m['plan_duration_s']:.4g} s + {m['hold_s']:g} s"]
    for i in range(m["robots"]):
        gt = m["grip_time_s"][i]
        lines.append(f"  robot {i}: docking miss {m['docking_miss_m'][i]:.4f} m, speed {m['docking_speed_m_s'][i]:.3f} m/s"
                     f" (grip limit {m['grip_max_speed_m_s']:.3g}), max arm tension {m['max_tension_n'][i]:.4g} N"
                     f" (bound {m['tension_bound_n']:.4g}), grip {'closed at %.3f s' % gt if gt is not None else 'open'}")
    if "tracking_error_max_m" in m:
        lines.append(f"  tracking error: max {_f(m['tracking_error_max_m'], ' m')}, rms {_f(m['tracking_error_rms_m'], ' m')}")
    if m["mode"] == "closed-loop":
        lines.append(f"MPC (horizon {m['mpc_horizon']}, {m['mpc_rate_hz']:g} Hz, {m['mpc_variables']} variables,"
                     f" {m['mpc_constraints']} constraints): {m['mpc_steps']} steps, step ms median"
                     f" {_f(m['mpc_step_median_ms'])} p99 {_f(m['mpc_step_p99_ms'])} (OSQP solve median"
                     f" {_f(m['mpc_solve_median_ms'])}), iterations median {_f(m['mpc_iterations_median'])},"
                     f" failures {m['mpc_failures']}, reel-row slack max {_f(m['mpc_keep_out_slack_max_m'])}")
    return "\n".join(lines)


def run(args) -> int:
    from .. import load_problem
    from ..errors import TetheroptError
    from ..cli import parse_overrides, resolve_problem_path
    from ..plan import Plan
    from .flight import fly

    problem = load_problem(resolve_problem_path(args.problem), parse_overrides(args.set))
    plan = Plan.load(args.plan)
    if plan.kind == "reel-in":
        return _run_reel_in(args, problem, plan)
    if args.from_trajectory is not None or args.at is not None:
        raise TetheroptError("track: --from and --at are for reel-in plans (this plan is an approach)")
    out = Path(args.out) if args.out else Path("out") / "track" / (problem.name + ("-open-loop" if args.open_loop
                                                                                    else ""))
    out.mkdir(parents=True, exist_ok=True)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        flight = fly(plan, problem, "open-loop" if args.open_loop else "mpc", settings=args.settings,
                     disturbed=not args.no_disturbances, progress=not args.quiet)
    print(f"{problem.name}: plan {args.plan} ({plan.duration_s:g} s, {plan.intervals} intervals)")
    print(report(flight.metrics))
    for w in caught:
        print(f"warning: {w.message}")
    flight.trajectory.save(out / "trajectory.h5")
    m = dict(flight.metrics)
    (out / "track.json").write_text(json.dumps(m, indent=2, default=lambda v: v.tolist() if hasattr(v, "tolist")
                                               else str(v)))
    written = [out / "trajectory.h5", out / "track.json"]
    if not args.no_plots:
        written += plot_flight(flight, plan, problem.robots.max_thrust_n, out)
    print("wrote " + ", ".join(str(p) for p in written))
    return 0


def _run_reel_in(args, problem, plan) -> int:
    from ..errors import TetheroptError
    from .flight import fly

    start = None
    if (args.from_trajectory is None) != (args.at is None):
        raise TetheroptError("track: --from TRAJECTORY and --at T go together")
    if args.from_trajectory is not None:
        if not Path(args.from_trajectory).is_file():
            raise TetheroptError(f"track: --from: trajectory file not found: {args.from_trajectory}")
        start = (str(Path(args.from_trajectory).resolve()), float(args.at))
    out = Path(args.out) if args.out else Path("out") / "track" / (problem.name + "-reel-in"
                                                                    + ("-open-loop" if args.open_loop else ""))
    out.mkdir(parents=True, exist_ok=True)
    flight = fly(plan, problem, "open-loop" if args.open_loop else "mpc", settings=args.settings, start=start,
                 disturbed=not args.no_disturbances, progress=not args.quiet)
    print(f"{problem.name}: reel-in plan {args.plan} ({plan.duration_s:g} s, {plan.intervals} intervals)")
    print(reel_in_report(flight.metrics))
    flight.trajectory.save(out / "trajectory.h5")
    (out / "track.json").write_text(json.dumps(flight.metrics, indent=2, default=lambda v: v.tolist()
                                               if hasattr(v, "tolist") else str(v)))
    written = [out / "trajectory.h5", out / "track.json"]
    if not args.no_plots:
        written += plot_flight(flight, plan, problem.robots.max_thrust_n, out)
    print("wrote " + ", ".join(str(p) for p in written))
    return 0
