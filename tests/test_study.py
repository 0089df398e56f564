"""Trade studies: resumable after kill -9, failures recorded, Dask = local, seeded draws,
bad input refused before any case runs, report renders in headless Chromium.

Cases are tiny on purpose: the paper's capture with 21 tether nodes for a few tenths of a second.
"""

from __future__ import annotations

import json
import os
import re
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import distributed  # noqa: F401  (the [test] extra: the Dask executor is tested, never skipped)
import numpy as np
import psutil
import pytest

from tetheropt.cli import main
from tetheropt.resources import shipped
from tetheropt.study import StudyError, StudyTable, load_study, run

TINY = {"tether.nodes": 21, "sim.duration_s": 0.3, "sim.dt_s": 2e-5}


def tiny_study(**kw) -> dict:
    """A 2 × 2 grid of cheap cases (~0.1 s each)."""
    spec = {"name": "tiny", "problem": "paper_capture", "set": dict(TINY),
            "grid": {"initial.velocity_m_s[1]": [10.0, 15.0], "target.angular_velocity_deg_s[0]": [0.0, 5.0]},
            "keep": {"best": 1, "worst": 1, "boundary": 0}}
    spec.update(kw)
    return spec


def write_toml(path: Path, text: str) -> Path:
    path.write_text(text)
    return path


def records(out: Path) -> dict[str, bytes]:
    return {p.stem: p.read_bytes() for p in sorted((out / "cases").glob("*.json"))}


# --- resumable ----------------------------------------------------------------------------------
KILL_STUDY = """
name = "kill-test"
problem = "paper_capture"
[set]
"tether.nodes" = 21
"sim.duration_s" = 0.5
[grid]
"initial.velocity_m_s[1]" = [8.0, 11.0, 14.0, 17.0]
"target.angular_velocity_deg_s[0]" = [0.0, 2.0, 4.0, 6.0]
[keep]
best = 0
worst = 0
boundary = 0
"""


@pytest.mark.parametrize("victim", ["process group", "runner only"])
def test_kill9_mid_run_then_resume_gives_every_case_once_and_the_same_table(tmp_path, victim):
    """`kill -9` mid-run, of the whole study (runner and workers) or of the runner alone (its
    workers then exit by themselves), loses no finished case; the rerun runs only the missing cases
    (finished records byte-identical), each case has exactly one record, and the table equals an
    uninterrupted run's (timings aside)."""
    path = write_toml(tmp_path / "kill.toml", KILL_STUDY)
    study = load_study(path)
    n = len(study.unique_cases())
    assert n == 16
    out = tmp_path / "killed"
    cmd = [sys.executable, "-m", "tetheropt.cli", "study", str(path), "--out", str(out), "--workers", "2",
           "--quiet", "--no-report"]
    proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, start_new_session=True)
    deadline = time.monotonic() + 90
    while len(list((out / "cases").glob("*.json"))) < 3:
        assert proc.poll() is None, proc.stderr.read().decode()
        assert time.monotonic() < deadline, "the study did not start"
        time.sleep(0.02)
    workers = psutil.Process(proc.pid).children(recursive=True)
    if victim == "process group":
        os.killpg(proc.pid, signal.SIGKILL)
    else:
        os.kill(proc.pid, signal.SIGKILL)
    proc.wait()
    gone, alive = psutil.wait_procs(workers, timeout=15)
    assert not alive, f"workers left running after the runner died: {alive}"
    before = records(out)
    assert 3 <= len(before) < n, f"killed after {len(before)} of {n} cases: not mid-run"
    for blob in before.values():  # every record on disk is whole
        assert json.loads(blob)["status"] == "ok"

    resumed = run(path, executor="processes", workers=2, out=out, progress=False, report=False, keep=False)
    after = records(out)
    assert sorted(after) == sorted(c.key for c in study.unique_cases())
    assert all(after[k] == before[k] for k in before), "a finished case was run again"
    assert len(resumed) == n and [r["case"] for r in resumed] == list(range(n))
    assert all(r["status"] == "ok" for r in resumed)

    reference = run(path, executor="processes", workers=2, out=tmp_path / "uninterrupted", progress=False,
                    report=False, keep=False)
    assert resumed.equals(reference)


