"""Simulator speed against a baseline revision: the same workloads timed for two code versions in
one run, reels off in both (and, with ``--docking``, the physical capture's docking with its reels).

The baseline (``--baseline``, default c4f3350, a simulator without reels) is checked out as a
detached git worktree in a temporary folder and removed at the end; the current code is the
working tree (or ``--current REV``, checked out likewise). Each version is timed by worker
subprocesses with ``PYTHONPATH`` set to its tree, so ``import tetheropt`` imports that version.
Workers run one at a time, interleaved (baseline, current, baseline, current, ...), so both
versions see the same machine load.

Each worker builds its problems from its own tree's ``problems/paper_capture.toml`` (the baseline
refuses the current file's [reels] and [capture] sections; in the current file they mean reels off:
``reels.enabled = "auto"`` with ``capture.mode = "passive"``) with the same overrides, and reports
what it simulated (node and element counts, dt, the compiled constants, the initial state and the
state after each workload) so that the two versions are checked to run the same physics.

Workloads (``sim.run`` of a ``Simulator``, recording at the problem's output rate, as a run does):
  flight    the net 10 m in front of the cube (``initial.position_m``), no contact: per-step time
            of consecutive ``--flight-window`` s windows;
  wrapping  the paper capture run to 0.35 s untimed (the net on the cube), then ``--wrap-window`` s
            timed, repeated on copies of that state: per-step time;
  capture   the whole paper capture, ``simulate`` with ``sim.duration_s`` = 3: wall time;
  docking   (``--docking T``) the demo's physical active capture (``paper_capture_physical.toml``,
            tumbling, self-contact on, its reels and capture controller) flown to T s untimed, then
            ``--wrap-window`` s timed with the commands held, repeated on copies of that state: per-step
            time. Both versions must have reels; T = 14 s has all four robots gripping, 240 of the
            305 nodes stowed.
Each worker first runs 0.01 s (compiling, or loading numba's cache: reported apart). numba's cache
goes to a fresh folder for this run (``NUMBA_CACHE_DIR``; per source path inside), so the first
worker of each version compiles and the later ones load.

Reported per workload and version: median and minimum over all timed samples, by the wall clock
and by the worker's process CPU time (which leaves out the time other processes hold the core: on
a loaded machine, the code's own cost); the ratio current/baseline of the medians (PASS at most
``--limit``, default 1.05, for each clock), of the minima, and the median of the per-repeat
paired ratios. Also the warm-up times, the machine (CPU model, cores, python, numba) and the load
average, printed as a table and written as JSON.

    python benchmarks/sim_regression.py [--baseline c4f3350] [--repeats 5] [--docking 14]
        [--json benchmarks/results/sim_regression.json]
"""

from __future__ import annotations

import argparse
import copy
import datetime
import hashlib
import json
import os
import platform
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
WORKLOADS = ("flight", "wrapping", "capture", "docking")
UNITS = {"flight": "µs/step", "wrapping": "µs/step", "capture": "s", "docking": "µs/step"}
DOCKING_SCENARIO = "physical tumbling, active"  # the demo's column (tetheropt.cli.DEMO_SCENARIOS)
SOURCES = ("tetheropt/problem.py", "tetheropt/topology.py", "tetheropt/sim")


# --- worker: runs inside one code version -----------------------------------------------------------
def _tree_digest(tree: Path) -> str:
    h = hashlib.sha256()
    for rel in SOURCES:
        p = tree / rel
        files = sorted(p.glob("*.py")) if p.is_dir() else [p]
        for f in files:
            h.update(str(f.relative_to(tree)).encode())
            h.update(f.read_bytes())
    return h.hexdigest()[:16]


def _fingerprint(sim) -> dict:
    """What the state is, to compare the versions: node positions and velocities summed, the
    number of contacts, the peak tension of the elements."""
    s = sim.state
    return {"t": float(s.t), "pos_sum": float(s.pos.sum()), "vel_sum": float(s.vel.sum()),
            "hub": [float(x) for x in s.pos[0]],
            "target_vel": [float(x) for x in s.target_vel],
            "contacts": int((s.node_depth > 0).sum() + (s.seg_depth > 0).sum()),
            "grips": int(s.grip_on.sum()), "tension_max": float(s.tension.max(initial=0.0))}


def _timed(fn):
    c0, t0 = time.process_time(), time.perf_counter()
    out = fn()
    return out, time.perf_counter() - t0, time.process_time() - c0


