"""The ``tetheropt`` command line: demo, simulate, show, validate, plan, track, study and report.

Every subcommand has ``--help``. Errors of tetheropt (bad input, diverged runs, failed plans)
are printed in one line and exit with code 2; ``--debug`` shows the traceback instead.
"""

from __future__ import annotations

import argparse
import importlib
import json
import math
import os
import sys
import tomllib
from pathlib import Path

from .errors import ProblemError, SimulationDiverged, TetheroptError
from .resources import resolve, shipped

DEMO_SCENARIOS = (
    ("paper static", "paper_capture.toml", {}),
    ("paper tumbling", "paper_capture_tumbling.toml", {}),
    ("paper static, active", "paper_capture.toml", {"capture.mode": "active"}),
    ("paper tumbling, active", "paper_capture_tumbling.toml", {"capture.mode": "active"}),
    ("physical tumbling", "paper_capture_physical.toml", {"target.angular_velocity_deg_s": [1.0, 0.5, 0.2]}),
    # docking by thrust takes 6-24 s under the stiff contact; the arms catch on each other behind the cube
    ("physical tumbling, active", "paper_capture_physical.toml",
     {"target.angular_velocity_deg_s": [1.0, 0.5, 0.2], "capture.mode": "active", "sim.duration_s": 25.0,
      "contact.self_contact": True}),
)
SUMMARY_KEYS = ("captured", "capture_time_s", "held_by", "closure", "max_closure", "enclosure", "max_enclosure", "robots_docked",
                "grip_events", "grip_releases", "relative_speed_m_s", "max_tension_n", "tension_margin", "tether_breaks",
                "max_penetration_m", "peak_contact_force_n", "peak_robot_contact_force_n", "peak_tether_contact_force_n",
                "target_final_speed_m_s", "target_final_spin_deg_s", "energy_balance_error", "energy_balance_error_switching_credited", "realtime_factor")


def parse_overrides(items: list[str] | None) -> dict:
    """``["a.b=1", "c=[1, 2]"]`` -> ``{"a.b": 1, "c": [1, 2]}``; values are TOML (bare words are strings)."""
    out = {}
    for item in items or []:
        key, sep, raw = item.partition("=")
        if not sep or not key:
            raise ProblemError("--set", f"expected key=value (got {item!r})")
        try:
            out[key.strip()] = tomllib.loads(f"v = {raw}")["v"]
        except tomllib.TOMLDecodeError:
            out[key.strip()] = raw
    return out


def resolve_problem_path(name: str) -> Path:
    """A path as given, or a shipped problem by file name (``paper_capture`` or ``paper_capture.toml``)."""
    return resolve("problems", name)


def _fmt(v) -> str:
    if isinstance(v, bool):
        return "yes" if v else "no"
    if isinstance(v, float):
        if math.isnan(v):
            return "-"
        if math.isinf(v):
            return "inf"
        return f"{v:.4g}"
    return str(v)


def metrics_table(columns: dict[str, dict], keys=SUMMARY_KEYS) -> str:
    """Metrics side by side: one row per metric, one column per run."""
    names = list(columns)
    w0 = max(len(k) for k in keys)
    widths = [max(len(n), 10) for n in names]
    lines = ["  ".join([" " * w0] + [n.rjust(w) for n, w in zip(names, widths)])]
    for k in keys:
        lines.append("  ".join([k.ljust(w0)] + [_fmt(columns[n].get(k, "")).rjust(w)
                                                for n, w in zip(names, widths)]))
    return "\n".join(lines)


def snapshot_times(end_s: float, capture_time_s: float = float("nan")) -> list[float]:
    """The instants a run's snapshots show: the impact's first seconds (the net reaches the cube at
    ~0.2 s, wraps by ~0.6 s) and the end; a run longer than 6 s (an active capture docking for
    seconds) shows the impact, the docking, the start of the hold (``capture_time_s``, else
    halfway after 3 s) and the end."""
    if end_s <= 6.0:
        return [t for t in (0.0, 0.2, 0.35, 0.6, 1.5, 3.0) if t < end_s] + [end_s]
    ok = isinstance(capture_time_s, float) and math.isfinite(capture_time_s) and 1.5 < capture_time_s < end_s
    t_c = capture_time_s if ok else 0.5 * (3.0 + end_s)
    return [0.0, 0.35, 1.5, 0.5 * (1.5 + t_c), t_c, end_s]