def test_failing_case_is_recorded_and_the_rest_complete(tmp_path):
    """A case whose simulation raises (sim.dt_s above the stability bound: ProblemError in the
    model) is recorded as failed with its error; the other cases complete, and a rerun does not
    run it again unless retry_failed."""
    spec = tiny_study(grid={"sim.dt_s": [2e-5, 1e-3, 1e-5]})
    table = run(spec, executor="serial", out=tmp_path, progress=False, report=False, keep=False)
    status = [r["status"] for r in table]
    assert status == ["ok", "failed", "ok"]
    bad = table[1]
    assert "sim.dt_s" in bad["error"] and bad["error"].startswith("ProblemError")
    assert bad["captured"] is None and table[0]["captured"] in (True, False)
    rec = json.loads((tmp_path / "cases" / f"{bad['key']}.json").read_text())
    assert rec["status"] == "failed" and "Traceback" in rec["traceback"]
    mtime = (tmp_path / "cases" / f"{bad['key']}.json").stat().st_mtime_ns
    run(spec, executor="serial", out=tmp_path, progress=False, report=False, keep=False)
    assert (tmp_path / "cases" / f"{bad['key']}.json").stat().st_mtime_ns == mtime
    # the files: CSV header + rows, HDF5 reads back to the same table
    csv_lines = (tmp_path / "results.csv").read_text().splitlines()
    assert csv_lines[0].startswith("case,key,draw,repeat,sim.dt_s,status,error,wall_s") and len(csv_lines) == 4
    back = StudyTable.read_hdf5(tmp_path / "results.h5")
    assert back.columns == table.columns and back.equals(table)


# --- Dask ---------------------------------------------------------------------------------------
def test_dask_localcluster_gives_the_same_table_as_local_processes(tmp_path):
    """The same study on a real distributed.LocalCluster (2 workers) and on the local process
    pool gives the same table; the Dask run also kept the same trajectories."""
    spec = tiny_study()
    local = run(spec, executor="processes", workers=2, out=tmp_path / "local", progress=False, report=False)
    dask = run(spec, executor="dask:local", workers=2, out=tmp_path / "dask", progress=False, report=False)
    assert len(local) == 4 and local.equals(dask)
    assert json.loads((tmp_path / "local" / "kept.json").read_text()) == \
        json.loads((tmp_path / "dask" / "kept.json").read_text())
    assert len(list((tmp_path / "dask" / "kept").glob("*.h5"))) == 2


# --- Monte-Carlo ---------------------------------------------------------------------------------
MC = {"draws": 5, "seed": 7, "grid": {},
      "distributions": {"target.mass_kg": {"dist": "uniform", "low": 150.0, "high": 250.0},
                        "tether.diameter_m": {"dist": "log-uniform", "low": 5e-4, "high": 2e-3},
                        "initial.yaw_deg": {"dist": "normal", "mean": 0.0, "std": 10.0, "low": -5.0, "high": 5.0}}}


def test_same_seed_gives_same_draws_and_table(tmp_path):
    """Monte-Carlo draws are a function of the seed (same seed: same draws, keys and table; another
    seed: other draws); draws respect their bounds (uniform, log-uniform, truncated normal)."""
    a, b = load_study(tiny_study(**MC)), load_study(tiny_study(**MC))
    assert a.draws == b.draws and [c.key for c in a.cases] == [c.key for c in b.cases]
    other = load_study(tiny_study(**{**MC, "seed": 8}))
    assert other.draws["target.mass_kg"] != a.draws["target.mass_kg"]
    m, d, y = (np.array(a.draws[k]) for k in ("target.mass_kg", "tether.diameter_m", "initial.yaw_deg"))
    assert np.all((m >= 150) & (m <= 250)) and np.all((d >= 5e-4) & (d <= 2e-3)) and np.all(np.abs(y) <= 5)
    assert len(a.cases) == 5 and a.cases[2].problem["target"]["mass_kg"] == a.draws["target.mass_kg"][2]
    t1 = run(a, executor="serial", out=tmp_path / "1", progress=False, report=False, keep=False)
    t2 = run(b, executor="serial", out=tmp_path / "2", progress=False, report=False, keep=False)
    assert t1.equals(t2) and len(t1) == 5


