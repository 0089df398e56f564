"""``tetheropt plan``: plan the approach of a problem file (or, ``tetheropt plan reel-in``, the reel-in
from a simulated capture), save plan.h5 and plots, optionally verify."""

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
  plan.h5         the plan (layout: tetheropt.plan.result module docstring, docs/files.md)
  trajectory.png  hub and robot paths in LVLH
  thrust.png      thrust norm and components per robot
With --verify, flies the plan in the high-fidelity simulator (full tether, from the approach start
through sim.duration_s after arrival), prints the miss at the capture plane next to the plan's
prediction and the capture metrics, and writes verify.json and snapshots.png. A long approach
takes minutes (about 1 s of wall time per 5 s simulated at dt_s = 5e-6).

tetheropt plan reel-in PROBLEM --from trajectory.h5 --at T
  Plan the reel-in after the net has wrapped the target: from the simulated state at time T of
  trajectory.h5 (written by `tetheropt simulate` for the same PROBLEM, reels enabled), each robot
  reels its arm in (rate <= reels.max_rate_m_s, slew <= reels.max_accel_m_s2, length >=
  reels.min_length_m, tension within [0.1 N, min(reels.max_tension_n, robots.grip_strength_n,
  breaking load)/1.5], thrust <= robots.max_thrust_n) and lands on the target's surface at a point
  the optimiser chooses on the face it hangs over, below half robots.grip_max_speed_m_s. Each arm
  pulls from its anchor: the last arm node, counted from the hub, touching the target at T (a start
  whose arms touch nothing is refused). --objective: "time" (default), "energy" or "peak_tension".
  Writes plan.h5 and reel_in.png (arm lengths, reel rates, tensions vs time); --verify flies the
  plan in the simulator from that state (thrust and reel rate open loop, grippers armed) and prints
  per robot the docking miss, the docking speed relative to the surface, the peak arm tension
  against its bound and whether its gripper closed (verify.json). `tetheropt track PROBLEM --plan
  plan.h5` flies it under the OSQP tracker instead (feedback on the measured robots).
"""

EPILOG = """\
examples:
  tetheropt plan problems/approach_leo.toml
  tetheropt plan problems/approach_geo.toml --solver solvers/ipopt_fast.toml --out out/geo
  tetheropt plan problems/approach_leo.toml --set approach.objective="fuel" --set robots.max_thrust_n=2
  tetheropt plan problems/approach_leo.toml --set approach.start_position_m=[0,-40,0] \\
      --set approach.duration_s=5 --set robots.max_thrust_n=60 --verify
  tetheropt simulate paper_capture --set capture.mode='"active"' --out out/capture
  tetheropt plan reel-in paper_capture --set capture.mode='"active"' --from out/capture/trajectory.h5 \\
      --at 1.2 --verify --out out/reel_in
  tetheropt track paper_capture --set capture.mode='"active"' --plan out/reel_in/plan.h5
