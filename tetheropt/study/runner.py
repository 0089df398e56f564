"""Run a study: cases in parallel on local processes or a Dask cluster, resumable, one file a case.

Study folder (``out``)::

    study.json            what was run: the study (grid, draws, base problem, ...) and every case
                          (number, key, parameters); written before the first case runs
    cases/<key>.json      one finished case (written atomically: temporary file, fsync, os.replace):
                          key, status ("ok" | "failed"), error, traceback, wall_s, metrics,
                          pipeline, tetheropt_version, problem (resolved), host, pid, finished_at,
                          started_unix_s, finished_unix_s
    kept/<key>.h5         trajectories of the kept cases (best, worst, boundary, named), with
    kept/<key>.png        their snapshots and
    kept/<key>.html       their interactive 3-D views (:func:`tetheropt.viz.write_html`; the pages
                          share kept/plotly.min.js)
    results.csv, results.h5   the table (layout in :mod:`tetheropt.study.table`)
    report.html, report.md    the report (:mod:`tetheropt.study.report`)

``<key>`` hashes the case's resolved problem, pipeline, solver settings and tetheropt version
(:func:`tetheropt.study.spec.case_key`): a rerun skips every case whose file exists, so a study
stopped at any point (Ctrl-C, ``kill -9``, a lost worker) resumes where it stopped; changing the
problem, the pipeline or tetheropt's version makes new keys. Cases that raise are recorded as
``failed`` with their error and are not retried unless ``retry_failed``.

Executors (``executor=``):

- ``"processes"`` (default): :class:`concurrent.futures.ProcessPoolExecutor`, ``workers`` processes
  (default: one a core), each warming the simulator's kernels once in its initializer;
- ``"serial"``: in this process, one case after the other (debugging, profiling);
- ``"dask:local"``: a :class:`distributed.LocalCluster` (one single-threaded worker process a core);
- ``"dask:ADDRESS"`` (e.g. ``"dask:tcp://10.0.0.5:8786"``): an existing Dask scheduler;
- a :class:`concurrent.futures.Executor` or a :class:`distributed.Client` you made.

The scheduling is the executor's: the runner submits every pending case and collects results as
they complete.
"""

from __future__ import annotations

import concurrent.futures as cf
import json
import math
import multiprocessing
import os
import socket
import time
import traceback
from contextlib import contextmanager
from datetime import datetime, timezone
from pathlib import Path

from .spec import Study, StudyError, load_study
from .table import StudyTable, atomic_write_bytes

DASK_CONNECT_TIMEOUT_S = 5.0


# --- the work of one case (runs in a worker) -----------------------------------------------------
def _init_worker(problem_data: dict | None) -> None:
    from .pipelines import warm_kernels

    warm_kernels(problem_data)


def _init_pool_worker(problem_data: dict | None) -> None:
    """Process-pool initializer: warm the kernels, and exit when the runner dies (``kill -9`` of the
    runner alone would otherwise leave its workers waiting forever)."""
    import threading

    parent = os.getppid()

    def watch() -> None:
        while True:
            time.sleep(0.5)
            if os.getppid() != parent:
                os._exit(1)

    threading.Thread(target=watch, name="tetheropt-parent-watch", daemon=True).start()
    _init_worker(problem_data)


def _json_default(v):
    import numpy as np

    if isinstance(v, np.bool_):
        return bool(v)
    if isinstance(v, np.integer):
        return int(v)
    if isinstance(v, np.floating):
        return float(v)
    if isinstance(v, np.ndarray):
        return v.tolist()
    return str(v)


def record_bytes(rec: dict) -> bytes:
    return json.dumps(rec, indent=1, default=_json_default).encode()