def _write_outputs(traj, metrics: dict, out: Path, title: str) -> None:
    from .viz import plot_energy, plot_snapshots

    out.mkdir(parents=True, exist_ok=True)
    traj.save(out / "trajectory.h5")
    (out / "metrics.json").write_text(json.dumps(metrics, indent=2, default=float))
    times = snapshot_times(float(traj.t[-1]), metrics.get("capture_time_s", float("nan")))
    plot_snapshots(traj, out / "snapshots.png", times_s=times, title=title)
    plot_energy(traj, out / "energy.png")
    if traj.arm_length.size and traj.problem.get("capture", {}).get("mode") == "active":
        from .viz import plot_reels

        plot_reels(traj, out / "reels.png")


def _simulate_one(problem, out: Path | None, title: str, progress: bool = True):
    from .sim import simulate
    from .sim.metrics import assess

    try:
        traj = simulate(problem, progress=progress)
    except SimulationDiverged as exc:
        if out is not None and exc.trajectory is not None and exc.trajectory.t.size > 1:
            out.mkdir(parents=True, exist_ok=True)
            exc.trajectory.save(out / "trajectory.h5")
        raise
    metrics = assess(traj)
    if out is not None:
        _write_outputs(traj, metrics, out, title)
    return traj, metrics


# --- subcommands --------------------------------------------------------------------------------
def cmd_simulate(args) -> int:
    from . import load_problem

    problem = load_problem(resolve_problem_path(args.problem), parse_overrides(args.set))
    out = Path(args.out) if args.out else Path("out") / problem.name
    _, metrics = _simulate_one(problem, out, problem.name, progress=not args.quiet)
    print(metrics_table({problem.name: metrics}))
    print(f"\nwrote {out}/trajectory.h5, snapshots.png, energy.png, metrics.json")
    return 0


def _positive_int(text: str) -> int:
    value = int(text)
    if value < 1:
        raise argparse.ArgumentTypeError(f"must be >= 1 (got {text})")
    return value


def _positive_float(text: str) -> float:
    value = float(text)
    if not value > 0 or math.isinf(value):
        raise argparse.ArgumentTypeError(f"must be a finite number > 0 (got {text})")
    return value


def cmd_show(args) -> int:
    from .sim.metrics import assess
    from .sim.trajectory import Trajectory

    traj = Trajectory.load(args.trajectory)
    metrics = assess(traj)
    name = traj.problem.get("name", Path(args.trajectory).stem)
    print(f"{args.trajectory}: {traj.status} {traj.message}".rstrip())
    print(metrics_table({name: metrics}))
    if traj.events:
        print("\nevents:")
        for e in traj.events:
            print(f"  t = {e['t']:.4f} s  robot {e['robot']}  {e['kind']}  ({e['value']:.4g})")
    if args.plot:
        from .viz import plot_energy, plot_snapshots

        out = Path(args.plot)
        plot_snapshots(traj, out / "snapshots.png", title=name)
        plot_energy(traj, out / "energy.png")
        print(f"\nwrote {out}/snapshots.png, energy.png")
    if args.html:
        from .viz import write_html

        page = write_html(traj, args.html, frames=args.frames, title=name)
        print(f"wrote {page} ({page.stat().st_size / 1e6:.1f} MB; open it in a browser, works offline)")
    if args.video:
        from .viz import write_video

        film = write_video(traj, args.video, frames=args.frames, fps=args.fps, title=name)
        n = len(traj.t) if args.frames >= len(traj.t) else args.frames
        print(f"wrote {film} ({n} frames at {args.fps:g} fps, {n / args.fps:.1f} s)")
    return 0


DEMO_READING = ("How to read it: captured = held (centre enclosed and net closed, or every robot docked, and the\n"
                "network moving with the target) over the final 0.5 s; held_by = which; closure = share of escape\n"
                "directions the net blocks. 'active': the capture controller (clutches absorb the impact, reels\n"
                "cinch or thrust docks, grippers grip; tetheropt.capture). Rebound speed, peak\n"
                "tension and spin of the paper capture agree between steps as ensemble means over release\n"
                "offsets (single runs scatter by a few per cent): studies/dt_convergence.toml and docs/replication.md.")