def worker(out_path: Path, flight_windows: int, flight_window_s: float, wrap_blocks: int,
           wrap_window_s: float, docking_at_s: float | None = None) -> None:
    t_import0 = time.perf_counter()
    import numpy as np

    import tetheropt
    from tetheropt.sim import Simulator, simulate
    import_s = time.perf_counter() - t_import0

    tree = Path(tetheropt.__file__).resolve().parent.parent
    if Path(os.environ["PYTHONPATH"].split(os.pathsep)[0]).resolve() != tree:
        raise SystemExit(f"tetheropt imported from {tree}, not from PYTHONPATH {os.environ['PYTHONPATH']}")
    base = tetheropt.load_problem(tree / "problems" / "paper_capture.toml", {"sim.duration_s": 3.0})
    if getattr(base, "reels_on", False):
        raise SystemExit("paper_capture.toml has its reels on: this benchmark times the simulator without reels")
    res: dict = {"tree": str(tree), "digest": _tree_digest(tree), "import_s": import_s,
                 "problem": base.to_dict()}

    # warm-up: compiles (or loads the cache of) everything a run calls
    _, res["warmup_s"], _ = _timed(lambda: simulate(base.with_overrides({"sim.duration_s": 0.01})))

    m = Simulator(base).model
    res["model"] = {"nodes": int(m.node_count), "edges": int(m.edge_count), "dt_s": float(base.sim.dt_s),
                    "prm": [float(x) for x in m.prm], "node_mass_sum": float(m.node_mass.sum()),
                    "node_mass": hashlib.sha256(np.ascontiguousarray(m.node_mass).tobytes()).hexdigest()[:16],
                    "edges_hash": hashlib.sha256(np.ascontiguousarray(m.edges).tobytes()).hexdigest()[:16],
                    "initial": _fingerprint(Simulator(base))}
    dt = base.sim.dt_s

    # flight: 10 m in front of the cube, consecutive windows of one run
    flight = base.with_overrides({"initial.position_m": [0.0, -10.0, 0.0]})
    sim = Simulator(flight)
    steps = int(round(flight_window_s / dt))
    wall, cpu = [], []
    for _ in range(flight_windows):
        _, w, c = _timed(lambda: sim.run(duration_s=flight_window_s))
        wall.append(w / steps)
        cpu.append(c / steps)
    res["flight"] = {"wall": wall, "cpu": cpu, "steps": steps, "end": _fingerprint(sim)}

    # wrapping: 0.35 s untimed, then windows on copies of that state
    sim = Simulator(base)
    sim.run(duration_s=0.35)
    start = _fingerprint(sim)
    steps = int(round(wrap_window_s / dt))
    wall, cpu = [], []
    end = None
    for _ in range(wrap_blocks):
        s2 = Simulator(base, model=sim.model)  # the model shared: a copy's arrays would differ in flags
        s2.state = copy.deepcopy(sim.state)  # and numba would compile advance for them anew
        _, w, c = _timed(lambda: s2.run(duration_s=wrap_window_s))
        wall.append(w / steps)
        cpu.append(c / steps)
        end = _fingerprint(s2)
    res["wrapping"] = {"wall": wall, "cpu": cpu, "steps": steps, "start": start, "end": end}

    # the whole 3 s capture
    traj, w, c = _timed(lambda: simulate(base))
    res["capture"] = {"wall": [w], "cpu": [c], "run_wall_s": float(traj.wall_time_s),
                      "end": {"t": float(traj.t[-1]), "pos_sum": float(traj.node_pos[-1].sum()),
                              "peak_tension": float(traj.peak_tension.max()),
                              "contacts_end": int(traj.contact_count[-1])}}

    # docking: the physical active capture to docking_at_s untimed, then windows on copies of that state
    if docking_at_s is not None:
        from tetheropt.capture import controller_for
        from tetheropt.cli import DEMO_SCENARIOS

        _, file, overrides = next(d for d in DEMO_SCENARIOS if d[0] == DOCKING_SCENARIO)
        phys = tetheropt.load_problem(tree / "problems" / file, overrides)
        sim = Simulator(phys)
        sim.run(controller_for(phys), duration_s=docking_at_s, progress=False)
        start = _fingerprint(sim)
        steps = int(round(wrap_window_s / phys.sim.dt_s))
        wall, cpu = [], []
        for _ in range(wrap_blocks):
            s2 = Simulator(phys, model=sim.model)
            s2.state = copy.deepcopy(sim.state)
            _, w, c = _timed(lambda: s2.run(duration_s=wrap_window_s, progress=False))
            wall.append(w / steps)
            cpu.append(c / steps)
            end = _fingerprint(s2)
        res["docking"] = {"wall": wall, "cpu": cpu, "steps": steps, "start": start, "end": end,
                          "nodes": int(sim.model.node_count), "stowed": int((sim.state.node_host >= 0).sum())}
    out_path.write_text(json.dumps(res))