def run_case(task: dict) -> dict:
    """Run one case (``task``: key, pipeline, problem, solver, write_dir, keep) -> its record.

    Never raises for an error of the case itself: that is recorded (status "failed", error,
    traceback). With ``write_dir`` the record is also written there, atomically, by the worker.
    With ``keep`` the record carries the trajectory (``"trajectory"``, not written to JSON).
    """
    from .. import __version__
    from .pipelines import run_pipeline

    started = time.time()
    t0 = time.perf_counter()
    metrics, traj, error, tb = {}, None, "", ""
    try:
        metrics, traj = run_pipeline(task["pipeline"], task["problem"], task.get("solver"))
        status = "ok"
    except Exception as exc:  # noqa: BLE001 - a failing case is recorded and the study goes on
        status = "failed"
        error = f"{type(exc).__name__}: {exc}".replace("\n", " ")
        tb = traceback.format_exc()
    wall = time.perf_counter() - t0
    rec = {"key": task["key"], "status": status, "error": error, "wall_s": wall, "metrics": metrics,
           "pipeline": task["pipeline"], "tetheropt_version": __version__, "host": socket.gethostname(),
           "pid": os.getpid(), "finished_at": datetime.now(timezone.utc).isoformat(timespec="seconds"),
           "started_unix_s": started, "finished_unix_s": time.time(), "traceback": tb, "problem": task["problem"]}
    if task.get("write_dir"):
        atomic_write_bytes(Path(task["write_dir"]) / f"{task['key']}.json", record_bytes(rec))
    if task.get("keep") and traj is not None:
        rec["trajectory"] = traj
    return rec


# --- executors -----------------------------------------------------------------------------------
@contextmanager
def open_executor(executor, workers: int | None, warm_problem: dict | None):
    """Yield ``(concurrent.futures.Executor | None, shared_fs: bool, label)``; ``None`` means serial."""
    if executor is None or executor == "processes":
        n = workers or os.cpu_count() or 1
        ex = cf.ProcessPoolExecutor(max_workers=n, mp_context=multiprocessing.get_context("spawn"),
                                    initializer=_init_pool_worker, initargs=(warm_problem,))
        try:
            yield ex, True, f"{n} local processes"
        finally:
            ex.shutdown(wait=True, cancel_futures=True)
        return
    if executor == "serial":
        _init_worker(warm_problem)
        yield None, True, "serial"
        return
    if isinstance(executor, str) and executor.startswith("dask:"):
        client, cluster, label = connect_dask(executor[len("dask:"):], workers)
        try:
            client.run(_init_worker, warm_problem)
            yield client.get_executor(pure=False), cluster is not None, label
        finally:
            client.close()
            if cluster is not None:
                cluster.close()
        return
    if hasattr(executor, "get_executor") and hasattr(executor, "scheduler_info"):  # a distributed.Client
        executor.run(_init_worker, warm_problem)
        yield executor.get_executor(pure=False), False, "dask client"
        return
    if isinstance(executor, cf.Executor):
        yield executor, True, type(executor).__name__
        return
    raise StudyError("executor", f"expected 'processes', 'serial', 'dask:local', 'dask:ADDRESS', a"
                                 f" concurrent.futures.Executor or a distributed.Client (got {executor!r})")


def connect_dask(address: str, workers: int | None = None):
    """Connect to a Dask scheduler (``"local"``: start a LocalCluster) -> (client, cluster | None, label).

    Raises :class:`StudyError` in one line when distributed is missing or the scheduler cannot be
    reached within ``DASK_CONNECT_TIMEOUT_S``.
    """
    try:
        import distributed
    except ImportError:
        raise StudyError("--dask", "needs dask.distributed: pip install 'tetheropt[dask]'") from None
    if address == "local":
        n = workers or os.cpu_count() or 1
        cluster = distributed.LocalCluster(n_workers=n, threads_per_worker=1, processes=True,
                                           dashboard_address=None, silence_logs=40)
        return distributed.Client(cluster), cluster, f"Dask LocalCluster, {n} workers"
    try:
        client = distributed.Client(address, timeout=f"{DASK_CONNECT_TIMEOUT_S}s")
    except Exception as exc:  # noqa: BLE001 - every way of not connecting is the same one-line error
        reason = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
        raise StudyError("--dask", f"cannot reach a Dask scheduler at {address!r}: {reason}") from None
    n = len(client.scheduler_info().get("workers", {}))
    return client, None, f"Dask scheduler {address} ({n} workers)"


# --- the study folder ----------------------------------------------------------------------------
def default_out(study: Study) -> Path:
    return Path("out") / "studies" / (study.name + (f"-{study.scale}" if study.scale else ""))


def read_record(path: Path) -> dict | None:
    try:
        rec = json.loads(path.read_text())
    except (OSError, ValueError):
        return None  # missing, or not a whole record: the case is not done
    return rec if isinstance(rec, dict) and "status" in rec else None


def write_study_json(study: Study, out: Path) -> None:
    desc = study.describe()
    desc["case_list"] = [{"case": c.index, "key": c.key, "draw": c.draw, "repeat": c.repeat,
                          "grid_index": list(c.grid_index), "params": c.params} for c in study.cases]
    atomic_write_bytes(out / "study.json", json.dumps(desc, indent=1, default=_json_default).encode())