SERVICING_KEYS = ("crawl_time_s", "crawl_arrived", "crawl_min_anchored", "crawl_grips_lost", "slip_torn",
                  "slip_torn_at_s", "slip_load_n", "slip_recovered", "slip_recovery_s", "slip_regrip_off_anchor_m",
                  "other_grips_lost", "robots_gripping_at_end", "tether_breaks", "max_tension_n", "grip_strength_n",
                  "tangle_wraps", "energy_balance_error", "duration_s", "wall_time_s")


def _demo_servicing(out: Path, quiet: bool, from_capture: bool = False) -> int:
    """problems/servicing.toml: docked, the crawl onto the side faces, one slip and its recovery,
    then the gather at the grip points of problems/payload_placement.toml and the placement of its
    10 kg box on a marked spot by reeling (``from_capture``: problems/capture_servicing.toml, the
    capture that docks the robots first). Each phase with its trajectory, metrics, snapshots,
    reels and the 3-D viewer."""
    from . import load_problem
    from .capture.servicing import run_servicing

    problem = load_problem(shipped("problems", "capture_servicing.toml" if from_capture else "servicing.toml"))
    print(f"== servicing: {problem.description}", flush=True)
    try:
        res = run_servicing(problem, progress=not quiet)
    except TetheroptError as exc:  # a failed gather: what was flown before it is written, then the error
        if getattr(exc, "servicing", None) is None:
            raise
        _write_servicing(exc.servicing, out)
        raise
    _write_servicing(res, out)
    if res.placement is not None:
        _write_placement(res, out)
    return 0


def _write_servicing(res, out: Path) -> None:
    """The capture (if any) and the servicing of a servicing result: trajectories, metrics,
    snapshots, energy, reels, the viewer and the tables."""
    from .viz import plot_energy, plot_reels, plot_snapshots, write_html

    traj, m = res.trajectory, res.metrics
    out.mkdir(parents=True, exist_ok=True)
    if res.capture is not None:
        cap, cm = res.capture, res.capture_metrics
        (out / "capture").mkdir(exist_ok=True)
        cap.save(out / "capture" / "trajectory.h5")
        (out / "capture" / "metrics.json").write_text(json.dumps(cm, indent=2, default=float))
        plot_snapshots(cap, out / "capture" / "snapshots.png", title="capture before servicing")
        write_html(cap, out / "capture" / "view.html", frames=300, title="capture before servicing")
        print("\n" + metrics_table({"capture": cm}))
        print(f"wrote {out}/capture/trajectory.h5, metrics.json, snapshots.png, view.html; the servicing goes on"
              f" from t = {cap.t[-1]:.1f} s\n")
    traj.save(out / "trajectory.h5")
    (out / "metrics.json").write_text(json.dumps(m, indent=2, default=float))
    t0 = float(traj.t[0])  # 0, or the end of the capture it starts from
    times = sorted({t0, *(x for x in (t0 + m["crawl_time_s"], m["slip_torn_at_s"] + 0.3,
                                      m["slip_torn_at_s"] + (m["slip_recovery_s"] if m["slip_recovered"] else 2.0))
                           if math.isfinite(x) and x < traj.t[-1]), float(traj.t[-1])})
    plot_snapshots(traj, out / "snapshots.png", times_s=times, title="servicing")
    plot_energy(traj, out / "energy.png")
    plot_reels(traj, out / "reels.png")
    write_html(traj, out / "view.html", frames=300, title="servicing")
    print("\n" + metrics_table({"servicing": m}, keys=SERVICING_KEYS))
    iters = sum(int(st["iterations"]) for st in res.plan.stats)
    solve = sum(float(st["solve_s"]) for st in res.plan.stats)
    print(f"\ncrawl plan: {len(res.plan.moves)} moves (order {res.plan.order}), {iters} IPOPT iterations,"
          f" {solve:.2g} s;"
          f" wrote {out}/trajectory.h5, metrics.json, snapshots.png, energy.png, reels.png, view.html")


