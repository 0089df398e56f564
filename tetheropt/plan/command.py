"""``tetheropt plan``: plan the approach of a problem file, save plan.h5 and plots, optionally verify."""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np

from ..errors import ProblemError

DESCRIPTION = """\
Plan the formation's approach of PROBLEM's [approach] section with direct multiple shooting
(IPOPT): from approach.start_position_m to the capture plane approach.standoff_m in front of the
target, at approach.capture_speed_m_s along approach.direction, in the formation's shape with the
arms taut, thrust norm <= robots.max_thrust_n, outside the keep-out sphere, no tether element past
its breaking strain. In the last approach.taut_phase_s (quasi-static arms) every arm carries
approach.arm_tension_n and the 'x' is held rigid and open: the plan thrusts outward with that
tension, so the real tether's hub is pulled into the robots' plane. Objective: approach.objective
("energy", "fuel" or "time").

Prints status, objective, Δv per robot, IPOPT iterations and times; writes into --out:
  plan.h5         the plan (layout: tetheropt.plan.result module docstring / README)
  trajectory.png  hub and robot paths in LVLH
  thrust.png      thrust norm and components per robot
With --verify, flies the plan in the high-fidelity simulator (full tether, from the approach start
through sim.duration_s after arrival), prints the miss at the capture plane next to the plan's
prediction and the capture metrics, and writes verify.json and snapshots.png. A long approach
takes minutes (about 1 s of wall time per 5 s simulated at dt_s = 5e-6).
"""

EPILOG = """\
examples:
  tetheropt plan problems/approach_leo.toml
  tetheropt plan problems/approach_geo.toml --solver solvers/ipopt_fast.toml --out out/geo
  tetheropt plan problems/approach_leo.toml --set approach.objective="fuel" --set robots.max_thrust_n=2
  tetheropt plan problems/approach_leo.toml --set approach.start_position_m=[0,-40,0] \\
      --set approach.duration_s=5 --set robots.max_thrust_n=60 --verify
"""