def collect(out: Path, study_desc: dict | None = None) -> StudyTable:
    """The table of the study folder ``out`` from its case files (unfinished cases: status "pending")."""
    out = Path(out)
    desc = study_desc or json.loads((out / "study.json").read_text())
    records: dict[str, dict | None] = {}
    rows = []
    for c in desc["case_list"]:
        if c["key"] not in records:
            records[c["key"]] = read_record(out / "cases" / f"{c['key']}.json")
        rec = records[c["key"]]
        row = {"case": c["case"], "key": c["key"], "draw": c["draw"], "repeat": c["repeat"], **c["params"]}
        if rec is None:
            row.update(status="pending", error="", wall_s=math.nan)
        else:
            row.update(status=rec["status"], error=rec.get("error", ""), wall_s=float(rec.get("wall_s", math.nan)))
            row.update(rec.get("metrics", {}))
        rows.append(row)
    return StudyTable(rows, desc["parameters"], desc["name"])


# --- run -----------------------------------------------------------------------------------------
def run(spec, executor="processes", out=None, *, workers: int | None = None, scale: str | None = None,
        overrides: dict | None = None, progress: bool = True, report: bool = True, keep: bool = True,
        retry_failed: bool = False, max_cases: int | None = None) -> StudyTable:
    """Run the study ``spec`` (a study file path, shipped name, mapping or a loaded :class:`Study`).

    Every case's problem is resolved and validated first, and the executor opened (a Dask
    address is reached), before any case runs: bad input raises :class:`StudyError`. Then every
    case without a record in ``out/cases`` runs; records are written as cases finish. Returns the
    :class:`~tetheropt.study.table.StudyTable`, also written to ``out/results.csv`` and
    ``out/results.h5``; then the kept cases' trajectories and the report (unless ``keep`` /
    ``report`` are false). ``max_cases`` stops after that many new cases (tests, dry runs).
    """
    study = spec if isinstance(spec, Study) else load_study(spec, scale=scale, overrides=overrides)
    out = Path(out) if out is not None else default_out(study)
    cases_dir = out / "cases"

    unique = study.unique_cases()
    done, failed = set(), 0
    for c in unique:
        rec = read_record(cases_dir / f"{c.key}.json")
        if rec is not None and not (retry_failed and rec["status"] == "failed"):
            done.add(c.key)
            failed += rec["status"] == "failed"
    pending = [c for c in unique if c.key not in done]
    if max_cases is not None:
        pending = pending[:max_cases]

    warm = unique[0].problem if unique else None
    with open_executor(executor, workers, warm) as (ex, shared_fs, label):  # a Dask address is reached here
        cases_dir.mkdir(parents=True, exist_ok=True)
        write_study_json(study, out)
        live = ex
        try:
            if pending:
                live = _run_pending(study, pending, ex, shared_fs, cases_dir, len(unique), len(done), failed, label,
                                    progress)
            table = collect(out)
            table.write_csv(out / "results.csv")
            table.write_hdf5(out / "results.h5")
            if keep:
                keep_trajectories(study, table, out, live)
        finally:
            if live is not ex:  # a process pool restarted after its workers died
                live.shutdown(wait=True, cancel_futures=True)
    if report:
        from .report import write_report

        write_report(out)
    return table


def _tasks(study: Study, cases, write_dir: Path | None, keep: bool = False) -> list[dict]:
    return [{"key": c.key, "pipeline": study.pipeline, "problem": c.problem, "solver": study.solver,
             "write_dir": str(write_dir) if write_dir else None, "keep": keep} for c in cases]