# --- driver -----------------------------------------------------------------------------------------
def _git(*args: str) -> str:
    return subprocess.run(["git", "-C", str(ROOT), *args], check=True, capture_output=True, text=True).stdout


def _machine() -> dict:
    cpu = "unknown"
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                cpu = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    import numba
    import numpy

    return {"cpu": cpu, "cores": os.cpu_count(), "python": platform.python_version(), "numba": numba.__version__,
            "numpy": numpy.__version__, "platform": platform.platform()}


def _run_worker(tree: Path, cache_dir: Path, args, tag: str) -> dict:
    env = dict(os.environ, PYTHONPATH=str(tree), NUMBA_CACHE_DIR=str(cache_dir))
    with tempfile.NamedTemporaryFile(suffix=".json", delete=False) as f:
        out = Path(f.name)
    try:
        cmd = [sys.executable, str(Path(__file__).resolve()), "--worker", str(out),
               "--flight-windows", str(args.flight_windows), "--flight-window", str(args.flight_window),
               "--wrap-blocks", str(args.wrap_blocks), "--wrap-window", str(args.wrap_window)]
        if args.docking is not None:
            cmd += ["--docking", str(args.docking)]
        t0 = time.perf_counter()
        p = subprocess.run(cmd, env=env, cwd=str(tree), capture_output=True, text=True)
        if p.returncode != 0:
            raise RuntimeError(f"{tag} worker failed ({p.returncode}):\n{p.stdout}\n{p.stderr}")
        res = json.loads(out.read_text())
        res["process_s"] = time.perf_counter() - t0
        res["load"] = os.getloadavg()[0]
        return res
    finally:
        out.unlink(missing_ok=True)


def _physics_check(old: dict, new: dict) -> tuple[list[str], list[str]]:
    """Differences between what the two versions simulated (empty: the same physics), and the
    problem keys only one version has (the current one's reel and capture settings)."""
    diffs, only = [], []
    po, pn = old["problem"], new["problem"]
    for sec in sorted(set(po) | set(pn)):
        a, b = po.get(sec), pn.get(sec)
        if a is None or b is None:
            only.append(f"[{sec}] only in {'current' if a is None else 'baseline'}")
        elif isinstance(a, dict) and isinstance(b, dict):
            for k in sorted(set(a) | set(b)):
                if k in a and k in b:
                    if a[k] != b[k]:
                        diffs.append(f"{sec}.{k}: {a[k]!r} vs {b[k]!r}")
                else:
                    only.append(f"{sec}.{k} only in {'current' if k in b else 'baseline'}")
        elif a != b:
            diffs.append(f"{sec}: {a!r} vs {b!r}")
    mo, mn = old["model"], new["model"]
    for k in ("nodes", "edges", "dt_s", "node_mass", "edges_hash", "initial"):
        if mo[k] != mn[k]:
            diffs.append(f"model {k}: {mo[k]} vs {mn[k]}")
    n = len(mo["prm"])
    if mo["prm"] != mn["prm"][:n]:
        diffs.append("compiled constants (prm) differ in the baseline's entries")
    return diffs, only