def test_grid_times_draws_times_repeats_and_common_random_numbers():
    """Cases = grid points × draws × repeats; every grid point sees the same draws; repeats differ by
    their seed key; cases with the same resolved problem share a key (run once)."""
    s = load_study(tiny_study(**{**MC, "grid": {"initial.velocity_m_s[1]": [10.0, 15.0]}, "repeats": 2,
                                 "repeat_seed_key": "disturbances.seed"}))
    assert len(s.cases) == 2 * 5 * 2
    first = [c.params["target.mass_kg"] for c in s.cases if c.grid_index == (0,)]
    second = [c.params["target.mass_kg"] for c in s.cases if c.grid_index == (1,)]
    assert first == second
    seeds = {c.problem["disturbances"]["seed"] for c in s.cases}
    assert len(seeds) == 2 and len({c.key for c in s.cases}) == 20
    dup = load_study(tiny_study(grid={"initial.velocity_m_s[1]": [10.0, 10.0]}))
    assert len(dup.cases) == 2 and len(dup.unique_cases()) == 1


# --- bad input ----------------------------------------------------------------------------------
@pytest.mark.parametrize("change, needle", [
    ({"grid": {"tether.nodez": [21, 41]}}, "grid.tether.nodez: unknown problem key"),
    ({"set": {"robots.colour": "red"}}, "set.robots.colour: unknown problem key"),
    ({"grid": {"initial.velocity_m_s[7]": [1.0]}}, "index [7] is out of range"),
    ({"grid": {"tether.diameter_m": []}}, "grid.tether.diameter_m: empty list of values"),
    ({"grid": {"tether.diameter_m": [1e-3, -1e-3]}}, "grid.tether.diameter_m: case 1"),
    ({"grid": {"tether.diameter_m": {"start": 1e-3, "stop": 2e-3, "num": 0}}}, "grid.tether.diameter_m.num: must be >= 1"),
    ({"draws": 4, "distributions": {"target.mass_kg": {"dist": "uniform", "low": 300.0, "high": 100.0}}},
     "distributions.target.mass_kg: needs finite low < high"),
    ({"draws": 4, "distributions": {"tether.diameter_m": {"dist": "log-uniform", "low": 0.0, "high": 1e-3}}},
     "distributions.tether.diameter_m: needs 0 < low < high"),
    ({"draws": 4, "distributions": {"target.mass_kg": {"dist": "normal", "mean": 200.0, "std": -1.0}}},
     "needs a finite mean and std > 0"),
    ({"draws": 4, "distributions": {"target.mass_kg": {"dist": "gamma", "low": 1.0}}}, "dist: must be one of"),
    ({"distributions": {"target.mass_kg": {"dist": "uniform", "low": 1.0, "high": 2.0}}}, "draws: "),
    ({"gird": {}}, "gird: unknown key"),
    ({"metrics": {"plot": ["tension_margn"]}}, "metrics.plot: unknown metric 'tension_margn'"),
    ({"pipeline": "plan+simulate"}, "has no [approach] section"),
])
def test_bad_study_fails_before_any_case_runs(tmp_path, change, needle):
    """Unknown problem keys, an empty grid, invalid values or distribution bounds, unknown study
    keys and metrics are one-line StudyErrors naming the study key; nothing is written."""
    with pytest.raises(StudyError) as exc:
        run(tiny_study(**change), executor="serial", out=tmp_path / "out", progress=False)
    msg = str(exc.value)
    assert needle in msg and "\n" not in msg, msg
    assert not (tmp_path / "out").exists()


def test_unreachable_dask_address_fails_before_any_case_runs(tmp_path, capsys):
    """An address with no scheduler is one line (exit 2 on the command line) within the connect
    timeout, and no case has run."""
    path = write_toml(tmp_path / "s.toml", 'name = "s"\nproblem = "paper_capture"\n[grid]\n"tether.nodes" = [21]\n')
    t0 = time.monotonic()
    assert main(["study", str(path), "--dask", "tcp://127.0.0.1:9", "--out", str(tmp_path / "out")]) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("error: --dask: cannot reach a Dask scheduler at 'tcp://127.0.0.1:9'") and "\n" not in err
    assert time.monotonic() - t0 < 30
    assert not (tmp_path / "out" / "cases").exists()


def test_plan_track_study_loads():
    """The shipped 'plan+track' study loads, with its solver found by name."""
    study = load_study("mpc_robustness")
    assert study.pipeline == "plan+track" and study.solver is not None


@pytest.mark.parametrize("name", ["paper_replication", "capture_envelope", "tether_trade", "robot_count"])
def test_shipped_studies_load_at_both_scales(name):
    """Every shipped study validates, default and `--scale full`; the default is the smaller."""
    small = load_study(shipped("studies", name))
    full = load_study(shipped("studies", name), scale="full")
    assert 1 <= len(small.cases) <= len(full.cases)