def _run_pending(study, pending, ex, shared_fs, cases_dir, total, n_done, n_failed, label, progress):
    """Run ``pending`` cases on ``ex`` (None: here), writing each record as it finishes -> the executor."""
    from tqdm.auto import tqdm

    bar = tqdm(total=total, initial=n_done, desc=f"{study.name} ({label})", unit="case", disable=not progress,
               dynamic_ncols=True)
    bar.set_postfix_str(f"done {n_done}, failed {n_failed}")
    tasks = _tasks(study, pending, cases_dir if shared_fs else None)

    def finished(rec: dict) -> None:
        nonlocal n_done, n_failed
        path = cases_dir / f"{rec['key']}.json"
        if read_record(path) is None:  # the worker could not write it (remote worker, other file system)
            atomic_write_bytes(path, record_bytes(rec))
        n_done += 1
        n_failed += rec["status"] == "failed"
        bar.set_postfix_str(f"done {n_done}, failed {n_failed}", refresh=False)
        bar.update(1)

    try:
        if ex is None:
            for t in tasks:
                finished(run_case(t))
            return ex
        remaining = {t["key"]: t for t in tasks}
        restarts = 0
        while remaining:
            futures = {ex.submit(run_case, t): k for k, t in remaining.items()}
            try:
                for fut in cf.as_completed(futures):
                    key = futures[fut]
                    try:
                        rec = fut.result()
                    except cf.process.BrokenProcessPool:
                        raise
                    except Exception as exc:  # noqa: BLE001 - e.g. Dask's KilledWorker: the case is what failed
                        rec = {"key": key, "status": "failed", "wall_s": math.nan, "metrics": {},
                               "error": f"{type(exc).__name__}: {exc}".replace("\n", " "), "traceback": "",
                               "pipeline": study.pipeline}
                    remaining.pop(key, None)
                    finished(rec)
            except cf.process.BrokenProcessPool:
                restarts += 1
                if restarts > 2 or not isinstance(ex, cf.ProcessPoolExecutor):
                    raise StudyError("workers", f"worker processes died {restarts} times; {len(remaining)} cases"
                                                f" not run (rerun the study to resume)") from None
                ex = _restart_pool(ex)
        return ex
    finally:
        bar.close()


def _restart_pool(ex: cf.ProcessPoolExecutor) -> cf.ProcessPoolExecutor:
    ex.shutdown(wait=False, cancel_futures=True)
    return cf.ProcessPoolExecutor(max_workers=ex._max_workers, mp_context=ex._mp_context,  # noqa: SLF001
                                  initializer=ex._initializer, initargs=ex._initargs)  # noqa: SLF001


# --- kept cases ----------------------------------------------------------------------------------
def keep_trajectories(study: Study, table: StudyTable, out: Path, ex: cf.Executor | None = None) -> dict:
    """Re-run the kept cases (:func:`tetheropt.study.keep.select`) keeping their trajectories.

    Writes ``kept/<key>.h5``, ``kept/<key>.png`` (snapshots), ``kept/<key>.html`` (3-D view) and
    ``kept.json`` (case -> reasons).
    Cases are deterministic, so the trajectory is the one the table's row came from.
    """
    from .keep import select

    kept = select(study.spec, table)
    kdir = out / "kept"
    kdir.mkdir(exist_ok=True)
    by_case = {c.index: c for c in study.cases}
    todo = []
    for idx in kept:
        c = by_case[idx]
        if not (kdir / f"{c.key}.h5").exists() and c.key not in {t.key for t in todo}:
            todo.append(c)
    if todo:
        tasks = _tasks(study, todo, None, keep=True)
        recs = list(ex.map(run_case, tasks)) if ex is not None else [run_case(t) for t in tasks]
        for rec in recs:
            traj = rec.pop("trajectory", None)
            if traj is None:
                continue
            tmp = kdir / f".{rec['key']}.h5.tmp"
            traj.save(tmp)
            os.replace(tmp, kdir / f"{rec['key']}.h5")
    from ..viz import plot_snapshots, write_html
    from ..sim.trajectory import Trajectory

    for idx, reasons in kept.items():
        c = by_case[idx]
        h5, png, page = kdir / f"{c.key}.h5", kdir / f"{c.key}.png", kdir / f"{c.key}.html"
        shown = ", ".join(f"{study.label(k)} = {_fmt(v)}" for k, v in c.params.items())
        if h5.exists() and not png.exists():
            traj = Trajectory.load(h5)
            tmp = kdir / f".{c.key}.tmp.png"
            plot_snapshots(traj, tmp, title=f"case {idx} ({'; '.join(reasons)}): {shown}"[:150])
            os.replace(tmp, png)
        if h5.exists() and not page.exists():
            write_html(Trajectory.load(h5), page, title=f"case {idx}: {shown}"[:150], plotlyjs="directory")
    atomic_write_bytes(out / "kept.json", json.dumps({str(k): v for k, v in kept.items()}, indent=1).encode())
    return kept


def _fmt(v) -> str:
    return f"{v:.4g}" if isinstance(v, float) else str(v)