def _write_placement(res, out: Path) -> None:
    """The gather (the robots crawl to the payload's grip points) and the placement of a servicing
    result: trajectories, metrics, snapshots, reels and the viewer, and the placement's table."""
    from .viz import plot_reels, plot_snapshots, write_html

    gather, placed = res.gather, res.placement
    (out / "gather").mkdir(exist_ok=True)
    gather.save(out / "gather" / "trajectory.h5")
    plot_snapshots(gather, out / "gather" / "snapshots.png", title="gather at the payload's grip points")
    g = res.metrics
    print(f"\n== placement: the robots gathered at the payload's grip points in {g['gather_time_s']:.1f} s"
          f" ({len(res.gather_plan.moves)} moves, never fewer than {g['gather_min_anchored']} anchored,"
          f" {g['gather_grips_lost']} grips lost), then take the payload", flush=True)
    sub = out / "placement"
    sub.mkdir(exist_ok=True)
    traj, m = placed.trajectory, placed.metrics
    traj.save(sub / "trajectory.h5")
    (sub / "metrics.json").write_text(json.dumps(m, indent=2, default=float))
    t0, end = float(traj.t[0]), float(traj.t[-1])
    plot_snapshots(traj, sub / "snapshots.png", times_s=[t0, t0 + 0.5 * m["plan_duration_s"], t0 + m["plan_duration_s"], end],
                   title="payload placement")
    plot_reels(traj, sub / "reels.png")
    write_html(traj, sub / "view.html", frames=200, title="payload placement")
    print("\n" + metrics_table({"placement": m}, keys=PLACEMENT_KEYS))
    print(f"\nwrote {out}/gather/trajectory.h5, snapshots.png; {sub}/trajectory.h5, metrics.json, snapshots.png,"
          f" reels.png, view.html")


PLACEMENT_KEYS = ("position_error_m", "attitude_error_deg", "max_arm_tension_n", "max_peak_tension_n", "tension_bound_n",
                  "min_arm_tension_placed_n", "samples_below_floor", "grips_lost", "plan_iterations", "plan_solve_s",
                  "plan_duration_s", "energy_balance_error", "wall_time_s")


def cmd_demo(args) -> int:
    from . import load_problem

    out = Path(args.out)
    if args.from_capture and not args.servicing:
        raise TetheroptError("--from-capture: goes with --servicing (the servicing scenario's start)")
    if args.servicing:
        return _demo_servicing(out / "servicing", quiet=args.quiet, from_capture=args.from_capture)
    columns, notes = {}, []
    for title, fname, overrides in DEMO_SCENARIOS:
        problem = load_problem(shipped("problems", fname), overrides)
        sub = out / title.replace(",", "").replace(" ", "_")
        print(f"== {title}: {problem.description or problem.name}", flush=True)
        try:
            traj, metrics = _simulate_one(problem, sub, title, progress=not args.quiet)
        except SimulationDiverged as exc:
            columns[title] = {"captured": False}
            notes.append(f"{title}: {exc}")
            continue
        columns[title] = metrics
    table = metrics_table(columns) + "\n\n" + DEMO_READING
    print("\n" + table)
    approach_text = "" if args.no_approach else _demo_approach(out / "approach", quiet=args.quiet)
    summary = out / "summary.md"
    summary.write_text("# tetheropt demo: the paper's capture (§4)\n\n```\n" + table + "\n```\n"
                       + "".join(f"\n- {n}" for n in notes)
                       + (f"\n\n## Planned and tracked approach\n\n```\n{approach_text}\n```\n" if approach_text else ""))
    print(f"\nwrote {out}/<scenario>/trajectory.h5, snapshots.png, energy.png, metrics.json and {summary}")
    for n in notes:
        print(n)
    return 0


DEMO_APPROACH = {"approach.start_position_m": [0.0, -600.0, 0.0], "approach.duration_s": 90.0,
                 "approach.intervals": 90, "sim.duration_s": 2.0}