def _state_diff(old: dict, new: dict) -> dict:
    """Largest differences between the versions' states after each workload."""
    out = {}
    for w, key in (("flight", "end"), ("wrapping", "start"), ("wrapping", "end"), ("capture", "end"),
                   ("docking", "start"), ("docking", "end")):
        if w not in old or w not in new:
            continue
        a, b = old[w][key], new[w][key]
        d = {}
        for k in a:
            if isinstance(a[k], list):
                d[k] = max(abs(x - y) for x, y in zip(a[k], b[k]))
            else:
                d[k] = abs(a[k] - b[k])
        out[f"{w}.{key}"] = {"baseline": a, "current": b, "abs_diff": d}
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--baseline", default="c4f3350", help="git revision to compare against")
    ap.add_argument("--current", help="git revision to time instead of the working tree (checked out likewise)")
    ap.add_argument("--repeats", type=int, default=5, help="workers per version (interleaved)")
    ap.add_argument("--flight-windows", type=int, default=8)
    ap.add_argument("--flight-window", type=float, default=0.05, help="s simulated per flight window")
    ap.add_argument("--wrap-blocks", type=int, default=5)
    ap.add_argument("--wrap-window", type=float, default=0.05, help="s simulated per wrapping window")
    ap.add_argument("--docking", type=float, metavar="T",
                    help="also time the physical capture's docking from T s (both versions need reels)")
    ap.add_argument("--limit", type=float, default=1.05, help="largest accepted ratio current/baseline")
    ap.add_argument("--cache-dir", help="numba cache folder to use (and keep); default: a fresh one, removed")
    ap.add_argument("--json", default=str(ROOT / "benchmarks" / "results" / "sim_regression.json"))
    ap.add_argument("--worker", help=argparse.SUPPRESS)
    args = ap.parse_args()
    if args.worker:
        worker(Path(args.worker), args.flight_windows, args.flight_window, args.wrap_blocks, args.wrap_window,
               args.docking)
        return

    base_rev = _git("rev-parse", args.baseline).strip()
    head = _git("rev-parse", args.current or "HEAD").strip()
    dirty = [] if args.current else [ln[3:] for ln in _git("status", "--porcelain", "--", "tetheropt", "problems")
                                      .splitlines() if ln]
    load0 = os.getloadavg()
    runs: dict[str, list[dict]] = {"baseline": [], "current": []}
    with tempfile.TemporaryDirectory(prefix="sim_regression_") as tmp:
        cache = Path(args.cache_dir) if args.cache_dir else Path(tmp) / "numba_cache"
        trees = {"baseline": Path(tmp) / "baseline", "current": Path(tmp) / "current" if args.current else ROOT}
        added = []
        try:
            for tag, rev in (("baseline", base_rev), ("current", head if args.current else None)):
                if rev is not None:
                    subprocess.run(["git", "-C", str(ROOT), "worktree", "add", "--detach", str(trees[tag]), rev],
                                   check=True, capture_output=True)
                    added.append(trees[tag])
            for rep in range(args.repeats):
                for tag in ("baseline", "current"):
                    r = _run_worker(trees[tag], cache, args, tag)
                    runs[tag].append(r)
                    dock = (f" docking {statistics.median(r['docking']['wall']) * 1e6:6.3f} µs/step,"
                            if "docking" in r else "")
                    print(f"repeat {rep + 1}/{args.repeats} {tag:8s}: warm-up {r['warmup_s']:6.2f} s,"
                          f" flight {statistics.median(r['flight']['wall']) * 1e6:6.3f} µs/step,"
                          f" wrapping {statistics.median(r['wrapping']['wall']) * 1e6:6.3f} µs/step,"
                          f" capture {r['capture']['wall'][0]:6.2f} s,{dock} load {r['load']:.2f}", flush=True)
        finally:
            for wt in added:
                subprocess.run(["git", "-C", str(ROOT), "worktree", "remove", "--force", str(wt)], check=False,
                               capture_output=True)
            subprocess.run(["git", "-C", str(ROOT), "worktree", "prune"], check=False, capture_output=True)
    load1 = os.getloadavg()

    old0, new0 = runs["baseline"][0], runs["current"][0]
    physics, only = _physics_check(old0, new0)
    digests = sorted({r["digest"] for r in runs["current"]})
    rows = []
    for w in [w for w in WORKLOADS if w in old0]:
        scale = 1e6 if UNITS[w] == "µs/step" else 1.0
        row = {"workload": w, "unit": UNITS[w]}
        for clock in ("wall", "cpu"):
            o = [x * scale for r in runs["baseline"] for x in r[w][clock]]
            n = [x * scale for r in runs["current"] for x in r[w][clock]]
            paired = [statistics.median(b[w][clock]) / statistics.median(a[w][clock])
                      for a, b in zip(runs["baseline"], runs["current"])]
            row[clock] = {"baseline_median": statistics.median(o), "current_median": statistics.median(n),
                          "baseline_min": min(o), "current_min": min(n),
                          "ratio_median": statistics.median(n) / statistics.median(o), "ratio_min": min(n) / min(o),
                          "ratio_paired_median": statistics.median(paired), "samples": len(o),
                          "baseline_samples": o, "current_samples": n}
        for clock in ("wall", "cpu"):
            row[clock]["pass"] = row[clock]["ratio_median"] <= args.limit
        rows.append(row)

    compile_s = {tag: {"first_warmup_s": runs[tag][0]["warmup_s"],
                       "later_warmup_s_median": statistics.median([r["warmup_s"] for r in runs[tag][1:]])
                       if len(runs[tag]) > 1 else None,
                       "import_s_median": statistics.median([r["import_s"] for r in runs[tag]])}
                 for tag in runs}

    what = (f"{args.current} ({head[:10]})" if args.current else
            f"the working tree (HEAD {head[:10]}{', modified: ' + ', '.join(dirty) if dirty else ''})")
    print(f"\nbaseline {args.baseline} ({base_rev[:10]}) against {what}")
    print(f"paper capture, {new0['model']['nodes']} nodes, {new0['model']['edges']} elements,"
          f" dt = {new0['model']['dt_s']:g} s, reels off; {args.repeats} interleaved workers per version;"
          f" load average {load0[0]:.2f} -> {load1[0]:.2f} on {os.cpu_count()} cores")
    print("physics: " + ("the same problem, model and initial state in both versions" if not physics
                         else "DIFFERENT: " + "; ".join(physics)))
    if only:
        print("         keys in one version only: " + "; ".join(only))
    states = _state_diff(old0, new0)
    states = _state_diff(old0, new0)
    def _contacts(fp):
        return fp.get("contacts", fp.get("contacts_end"))

    print("states after the workloads (contacts baseline/current, |Σ node positions| difference): " + "; ".join(
        f"{k} {_contacts(v['baseline'])}/{_contacts(v['current'])}, {v['abs_diff']['pos_sum']:.2g} m"
        for k, v in states.items()))
    if len(digests) > 1:
        print(f"WARNING: the working tree's simulator sources changed during the run ({len(digests)} versions)")
    hdr = (f"\n{'workload':9s} {'unit':8s} {'clock':5s} {'base med':>9s} {'curr med':>9s} {'ratio':>6s}"
           f" {'base min':>9s} {'curr min':>9s} {'ratio':>6s} {'paired':>6s} {'n':>3s}  verdict")
    print(hdr)
    for row in rows:
        for clock in ("wall", "cpu"):
            c = row[clock]
            verdict = "PASS" if c["pass"] else "FAIL"
            print(f"{row['workload']:9s} {row['unit']:8s} {clock:5s} {c['baseline_median']:9.3f}"
                  f" {c['current_median']:9.3f} {c['ratio_median']:6.3f} {c['baseline_min']:9.3f}"
                  f" {c['current_min']:9.3f} {c['ratio_min']:6.3f} {c['ratio_paired_median']:6.3f}"
                  f" {c['samples']:3d}  {verdict}")
    print(f"(ratio = current / baseline; PASS: ratio of the medians ≤ {args.limit:g}; cpu = the worker's process"
          f" CPU time, which leaves out the time other processes hold the core: the code's cost on a loaded"
          f" machine)")
    print("\nwarm-up of 0.01 s (first worker: numba compiles from nothing; later: loads its cache):")
    for tag, c in compile_s.items():
        later = f"{c['later_warmup_s_median']:.2f} s" if c["later_warmup_s_median"] is not None else "-"
        print(f"  {tag:8s}: first {c['first_warmup_s']:.2f} s, later {later} (median), import"
              f" {c['import_s_median']:.2f} s")

    record = {"date": datetime.datetime.now().astimezone().isoformat(timespec="seconds"), "machine": _machine(),
              "baseline": {"rev": args.baseline, "commit": base_rev},
              "current": {"rev": args.current or "working tree", "commit": head, "modified": dirty,
                          "source_digests": digests},
              "load_average": {"start": load0, "end": load1}, "repeats": args.repeats,
              "settings": {"flight_windows": args.flight_windows, "flight_window_s": args.flight_window,
                           "wrap_blocks": args.wrap_blocks, "wrap_window_s": args.wrap_window, "limit": args.limit,
                           "docking_at_s": args.docking},
              "model": {k: new0["model"][k] for k in ("nodes", "edges", "dt_s")},
              "physics_differences": physics, "keys_in_one_version": only, "states": states, "workloads": rows,
              "compile": compile_s,
              "workers": {tag: [{"warmup_s": r["warmup_s"], "import_s": r["import_s"], "process_s": r["process_s"],
                                 "load": r["load"], "digest": r["digest"]} for r in runs[tag]] for tag in runs}}
    Path(args.json).parent.mkdir(parents=True, exist_ok=True)
    Path(args.json).write_text(json.dumps(record, indent=2))
    print(f"\nwritten {args.json}")


if __name__ == "__main__":
    main()
