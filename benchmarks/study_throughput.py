"""Study runner throughput: cases per minute with 1 and 2 local worker processes, and the runner's
overhead per case against calling the pipeline in a plain loop, all measured in the same run.

Cases: the paper's capture with 61 tether nodes at dt 10 µs for ``--duration`` s (default 1 s,
~0.5 s of wall time a case), a grid of approach speed × tumble rate (``--cases`` distinct cases).

- plain loop: ``run_pipeline`` on every case's resolved problem in this process (kernels warmed
  first), no files: the cost of the work itself, ``loop_s / N`` a case;
- runner, 1 and 2 workers: ``tetheropt.study.run(executor="processes")`` on a fresh study folder
  (records written atomically with fsync, progress bar off, table written; no report, no kept
  trajectories). Throughput counts the whole call (pool start-up and warm-up included) and also
  the steady state (first case started -> last case finished, from the records' timestamps).
- overhead per case (1 worker): steady-state span / N − loop_s / N, i.e. what the runner adds
  between the cases: dispatch, pickling, the record write; the one-time start-up is listed apart.
- machine ceiling: the same cases split over 2 bare processes (plain loops, started together after
  warming, no runner): how much 2 cores of the machine give at all.

Targets: 2 workers ≥ 1.8 × 1 worker; overhead < 5 % of the case time. The machine's load
is measured (os.getloadavg) before and after: on a shared machine other processes take cores.

    python benchmarks/study_throughput.py [--cases 16] [--duration 1.0] [--json benchmarks/results/study_throughput.json]
"""

from __future__ import annotations

import argparse
import json
import os
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent


def study_spec(n: int, duration: float) -> dict:
    speeds = [8.0 + 0.5 * i for i in range(max(1, n // 2))]
    return {"name": "throughput", "problem": "paper_capture",
            "set": {"tether.nodes": 61, "sim.dt_s": 1e-5, "sim.duration_s": duration},
            "grid": {"initial.velocity_m_s[1]": speeds, "target.angular_velocity_deg_s[0]": [0.0, 5.0][: max(1, n // len(speeds))]},
            "keep": {"best": 0, "worst": 0, "boundary": 0}}


def runner_pass(study, workers: int, folder: Path) -> dict:
    from tetheropt.study import run

    c0 = time.process_time()
    t0 = time.time()
    table = run(study, executor="processes", workers=workers, out=folder, progress=False, report=False, keep=False)
    t1 = time.time()
    parent_cpu = time.process_time() - c0
    recs = [json.loads(p.read_text()) for p in (folder / "cases").glob("*.json")]
    first_start = min(r["started_unix_s"] for r in recs)
    last_end = max(r["finished_unix_s"] for r in recs)
    n = len(table)
    assert all(r["status"] == "ok" for r in table), [r["error"] for r in table if r["status"] != "ok"]
    return {"workers": workers, "cases": n, "total_s": t1 - t0, "startup_s": first_start - t0,
            "steady_s": last_end - first_start, "finish_s": t1 - last_end,
            "cases_per_min_total": 60.0 * n / (t1 - t0), "cases_per_min_steady": 60.0 * n / (last_end - first_start),
            "mean_case_wall_s": sum(r["wall_s"] for r in recs) / len(recs), "parent_cpu_s": parent_cpu}


def _bare_worker(problems, pipeline, barrier, queue) -> None:
    from tetheropt.study.pipelines import run_pipeline, warm_kernels

    warm_kernels(problems[0])
    barrier.wait()
    t0 = time.perf_counter()
    for p in problems:
        run_pipeline(pipeline, p, None)
    queue.put(time.perf_counter() - t0)


def bare_parallel(study, k: int) -> float:
    """The machine's own ceiling: k plain loops in k processes started together (no runner) -> wall s."""
    import multiprocessing as mp

    ctx = mp.get_context("spawn")
    problems = [c.problem for c in study.unique_cases()]
    barrier, queue = ctx.Barrier(k), ctx.Queue()
    procs = [ctx.Process(target=_bare_worker, args=(problems[i::k], study.pipeline, barrier, queue)) for i in range(k)]
    for pr in procs:
        pr.start()
    times = [queue.get() for _ in procs]
    for pr in procs:
        pr.join()
    return max(times)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--cases", type=int, default=16)
    ap.add_argument("--duration", type=float, default=1.0, help="simulated seconds a case")
    ap.add_argument("--rounds", type=int, default=2, help="interleaved rounds (loop, 1 worker, 2 workers); best kept")
    ap.add_argument("--json", default=str(ROOT / "benchmarks" / "results" / "study_throughput.json"))
    args = ap.parse_args()

    from tetheropt.study import load_study
    from tetheropt.study.pipelines import run_pipeline, warm_kernels

    load_before = os.getloadavg()
    study = load_study(study_spec(args.cases, args.duration))
    cases = study.unique_cases()
    n = len(cases)

    warm_kernels(cases[0].problem)
    loops, ones, twos, bares = [], [], [], []
    with tempfile.TemporaryDirectory() as tmp:
        for k in range(args.rounds):
            t0 = time.perf_counter()
            for c in cases:
                run_pipeline(study.pipeline, c.problem, study.solver)
            loops.append(time.perf_counter() - t0)
            ones.append(runner_pass(study, 1, Path(tmp) / f"w1-{k}"))
            twos.append(runner_pass(study, 2, Path(tmp) / f"w2-{k}"))
            bares.append(bare_parallel(study, 2))
    load_after = os.getloadavg()
    loop_s = min(loops)
    one = min(ones, key=lambda r: r["steady_s"])
    two = min(twos, key=lambda r: r["steady_s"])

    per_case_loop = loop_s / n
    per_case_runner = one["steady_s"] / n
    overhead = per_case_runner - per_case_loop
    speedup_total = two["cases_per_min_total"] / one["cases_per_min_total"]
    speedup_steady = two["cases_per_min_steady"] / one["cases_per_min_steady"]
    res = {
        "cases": n, "simulated_s_per_case": args.duration, "cpu_count": os.cpu_count(),
        "load_before_1_5_15min": load_before, "load_after_1_5_15min": load_after,
        "rounds": args.rounds, "loop_s_all": loops, "runner_1_steady_s_all": [r["steady_s"] for r in ones],
        "runner_2_steady_s_all": [r["steady_s"] for r in twos],
        "runner_parent_cpu_s_per_case": one["parent_cpu_s"] / n,
        "loop_s": loop_s, "loop_s_per_case": per_case_loop, "loop_cases_per_min": 60.0 * n / loop_s,
        "runner_1_worker": one, "runner_2_workers": two,
        "runner_s_per_case_1_worker": per_case_runner,
        "overhead_s_per_case": overhead, "overhead_fraction": overhead / per_case_loop,
        "speedup_2_vs_1_total": speedup_total, "speedup_2_vs_1_steady": speedup_steady,
        "bare_2_process_loop_s_all": bares, "bare_2_process_speedup": loop_s / min(bares),
        "runner_2_workers_fraction_of_ceiling": min(bares) / two["steady_s"],
        "targets": {"speedup_2_vs_1": 1.8, "overhead_fraction": 0.05},
    }
    print(f"{n} cases of {args.duration} s simulated; {os.cpu_count()} cores;"
          f" load (1/5/15 min) before {load_before[0]:.2f}/{load_before[1]:.2f}/{load_before[2]:.2f},"
          f" after {load_after[0]:.2f}/{load_after[1]:.2f}/{load_after[2]:.2f}")
    print(f"  plain loop        {loop_s:7.2f} s   {per_case_loop:6.3f} s/case   {60 * n / loop_s:7.1f} cases/min")
    for r in (one, two):
        print(f"  runner {r['workers']} worker{'s' if r['workers'] > 1 else ' '}  {r['total_s']:7.2f} s"
              f"   (start-up {r['startup_s']:.2f} s, cases {r['steady_s']:.2f} s, table {r['finish_s']:.2f} s)"
              f"   {r['cases_per_min_total']:7.1f} cases/min total, {r['cases_per_min_steady']:7.1f} steady")
    print(f"  speed-up 2 vs 1 worker: {speedup_total:.2f}× total, {speedup_steady:.2f}× steady   (target ≥ 1.8×)")
    print(f"  machine ceiling: 2 bare loops in 2 processes (no runner) {min(bares):.2f} s ="
          f" {loop_s / min(bares):.2f}× the plain loop; the runner's 2-worker steady rate is"
          f" {100 * (n / two['steady_s']) / (n / min(bares)):.0f} % of that ceiling")
    print(f"  runner overhead: {overhead * 1e3:+.1f} ms a case = {100 * overhead / per_case_loop:+.1f} % of the"
          f" case time (target < 5 %); one-time start-up {one['startup_s']:.2f} s (spawn, import, warm kernels)")
    print(f"  runner's own CPU in the parent: {1e3 * one['parent_cpu_s'] / n:.1f} ms a case"
          f" ({100 * one['parent_cpu_s'] / n / per_case_loop:.1f} % of the case time; dispatch, records, table)")
    fmt = lambda xs: ", ".join(f"{x:.2f}" for x in xs)  # noqa: E731
    print(f"  all rounds (s): loop {fmt(loops)}; 1 worker steady {fmt(r['steady_s'] for r in ones)};"
          f" 2 workers steady {fmt(r['steady_s'] for r in twos)}")
    if args.json:
        p = Path(args.json)
        p.parent.mkdir(parents=True, exist_ok=True)
        p.write_text(json.dumps(res, indent=2))
        print(f"wrote {p}")


if __name__ == "__main__":
    main()