def _demo_approach(out: Path, quiet: bool) -> str:
    """Plan an approach (600 m in 90 s to 15 m/s, LEO; peak thrust 0.7 N, inside the tracker's
    14-facet thrust polytope (80.7 % of the 1 N bound)) and fly it in the simulator with the
    problem's disturbances through the capture: under the MPC tracker on three navigation sources
    (the true state; the problem's Gaussian errors; the ground stations' filter with the onboard
    relative sensor) and open loop; returns the printed summary."""
    from . import load_problem
    from .mpc import fly
    from .plan import approach

    problem = load_problem(shipped("problems", "approach_leo"), DEMO_APPROACH)
    print("\n== planned approach: approach_leo.toml shortened to 600 m / 90 s, flown with its [disturbances]"
          " under the MPC tracker (navigation: truth, Gaussian noise, ground stations + relative sensor) and open"
          " loop, then the passive capture", flush=True)
    plan = approach(problem)
    out.mkdir(parents=True, exist_ok=True)
    plan.save(out / "plan.h5")
    runs = (("MPC, noise", "mpc", "noise"), ("MPC, truth", "mpc", "truth"),
            ("MPC, ground+relative", "mpc", "ground+relative"), ("open loop", "open-loop", "noise"))
    flights = {label: fly(plan, problem.with_overrides({"navigation.source": source}), mode, progress=not quiet)
               for label, mode, source in runs}
    flights["MPC, noise"].trajectory.save(out / "trajectory.h5")
    flights["MPC, ground+relative"].trajectory.save(out / "trajectory_ground_relative.h5")
    flights["open loop"].trajectory.save(out / "trajectory_open_loop.h5")
    dv = ", ".join(f"{v:.2f}" for v in plan.delta_v_m_s())
    lines = [f"plan      {plan.status}, {plan.iterations} IPOPT iterations, {plan.solve_s:.2f} s; Δv per robot {dv} m/s"]
    w = max(len(k) for k in flights)
    for label, f in flights.items():
        m = f.metrics
        nav = (f"; navigation error {m['nav_relative_error_m'] * 1e3:.2f} mm (σ {m['nav_relative_sigma_m'] * 1e3:.2f} mm)"
               if "nav_relative_error_m" in m else "")
        lines.append(f"{label:<{w}} miss position {m['miss_position_m']:.3f} m, velocity {m['miss_velocity_m_s']:.3f} m/s,"
                     f" shape {m['miss_shape_m']:.3f} m; captured {_fmt(m['captured'])},"
                     f" max tension {m['max_tension_n']:.4g} N{nav}")
    m = flights["MPC, noise"].metrics
    lines.append(f"MPC       step median {m['mpc_step_median_ms']:.2f} ms, p99 {m['mpc_step_p99_ms']:.2f} ms,"
                 f" failures {m['mpc_failures']}; disturbances of approach_leo.toml, seed {m.get('seed')}")
    text = "\n".join(lines)
    print(text)
    print(f"wrote {out}/plan.h5, trajectory.h5 (MPC, noise), trajectory_ground_relative.h5, trajectory_open_loop.h5")
    return text


def cmd_validate(args) -> int:
    from .validation import validate

    return validate(args.only)