"""


def register(subparsers) -> None:
    p = subparsers.add_parser("plan", help="plan the approach, or (plan reel-in) the reel-in after a capture;"
                                           " --verify in the simulator",
                              description=DESCRIPTION, epilog=EPILOG,
                              formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("problem", help="problem file with an [approach] section (a path, or a name in problems/);"
                                   " or the word reel-in, followed by the problem file")
    p.add_argument("reel_problem", nargs="?", metavar="PROBLEM", help="(plan reel-in) the problem file")
    p.add_argument("--from", dest="from_trajectory", metavar="TRAJECTORY",
                   help="(plan reel-in) trajectory.h5 of a simulated capture of PROBLEM")
    p.add_argument("--at", type=float, metavar="T", help="(plan reel-in) the time (s) of the start in --from")
    p.add_argument("--objective", choices=("time", "energy", "peak_tension"), default=None,
                   help="(plan reel-in) time (default), energy or peak_tension")
    p.add_argument("--intervals", type=int, default=None, help="(plan reel-in) shooting intervals (default 40)")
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

    if args.problem == "reel-in":
        return run_reel_in(args)
    extra = [f"--{k.replace('_', '-')}" for k in ("from_trajectory", "at", "objective", "intervals")
             if getattr(args, k) is not None]
    if args.reel_problem is not None or extra:
        raise ProblemError("plan", f"{' '.join(extra) or args.reel_problem}: only for `tetheropt plan reel-in PROBLEM"
                                   " --from trajectory.h5 --at T`")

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


def reel_in_summary(plan) -> str:
    m = plan.meta
    lines = [
        f"reel-in     {plan.problem_name}  ({plan.intervals} intervals, {plan.settings.get('integrator')},"
        f" {plan.settings.get('variables')} variables), from t = {m.get('start_time_s', 0.0):.4g} s",
        f"status      {plan.status}  ({plan.iterations} IPOPT iterations)",
        f"objective   {plan.objective_kind} = {plan.objective:.6g}",
        f"duration    {plan.duration_s:.4f} s",
        "arm length  " + "  ".join(f"{a:.3f}->{b:.3f}" for a, b in zip(plan.arm_length[0], plan.arm_length[-1])) + " m",
        f"tension     peak {np.max(plan.tension):.4g} N (bounds {m.get('min_tension_n'):.3g}-{m.get('max_tension_n'):.4g} N)",
        "dock speed  " + "  ".join(f"{v:.3f}" for v in m.get("docking_relative_speed_m_s", [])) +
        f" m/s (limit {m.get('dock_speed_limit_m_s'):.3g})",
        "dock faces  " + " ".join(str(f) for f in m.get("docking_faces", [])),
        f"time        build {plan.build_s:.3f} s, solve {plan.solve_s:.3f} s",
    ]
    return "\n".join(lines)


def plot_reel_in(plan, out: Path) -> Path:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    m = plan.meta
    tt = np.repeat(plan.t, 2)[1:-1]
    fig, axes = plt.subplots(3, 1, figsize=(9, 8), sharex=True)
    for r in range(plan.robots):
        axes[0].plot(plan.t, plan.arm_length[:, r], label=f"robot {r}")
        axes[1].plot(tt, np.repeat(plan.reel_rate[:, r], 2), lw=1.0)
        if m.get("reel_rate_nodes_m_s") is not None:
            axes[1].plot(plan.t, np.asarray(m["reel_rate_nodes_m_s"])[:, r], ".", ms=3, color=f"C{r}")
        axes[2].plot(tt, np.repeat(plan.tension[:, r], 2), lw=1.0)
    axes[0].axhline(m.get("min_length_m", np.nan), color="r", ls="--", lw=0.8)
    for s_ in (1, -1):
        axes[1].axhline(s_ * m.get("max_reel_rate_m_s", np.nan), color="r", ls="--", lw=0.8)
    axes[2].axhline(m.get("max_tension_n", np.nan), color="r", ls="--", lw=0.8)
    axes[2].axhline(m.get("min_tension_n", np.nan), color="r", ls=":", lw=0.8)
    axes[0].set_ylabel("arm length (m)")
    axes[1].set_ylabel("reel rate (m/s, + in)")
    axes[2].set_ylabel("tension (N)")
    axes[2].set_xlabel(f"t − {m.get('start_time_s', 0.0):.4g} s")
    axes[0].legend(fontsize=8)
    for ax in axes:
        ax.grid(alpha=0.3)
    fig.suptitle(f"{plan.problem_name}: reel-in ({plan.objective_kind}), {plan.status}; red: bounds,"
                 " dots: rates at the nodes")
    fig.tight_layout()
    path = out / "reel_in.png"
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def reel_in_verify_table(r: dict) -> str:
    rows = []
    for i in range(r["robots"]):
        gt = r["grip_time_s"][i]
        rows.append(f"robot {i}: miss {r['docking_miss_m'][i]:.4f} m, speed {r['docking_speed_m_s'][i]:.3f} m/s"
                    f" (grip limit {r['grip_max_speed_m_s']:.3g}), max tension {r['max_tension_n'][i]:.4g} N"
                    f" (bound {r['tension_bound_n']:.4g}), grip {'closed at %.3f s' % gt if gt is not None else 'open'}"
                    f"{'' if r['grips_closed'][i] else ' (not holding at the end)'}")
    rows.append(f"peak element tension {r['peak_tension_n']:.4g} N; simulator wall time {r['sim_wall_s']:.1f} s")
    return "\n".join(rows)


def run_reel_in(args) -> int:
    from .. import load_problem
    from ..cli import parse_overrides, resolve_problem_path
    from .reel_in import ReelInStart, reel_in

    if args.reel_problem is None:
        raise ProblemError("plan reel-in", "usage: tetheropt plan reel-in PROBLEM --from trajectory.h5 --at T")
    if args.from_trajectory is None or args.at is None:
        raise ProblemError("plan reel-in", "needs --from trajectory.h5 (a simulated capture) and --at T (s)")
    path = resolve_problem_path(args.reel_problem)
    problem = load_problem(path, parse_overrides(args.set))
    traj_path = Path(args.from_trajectory)
    if not traj_path.is_file():
        raise ProblemError("--from", f"trajectory file not found: {traj_path}")
    start = ReelInStart.from_trajectory(problem, str(traj_path.resolve()), args.at)
    out = Path(args.out or Path("out") / "reel_in" / problem.name)
    out.mkdir(parents=True, exist_ok=True)
    plan = reel_in(problem, start, args.solver, objective=args.objective or "time", intervals=args.intervals)
    print(reel_in_summary(plan))
    plan.save(out / "plan.h5")
    written = [out / "plan.h5"]
    if not args.no_plots:
        written.append(plot_reel_in(plan, out))
    if args.verify:
        from .verification import verify_reel_in

        res = verify_reel_in(plan, problem, start=start, progress=True)
        print("\nverification in the simulator")
        print(reel_in_verify_table(res))
        (out / "verify.json").write_text(json.dumps(res, indent=2, default=float))
        written.append(out / "verify.json")
    print("\nwrote " + ", ".join(str(p) for p in written))
    return 0