def register(subparsers) -> None:
    p = subparsers.add_parser("plan", help="plan the approach (multiple shooting, IPOPT); --verify in the simulator",
                              description=DESCRIPTION, epilog=EPILOG,
                              formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("problem", help="problem file with an [approach] section (a path, or a name in problems/)")
    p.add_argument("--solver", default=None, metavar="TOML",
                   help="solver settings file (default: built-in settings = solvers/ipopt.toml)")
    p.add_argument("--set", action="append", metavar="KEY=VALUE", help="override a problem key (repeatable)")
    p.add_argument("--out", help="output folder (default: out/plan/<problem name>)")
    p.add_argument("--verify", action="store_true", help="fly the plan in the simulator and report the miss")
    p.add_argument("--no-plots", action="store_true", help="skip the PNG plots")
    p.set_defaults(func=run)


def plot_plan(plan, out: Path) -> list[Path]:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    st = plan.states()
    files = []
    fig, axes = plt.subplots(1, 2, figsize=(11, 4.5))
    for i in range(plan.robots):
        r = st["robot_pos"][:, i]
        axes[0].plot(r[:, 1], r[:, 0], label=f"robot {i}")
        axes[1].plot(r[:, 1], r[:, 2])
    for ax, lab in zip(axes, ("x radial (m)", "z orbit normal (m)")):
        ax.plot(st["target_pos"][:, 1], st["target_pos"][:, 0 if "radial" in lab else 2], "k*", label="target")
        ax.set_xlabel("y along-track (m)")
        ax.set_ylabel(lab)
        ax.grid(alpha=0.3)
    axes[0].legend(fontsize=8)
    fig.suptitle(f"{plan.problem_name}: planned paths (LVLH), T = {plan.duration_s:.1f} s, {plan.status}")
    fig.tight_layout()
    files.append(out / "trajectory.png")
    fig.savefig(files[-1], dpi=110)
    plt.close(fig)

    fig, axes = plt.subplots(plan.robots, 1, figsize=(9, 1.8 * plan.robots + 1), sharex=True, squeeze=False)
    tt = np.repeat(plan.t, 2)[1:-1]
    for i in range(plan.robots):
        ax = axes[i, 0]
        F = np.repeat(plan.thrust[:, i], 2, axis=0)
        for c, name in enumerate("xyz"):
            ax.plot(tt, F[:, c], lw=0.9, label=f"F{name}")
        ax.plot(tt, np.linalg.norm(F, axis=1), "k", lw=1.3, label="|F|")
        ax.axhline(plan.meta.get("max_thrust_n", np.nan), color="r", ls="--", lw=0.8)
        ax.set_ylabel(f"robot {i} (N)")
        ax.grid(alpha=0.3)
    axes[0, 0].legend(ncol=4, fontsize=8)
    axes[-1, 0].set_xlabel("t (s)")
    fig.suptitle("planned thrust (piecewise constant, LVLH); red: norm bound")
    fig.tight_layout()
    files.append(out / "thrust.png")
    fig.savefig(files[-1], dpi=110)
    plt.close(fig)
    return files


def summary(plan) -> str:
    dv = plan.delta_v_m_s()
    lines = [
        f"plan        {plan.problem_name}  ({plan.settings.get('tether_model')}, {plan.intervals} intervals,"
        f" {plan.settings.get('states')} states)",
        f"status      {plan.status}  ({plan.iterations} IPOPT iterations)",
        f"objective   {plan.objective_kind} = {plan.objective:.6g}",
        f"duration    {plan.duration_s:.3f} s",
        "Δv / robot  " + "  ".join(f"{v:.3f}" for v in dv) + " m/s",
        f"peak |F|    {np.linalg.norm(plan.thrust, axis=2).max():.4g} N (bound {plan.meta.get('max_thrust_n')} N)",
        f"time        build {plan.build_s:.3f} s, solve {plan.solve_s:.3f} s",
    ]
    nt = int(plan.meta.get("taut_intervals", 0))
    if nt:
        lines.insert(-1, f"taut phase  last {nt} intervals ({plan.duration_s * nt / plan.intervals:.4g} s),"
                         f" arm tension {plan.meta.get('arm_tension_n')} N")
    return "\n".join(lines)


def verify_table(r: dict) -> str:
    rows = [("crossed capture plane", r["crossed_capture_plane"], ""),
            ("arrival time (plan / sim)", f"{r['plan_arrival_time_s']:.3f} / {r['sim_crossing_time_s']:.3f}", "s"),
            ("speed along d (plan / sim)", f"{r['plan_speed_m_s']:.4f} / {r['sim_speed_m_s']:.4f}", "m/s"),
            ("arm chord (plan / sim)", f"{r['plan_arm_chord_m']:.4f} / {r['sim_arm_chord_m']:.4f}", "m"),
            ("miss_position_m", f"{r['miss_position_m']:.4g}", "m"),
            ("miss_velocity_m_s", f"{r['miss_velocity_m_s']:.4g}", "m/s"),
            ("miss_shape_m", f"{r['miss_shape_m']:.4g}", "m"),
            ("captured", r.get("captured"), ""),
            ("capture_time_s", r.get("capture_time_s"), "s"),
            ("max_tension_n / breaking", f"{r.get('max_tension_n', float('nan')):.4g} / "
                                         f"{r.get('breaking_load_n', float('nan')):.4g}", "N"),
            ("simulator wall time", f"{r['sim_wall_s']:.1f}", "s")]
    w = max(len(a) for a, _, _ in rows)
    return "\n".join(f"{a:<{w}}  {b} {c}".rstrip() for a, b, c in rows)


def run(args) -> int:
    from .. import load_problem
    from .approach import approach

    from ..cli import parse_overrides, resolve_problem_path

    path = resolve_problem_path(args.problem)
    problem = load_problem(path, parse_overrides(args.set))
    if problem.approach is None:
        raise ProblemError("approach", f"{path}: the problem has no [approach] section to plan")
    out = Path(args.out or Path("out") / "plan" / problem.name)
    out.mkdir(parents=True, exist_ok=True)
    plan = approach(problem, args.solver)
    print(summary(plan))
    plan.save(out / "plan.h5")
    written = [out / "plan.h5"]
    if not args.no_plots:
        written += plot_plan(plan, out)
    if args.verify:
        from .verification import verify

        res, traj = verify(plan, problem, progress=True, return_trajectory=True)
        print("\nverification in the simulator")
        print(verify_table(res))
        (out / "verify.json").write_text(json.dumps(res, indent=2, default=float))
        written.append(out / "verify.json")
        if not args.no_plots:
            from ..viz.snapshots import plot_snapshots

            t_end = float(traj.t[-1])
            times = np.linspace(max(0.0, res["sim_crossing_time_s"] - 0.3), t_end, 6)
            written.append(plot_snapshots(traj, out / "snapshots.png", times_s=times,
                                          title=f"{problem.name}: planned approach flown in the simulator"))
    print("\nwrote " + ", ".join(str(p) for p in written))
    return 0