PACKAGE_COMMANDS = ("tetheropt.plan.command", "tetheropt.mpc.command", "tetheropt.nav.command", "tetheropt.study.command")


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="tetheropt",
        description="Plan, track and verify satellite capture by networks of tethered robots.\n\n"
                    "Problems are TOML files (see problems/); change any key with --set key=value,\n"
                    "e.g. --set target.angular_velocity_deg_s=[1,0.5,0.2] --set contact.stiffness=\"hertz\".",
        formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--debug", action="store_true", help="show tracebacks instead of one-line errors")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", required=True)

    p = sub.add_parser("demo", help="the paper's capture, end to end (what `make demo` runs)",
                       description="Simulate the paper's §4 scenarios (static and tumbling cube, grip on and off,"
                                   " the K = 500 replication and a physically derived variant) and print their"
                                   " capture metrics side by side; then plan an approach to the capture speed,"
                                   " fly it under the MPC tracker with thruster and navigation errors and report"
                                   " the miss and the capture. Writes trajectories, plans and pictures.")
    p.add_argument("--out", default="out/demo", help="output folder (default: out/demo)")
    p.add_argument("--quiet", action="store_true", help="no progress bars")
    p.add_argument("--no-approach", action="store_true",
                   help="skip the planned approach flown closed loop (three navigation sources) and open loop"
                        " (about 1.5 minutes)")
    p.add_argument("--servicing", action="store_true",
                   help="instead, the servicing after capture: the docked robots crawl onto the side faces one at"
                        " a time, then one is torn off and recovers (problems/servicing.toml); then they crawl back"
                        " to the grip points of a 10 kg box and set it on a marked spot by reeling"
                        " (problems/payload_placement.toml); writes <out>/servicing/, <out>/servicing/gather/ and"
                        " <out>/servicing/placement/, with 3-D viewers (view.html)")
    p.add_argument("--from-capture", action="store_true",
                   help="with --servicing: start from a capture instead of docked: the network hits the cube at"
                        " 15 m/s, the active capture docks it under the physical contact, and the crawl, the slip and"
                        " the placement go on from wherever the robots grip (problems/capture_servicing.toml; about"
                        " 10 minutes);"
                        " writes <out>/servicing/capture/ too")
    p.set_defaults(func=cmd_demo)

    p = sub.add_parser("simulate", help="simulate one problem file",
                       description="Simulate PROBLEM in the high-fidelity simulator and print its capture metrics."
                                   " Writes trajectory.h5 (layout in docs/files.md), snapshots.png, energy.png and"
                                   " metrics.json into --out.",
                       epilog="example: tetheropt simulate paper_capture --set sim.duration_s=1.0 --out out/short")
    p.add_argument("problem", help="problem file (a path, or the name of a file in problems/)")
    p.add_argument("--set", action="append", metavar="KEY=VALUE", help="override a problem key (repeatable)")
    p.add_argument("--out", help="output folder (default: out/<problem name>)")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.set_defaults(func=cmd_simulate)

    p = sub.add_parser("show", help="print the metrics of a saved trajectory; draw it as a 3-D page or a video",
                       description="Load a trajectory.h5, print its capture metrics and events; draw it.\n\n"
                                   "--html FILE  an interactive 3-D page, one self-contained file (plotly.js\n"
                                   "             embedded: it opens offline): play, pause, a time slider; drag\n"
                                   "             to turn the view, scroll to zoom.\n"
                                   "--video FILE the same scene as an H.264 video (ffmpeg of imageio-ffmpeg).\n"
                                   "--plot DIR   the snapshots and the energy audit as PNG files.\n\n"
                                   "The view follows the target: origin at its centre of mass, LVLH axes\n"
                                   "(x radial, y along-track, z cross-track) fixed so that the whole net stays\n"
                                   "in view. The target is its polyhedron in its attitude, the tether is\n"
                                   "coloured by element tension, robots are green circles when free and\n"
                                   "magenta squares while their gripper holds. --html and --video show\n"
                                   "--frames samples spread evenly over the run, first and last included.",
                       epilog="examples:\n"
                              "  tetheropt show out/paper-capture/trajectory.h5\n"
                              "  tetheropt show out/paper-capture/trajectory.h5 --html view.html\n"
                              "  tetheropt show out/paper-capture/trajectory.h5 --video capture.mp4 --frames 300"
                              " --fps 30",
                       formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("trajectory", help="a trajectory.h5 written by simulate, demo or a study (kept/*.h5)")
    p.add_argument("--plot", metavar="DIR", help="write snapshots.png and energy.png into DIR")
    p.add_argument("--html", metavar="FILE", help="write the interactive 3-D page (e.g. view.html)")
    p.add_argument("--video", metavar="FILE", help="write an animation (e.g. capture.mp4)")
    p.add_argument("--frames", type=_positive_int, default=200, metavar="N",
                   help="samples shown by --html and --video (default: 200)")
    p.add_argument("--fps", type=_positive_float, default=20.0, metavar="FPS",
                   help="video frames per second (default: 20, so 200 frames play in 10 s)")
    p.set_defaults(func=cmd_show)

    p = sub.add_parser("validate", help="verification cases: measured value next to the physical law's",
                       description="Run the simulator's verification cases (conservation laws, analytic"
                                   " solutions, restitution, friction, grips, time-step bound) and print, per law,"
                                   " the measured and expected values. Exit code 1 if any fails.")
    p.add_argument("--only", nargs="*", metavar="NAME", help="run only these checks")
    p.set_defaults(func=cmd_validate)

    for mod in PACKAGE_COMMANDS:
        importlib.import_module(mod).register(sub)
    return parser


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        code = int(args.func(args) or 0)
        sys.stdout.flush()  # here, so that a reader gone away (a closed pipe) is caught below
        return code
    except TetheroptError as exc:
        if args.debug:
            raise
        print(f"error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("interrupted", file=sys.stderr)
        return 130
    except BrokenPipeError:  # the reader went away (`tetheropt study X --check | head`): stop quietly
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())  # so that the interpreter's final flush cannot raise again
        return 141  # 128 + SIGPIPE, what a shell reports for a command its pipe closed


if __name__ == "__main__":
    sys.exit(main())
