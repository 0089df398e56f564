"""What ground support can tell the robots, before and through a planned approach.

:func:`analyse` tracks the target (and the robots, where a station tracks them) for ``hours``
before the approach starts (t = 0, the robots' release) and then along the planned approach to
the capture time: the passes of every station, the filter's σ and its actual error, of the
target's absolute state and of each robot's state relative to the target, over time; and the
accuracy at the planned capture time. The truth is the HCW motion (the simulator's dynamics):
the target drifts, the robots hold their release states before t = 0 and fly the plan after it
(its states at the shooting nodes, piecewise-constant accelerations in between, which the robots'
accelerometers measure with their noise).
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..orbit import hcw_input_matrix, hcw_stm


@dataclass
class NavAnalysis:
    """The result of :func:`analyse`. ``runs``: per sensor set ("ground", "ground+relative"), the
    series (every ``record_s`` and at the capture time; times ``t_s`` from the release, negative
    before it) ``sigma_target_m`` / ``error_target_m`` (the target's position σ, √trace, and error)
    and ``sigma_relative_m`` / ``error_relative_m`` (the worst robot's relative position), the
    numbers ``at_capture`` (the planned capture time) and the measurement ``counts``."""

    problem: str
    start_utc: str
    hours: float
    capture_s: float
    stations: list
    passes: list
    runs: dict
    wall_s: float = 0.0

    def to_dict(self) -> dict:
        return {"problem": self.problem, "start_utc": self.start_utc, "hours": self.hours,
                "capture_s": self.capture_s, "stations": self.stations,
                "passes": [p.__dict__ | {"duration_s": p.duration_s} for p in self.passes],
                "at_capture": {k: r["at_capture"] for k, r in self.runs.items()},
                "counts": {k: r["counts"] for k, r in self.runs.items()}, "wall_s": self.wall_s}

    def table(self) -> str:
        """The accuracy at the capture time per sensor set and the passes per station, as text."""
        lines = [f"navigation of {self.problem}: {len(self.stations)} station(s), {self.hours:g} h of tracking"
                 f" before the release (t = 0), capture at t = {self.capture_s:g} s", ""]
        rows = [("target position", "target_sigma_pos_m", "target_error_pos_m", "m"),
                ("target velocity", "target_sigma_vel_m_s", "target_error_vel_m_s", "m/s"),
                ("relative position, worst robot", "relative_sigma_pos_m", "relative_error_pos_m", "m"),
                ("relative velocity, worst robot", "relative_sigma_vel_m_s", "relative_error_vel_m_s", "m/s")]
        names = list(self.runs)
        head = f"{'at the planned capture time':<32}" + "".join(f"{n + ': σ':>22}{'error':>12}" for n in names)
        lines.append(head)
        for label, ks, ke, unit in rows:
            if all(self.runs[n]["at_capture"].get(ks) is None for n in names):
                continue
            cells = "".join(f"{self.runs[n]['at_capture'][ks]:>18.3g} {unit:<3}{self.runs[n]['at_capture'][ke]:>12.3g}"
                            for n in names)
            lines.append(f"  {label:<30}" + cells)
        w = max([len(s["name"]) for s in self.stations] + [7]) + 2
        lines += ["", f"  {'station':<{w}}{'kind':<9}{'passes':>6}{'in view (min)':>15}{'longest (min)':>15}"
                      f"{'best elevation (deg)':>22}"]
        for s in self.stations:
            mine = [p for p in self.passes if p.station == s["name"]]
            dur = [p.duration_s / 60.0 for p in mine]
            best = max((p.max_elevation_deg for p in mine), default=float("nan"))
            lines.append(f"  {s['name']:<{w}}{s['kind']:<9}{len(mine):>6}{sum(dur):>15.1f}"
                         f"{max(dur, default=0.0):>15.1f}{best:>22.1f}")
        return "\n".join(lines)

    def plot(self, path) -> Path:
        """Visibility per station (bars), the target's and the relative position σ and error over
        time (log scale) for each sensor set, the release and the capture marked: a PNG at ``path``."""
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt

        fig = plt.figure(figsize=(10, 10.5))
        grid = fig.add_gridspec(4, 1, height_ratios=[max(len(self.stations), 1) * 0.35 + 0.6, 2, 2, 2])
        ax = [fig.add_subplot(grid[0])]
        ax += [fig.add_subplot(grid[i], sharex=ax[0]) for i in (1, 2)]
        zoom = fig.add_subplot(grid[3])
        names = [s["name"] for s in self.stations]
        for k, name in enumerate(names):
            spans = [(p.rise_s / 3600.0, p.duration_s / 3600.0) for p in self.passes if p.station == name]
            ax[0].broken_barh(spans, (k - 0.35, 0.7), color="tab:blue")
        ax[0].set_yticks(range(len(names)), names)
        ax[0].set_ylim(-0.6, max(len(names), 1) - 0.4)
        ax[0].set_title("passes above each station's elevation mask")
        colours = {"ground": "tab:orange", "ground+relative": "tab:purple"}
        for run, r in self.runs.items():
            h = r["t_s"] / 3600.0
            c = colours.get(run, "tab:gray")
            for a, sig, err in ((ax[1], r["sigma_target_m"], r["error_target_m"]),
                                (ax[2], r["sigma_relative_m"], r["error_relative_m"])):
                a.semilogy(h, sig, color=c, label=f"{run}: filter σ (√trace)")
                a.semilogy(h, err, color=c, lw=0.7, ls="--", alpha=0.8, label=f"{run}: actual error")
        for a, what in ((ax[1], "target position (m)"), (ax[2], "relative position, worst robot (m)")):
            a.set_ylabel(what)
            a.grid(True, which="both", alpha=0.3)
            a.legend(loc="upper right", fontsize=7)
        for a in ax:
            a.axvline(0.0, color="tab:green", ls="--", lw=1)
            a.axvline(self.capture_s / 3600.0, color="tab:red", ls=":", lw=1)
        ax[2].set_xlabel("time from the robots' release (h); green: release, red: planned capture")
        # the approach itself, in seconds: where the relative sensor takes over
        t0 = -0.1 * max(self.capture_s, 60.0)
        for run, r in self.runs.items():
            sel = r["t_s"] >= t0
            c = colours.get(run, "tab:gray")
            zoom.semilogy(r["t_s"][sel], r["sigma_relative_m"][sel], color=c, label=f"{run}: filter σ")
            zoom.semilogy(r["t_s"][sel], r["error_relative_m"][sel], color=c, lw=0.7, ls="--",
                          label=f"{run}: actual error")
        zoom.axvline(0.0, color="tab:green", ls="--", lw=1)
        zoom.axvline(self.capture_s, color="tab:red", ls=":", lw=1)
        zoom.set_xlabel("the approach: time from the release (s)")
        zoom.set_ylabel("relative position, worst robot (m)")
        zoom.grid(True, which="both", alpha=0.3)
        zoom.legend(loc="lower left", fontsize=7)
        fig.suptitle(f"{self.problem}: ground-supported navigation")
        fig.tight_layout()
        path = Path(path)
        fig.savefig(path, dpi=110)
        plt.close(fig)
        return path

    def write(self, out) -> dict:
        """nav.json, passes.csv, timeline.csv and nav.png into the folder ``out``; returns the paths."""
        out = Path(out)
        out.mkdir(parents=True, exist_ok=True)
        paths = {"json": out / "nav.json", "passes": out / "passes.csv", "timeline": out / "timeline.csv",
                 "plot": out / "nav.png"}
        paths["json"].write_text(json.dumps(self.to_dict(), indent=2, default=float))
        rows = ["station,rise_s,culmination_s,set_s,duration_s,max_elevation_deg,rise_utc,set_utc"]
        rows += [f"{p.station},{p.rise_s:.1f},{p.culmination_s:.1f},{p.set_s:.1f},{p.duration_s:.1f},"
                 f"{p.max_elevation_deg:.2f},{p.rise_utc},{p.set_utc}" for p in self.passes]
        paths["passes"].write_text("\n".join(rows) + "\n")
        lines = ["sensors,t_s,sigma_target_m,error_target_m,sigma_relative_m,error_relative_m"]
        for run, r in self.runs.items():
            for row in zip(r["t_s"], r["sigma_target_m"], r["error_target_m"], r["sigma_relative_m"],
                           r["error_relative_m"]):
                lines.append(run + "," + ",".join(f"{v:.6g}" for v in row))
        paths["timeline"].write_text("\n".join(lines) + "\n")
        self.plot(paths["plot"])
        return paths


def _plan_truth(plan, n: float):
    """``truth(t) -> ((R, 6), accel (R, 3))`` of the robots along ``plan`` and the plan's node times:
    HCW from the plan's start with, per interval, the constant acceleration that brings each robot
    to the plan's next node (least squares over position and velocity), so that the truth is one
    continuous HCW motion under piecewise-constant accelerations."""
    st = plan.states()
    t = np.asarray(plan.t, float)
    xp = np.concatenate([st["robot_pos"], st["robot_vel"]], axis=2)  # (K+1, R, 6)
    x = [xp[0]]
    accel = []
    for k in range(len(t) - 1):
        dt = t[k + 1] - t[k]
        G = hcw_input_matrix(n, dt)
        drift = x[k] @ hcw_stm(n, dt).T
        a = np.linalg.lstsq(G, (xp[k + 1] - drift).T, rcond=None)[0].T  # (R, 3)
        accel.append(a)
        x.append(drift + a @ G.T)
    x, accel = np.array(x), np.array(accel)

    def truth(tq: float):
        if tq <= t[0]:
            return x[0].copy(), np.zeros_like(x[0, :, :3])
        k = min(int(np.searchsorted(t, tq, side="right")) - 1, len(t) - 2)
        dt = tq - t[k]
        return x[k] @ hcw_stm(n, dt).T + accel[k] @ hcw_input_matrix(n, dt).T, accel[k]

    return truth, t


SENSORS = ("ground", "ground+relative")


def _approach_phase(problem, orbit, stations, arc, T, node_t, truth_at, record_s, rng, relative: bool):
    """The joint filter from the release to the capture time ``T`` (continuing the prior arc
    ``arc``): ``(t, σ_target, err_target, σ_rel, err_rel)`` lists on the record grid, the accuracy
    at ``T`` and the measurement counts."""
    from .ground import _arc_times, accelerometer_noise, flight_tracking

    nav = problem.navigation
    truth0 = truth_at(0.0)[0]
    R = truth0.shape[0] - 1
    trk = flight_tracking(problem, orbit, stations, truth0, rng, relative, 0.0, arc)
    # the instants: the plan's nodes (the accelerations change there), the station samples in
    # passes, the relative sensor's samples and the record grid
    rel_t = np.arange(0.0, T, 1.0 / nav.relative_rate_hz) if relative else np.zeros(0)
    station_times = _arc_times(problem, orbit, stations, 0.0, T, record_s)
    times = np.unique(np.round(np.concatenate([node_t, rel_t, station_times, [T]]), 9))
    times = times[(times > 0.0) & (times <= T)]
    density = nav.accelerometer_noise_m_s2_rthz
    series = ([], [], [], [], [])
    prev = 0.0
    for t in trk.visits(times):
        xtrue, _ = truth_at(t)
        accel = np.zeros((R + 1, 3))
        # each robot's accelerometer over (prev, t]: the interval's acceleration and its noise
        accel[1:] = truth_at(0.5 * (prev + t))[1] + accelerometer_noise(density, t - prev, rng, (R, 3))
        trk.sensed(prev, accel)
        trk.step(t, xtrue)
        prev = t
        if abs(t / record_s - round(t / record_s)) < 1e-9 or t == T:
            acc = trk.accuracy(xtrue)
            for lst, v in zip(series, (t, acc["objects"]["sigma_pos"][0], acc["objects"]["err_pos"][0],
                                       max(acc["relative"]["sigma_pos"]), max(acc["relative"]["err_pos"]))):
                lst.append(v)
    acc = trk.accuracy(truth_at(T)[0])
    at = {"target_sigma_pos_m": acc["objects"]["sigma_pos"][0], "target_error_pos_m": acc["objects"]["err_pos"][0],
          "target_sigma_vel_m_s": acc["objects"]["sigma_vel"][0], "target_error_vel_m_s": acc["objects"]["err_vel"][0],
          "relative_sigma_pos_m": max(acc["relative"]["sigma_pos"]),
          "relative_error_pos_m": max(acc["relative"]["err_pos"]),
          "relative_sigma_vel_m_s": max(acc["relative"]["sigma_vel"]),
          "relative_error_vel_m_s": max(acc["relative"]["err_vel"])}
    return series, at, {k: int(v) for k, v in trk.schedule.counts.items()}


def analyse(problem, hours: float = 24.0, *, record_s: float = 60.0, seed: int = 0, plan=None,
            sensors=SENSORS) -> NavAnalysis:
    """Track for ``hours`` before the release and along the approach (module docstring), once per
    sensor set of ``sensors`` ("ground": the stations alone; "ground+relative": with the robots'
    relative sensor), both from the same tracking before the release. ``plan``: the approach plan
    (default: :func:`tetheropt.plan.approach` of the problem's ``[approach]``; without one, the
    target alone up to t = 0)."""
    import time

    from .ground import arc_handover_s, arc_objects, prior_arc
    from .orbits import ReferenceOrbit
    from .stations import Station, passes

    t_wall = time.perf_counter()
    orbit = ReferenceOrbit.from_problem(problem)
    stations = Station.from_problem(problem)
    streams = np.random.SeedSequence(seed).spawn(1 + len(sensors))
    rng = np.random.default_rng(streams[0])
    n = orbit.mean_motion_rad_s
    nav = problem.navigation
    if plan is None and problem.approach is not None:
        from ..plan import approach

        plan = approach(problem)
    T = plan.duration_s if plan is not None else 0.0
    H = float(hours) * 3600.0
    target0 = np.concatenate([problem.target.position_m, problem.target.velocity_m_s]).astype(float)
    R = plan.robots if plan is not None else 0
    robots_truth, node_t = (_plan_truth(plan, n) if plan is not None else (None, np.zeros(0)))

    def truth_at(t):
        xt = hcw_stm(n, t) @ target0
        if R == 0:
            return xt[None], None
        xr, a = robots_truth(t)
        return np.vstack([xt[None], xr]), a

    tracked = arc_objects(problem) if R else [0]
    x0_all, _ = truth_at(0.0)
    hand: dict = {}
    xa, Pa, hist = prior_arc(problem, orbit, stations, x0_all[tracked], rng, tracked, duration_s=H,
                             record_s=record_s, handover_s=arc_handover_s(stations), handover=hand)
    arc = [list(hist[:, i]) for i in range(5)]  # t, σ_target, err_target, σ_rel, err_rel
    runs: dict = {}
    if R:
        for k, name in enumerate(sensors):
            rec = min(record_s, max(T / 300.0, 0.1))  # the approach recorded finer: its last seconds matter
            series, at, counts = _approach_phase(problem, orbit, stations, (xa, Pa, hand), T, node_t, truth_at,
                                                 rec, np.random.default_rng(streams[1 + k]),
                                                 name == "ground+relative")
            runs[name] = {"series": [arc[i] + series[i] for i in range(5)], "at_capture": at, "counts": counts}
    else:
        runs["ground"] = {"series": arc, "counts": {},
                          "at_capture": {"target_sigma_pos_m": math.sqrt(np.trace(Pa[:3, :3])),
                                         "target_error_pos_m": float(np.linalg.norm(xa[0, :3] - target0[:3])),
                                         "target_sigma_vel_m_s": math.sqrt(np.trace(Pa[3:6, 3:6])),
                                         "target_error_vel_m_s": float(np.linalg.norm(xa[0, 3:] - target0[3:]))}}
    all_passes = passes(problem, H + T, orbit=orbit, start_s=-H) if stations else []
    return NavAnalysis(problem=problem.name, start_utc=orbit.start_utc.isoformat(), hours=float(hours), capture_s=T,
                       stations=[{"name": s.name, "kind": s.spec.kind} for s in stations], passes=all_passes,
                       runs={k: {"t_s": np.array(v["series"][0]), "sigma_target_m": np.array(v["series"][1]),
                                 "error_target_m": np.array(v["series"][2]),
                                 "sigma_relative_m": np.array(v["series"][3]),
                                 "error_relative_m": np.array(v["series"][4]),
                                 "at_capture": v["at_capture"], "counts": v["counts"]} for k, v in runs.items()},
                       wall_s=time.perf_counter() - t_wall)