# --- pipelines ----------------------------------------------------------------------------------
def test_plan_simulate_pipeline_reports_plan_miss_and_capture_metrics(tmp_path):
    """'plan+simulate' plans the approach (IPOPT) and flies it in the simulator: the row has the
    miss at the capture plane next to the capture metrics."""
    spec = {"name": "plan", "problem": "approach_leo", "pipeline": "plan+simulate",
            "set": {**TINY, "sim.duration_s": 0.05, "approach.start_position_m": [0.0, -10.0, 0.0],
                    "approach.duration_s": 1.0, "approach.intervals": 10, "robots.max_thrust_n": 200.0},
            "grid": {"approach.capture_speed_m_s": [10.0]}, "metrics": {"plot": ["miss_position_m"]},
            "keep": {"best": 0, "worst": 0, "boundary": 0}}
    table = run(spec, executor="serial", out=tmp_path, progress=False, report=False)
    row = table[0]
    assert row["status"] == "ok", row["error"]
    assert row["miss_position_m"] < 0.1 and row["crossed_capture_plane"] is True
    assert "tension_margin" in row and row["plan_solve_s"] > 0


def test_plan_track_pipeline_flies_the_tracker_under_drawn_disturbances(tmp_path):
    """'plan+track' flies the plan with tetheropt.mpc's tracker in the loop and the drawn
    [disturbances] applied (different draws: different flights); rows carry the MPC's metrics."""
    spec = {"name": "track", "problem": "approach_leo", "pipeline": "plan+track", "solver": "ipopt_fast",
            "set": {"tether.nodes": 21, "sim.dt_s": 2e-5, "sim.duration_s": 0.05, "robots.max_thrust_n": 200.0,
                    "approach.start_position_m": [0.0, -10.0, 0.0], "approach.duration_s": 1.0,
                    "approach.intervals": 10},
            "unset": ["disturbances"],  # approach_leo ships disturbances: only the drawn one acts here
            "draws": 2, "seed": 1,
            "distributions": {"disturbances.nav_position_sigma_m": {"dist": "log-uniform", "low": 1e-3, "high": 1e-2}},
            "metrics": {"plot": ["miss_position_m"], "heatmap": []}, "keep": {"best": 0, "worst": 0, "boundary": 0}}
    table = run(spec, executor="serial", out=tmp_path, progress=False, report=False)
    assert [r["status"] for r in table] == ["ok", "ok"], [r["error"] for r in table]
    a, b = table.rows
    assert a["miss_position_m"] < 0.1 and a["miss_position_m"] != b["miss_position_m"]
    assert any(k.startswith("mpc_") for k in a)


# --- report -------------------------------------------------------------------------------------
CHROMIUM_ARGS = ["--headless", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
                 "--disable-background-networking", "--disable-component-update", "--disable-sync",
                 "--enable-logging=stderr", "--v=0"]


def _chromium() -> str | None:
    for name in ("chromium", "chromium-browser", "google-chrome"):
        p = shutil.which(name)
        if p:
            return p
    return None


@pytest.fixture(scope="module")
def reported_study(tmp_path_factory):
    """A 2 × 2 grid with 2 Monte-Carlo draws, run from the command line, which writes the report."""
    d = tmp_path_factory.mktemp("reported")
    path = write_toml(d / "r.toml", """
name = "report-test"
description = "approach speed x tumble rate, two target masses drawn"
problem = "paper_capture"
draws = 2
seed = 3
[set]
tether.nodes = 21
sim.duration_s = 0.3
sim.dt_s = 2e-5
[grid]
"initial.velocity_m_s[1]" = [10.0, 15.0]
"target.angular_velocity_deg_s[0]" = [0.0, 5.0]
[distributions]
"target.mass_kg" = {dist = "uniform", low = 150.0, high = 250.0}
[labels]
"initial.velocity_m_s[1]" = "approach speed (m/s)"
[metrics]
success = "captured"
[keep]
best = 1
worst = 1
boundary = 0
""")
    out = d / "out"
    assert main(["study", str(path), "--serial", "--quiet", "--out", str(out)]) == 0
    return out


def test_report_is_self_contained_with_table_heatmaps_curves_and_kept_snapshots(reported_study):
    """report.html embeds every image (data: URIs, no external reference, no script) and links the
    kept cases' 3-D pages beside it; it and report.md hold what was varied, heat maps, curves, the
    kept cases and all 8 rows."""
    out = reported_study
    page = (out / "report.html").read_text()
    refs = re.findall(r"""(?:src|href)\s*=\s*['"]([^'"]*)['"]""", page)
    views = [r for r in refs if r.startswith("kept/") and r.endswith(".html")]
    assert len(views) == 2 and all((out / r).is_file() for r in views), views  # the kept cases' 3-D pages
    assert refs and all(r.startswith("data:") for r in refs if r not in views), refs
    assert "<script" not in page.lower() and "http://" not in page and "https://" not in page
    assert page.count("<img") >= 2 + 4 + 2  # heat maps, curves, kept snapshots
    for text in ("What was varied", "approach speed (m/s)", "uniform", "Capture envelope", "Kept cases",
                 "best tension_margin"):
        assert text in page, text
    assert page.count("<tr class='ok'>") == 8
    md = (out / "report.md").read_text()
    assert "## What was varied" in md and md.count("](figures/") >= 4 and "](kept/" in md
    for img in re.findall(r"\]\(((?:figures|kept)/[^)]+)\)", md):
        assert (out / img).is_file(), img
    assert main(["report", str(out)]) == 0  # the report command rewrites it from the folder alone


def test_success_contrast_sets_the_successes_beside_the_failures():
    """Each varied parameter and numeric metric: its median (10 % to 90 %) over the successful
    cases and over the failed ones; text metrics left out; nothing when every case succeeded."""
    from tetheropt.study.report import success_contrast

    rows = [{"case": i, "status": "ok", "v": float(i), "captured": i >= 5, "robots_docked": 4 if i >= 5 else i % 2,
             "held_by": "grips" if i >= 5 else ""} for i in range(10)]
    desc = {"parameters": ["v"], "metrics": {"success": "captured", "table": ["captured", "held_by", "robots_docked"]}}
    rows.append({"case": 10, "status": "failed", "v": 99.0, "captured": None, "robots_docked": None, "held_by": None})
    got = {k: (a, b) for k, a, b in success_contrast(desc, StudyTable(rows, ["v"]))}
    assert set(got) == {"v", "robots_docked"}
    assert got["v"] == ("7 (5.4 to 8.6)", "2 (0.4 to 3.6)")  # the failed run (v = 99) is in neither
    assert got["robots_docked"] == ("4 (4 to 4)", "0 (0 to 1)")  # 0, 1, 0, 1, 0
    assert success_contrast(desc, StudyTable([r for r in rows if r["captured"]], ["v"])) == []


def test_report_shows_what_failures_have_in_common(reported_study, tmp_path):
    """A study whose cases both succeed and fail: report.html and report.md contrast the two groups."""
    from tetheropt.study.report import write_report

    out = tmp_path / "copy"
    shutil.copytree(reported_study, out)
    for f in sorted((out / "cases").glob("*.json"))[:3]:  # three of the eight held
        rec = json.loads(f.read_text())
        rec["metrics"]["captured"] = True
        f.write_text(json.dumps(rec))
    page, md = (p.read_text() for p in write_report(out))
    for text in (page, md):
        assert "Successes against failures" in text and "The 3 cases with captured against the 5 without" in text
        assert "initial.velocity_m_s[1]" in text.split("Successes against failures")[1].split("Kept cases")[0]


def test_report_renders_in_headless_chromium_without_console_errors(reported_study, tmp_path):
    """Headless Chromium loads report.html from file:// and logs no console message; the rendered
    DOM has the table and images."""
    exe = _chromium()
    if exe is None:
        pytest.skip("chromium is not installed (.ci/run installs it with apt-get; not available here)")
    url = (reported_study / "report.html").resolve().as_uri()
    res = subprocess.run([exe, *CHROMIUM_ARGS, f"--user-data-dir={tmp_path / 'profile'}", "--dump-dom", url],
                         capture_output=True, text=True, timeout=120)
    assert res.returncode == 0, res.stderr[-2000:]
    console = [line for line in res.stderr.splitlines() if ":CONSOLE" in line]
    assert console == [], console
    dom = res.stdout
    assert "<h1>Study report-test</h1>" in dom and dom.count("<img") >= 8 and dom.count("<tr class=\"ok\">") == 8
