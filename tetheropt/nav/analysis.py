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
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ..orbit import hcw_input_matrix, hcw_stm


@dataclass
class NavAnalysis:
    """The result of :func:`analyse`. Series (every ``record_s`` and at the capture time), times
    in s from the release (negative: before it): ``sigma_target_m`` / ``error_target_m`` the target's
    position σ and error; ``sigma_relative_m`` / ``error_relative_m`` the worst robot's relative
    position σ and error (NaN while the robots are not estimated yet). ``at_capture``: the numbers
    at the planned capture time."""

    problem: str
    start_utc: str
    hours: float
    capture_s: float
    source: str
    stations: list
    passes: list
    t_s: np.ndarray
    sigma_target_m: np.ndarray
    error_target_m: np.ndarray
    sigma_relative_m: np.ndarray
    error_relative_m: np.ndarray
    at_capture: dict
    counts: dict = field(default_factory=dict)
    wall_s: float = 0.0

    def to_dict(self) -> dict:
        return {"problem": self.problem, "start_utc": self.start_utc, "hours": self.hours,
                "capture_s": self.capture_s, "source": self.source, "stations": self.stations,
                "passes": [p.__dict__ | {"duration_s": p.duration_s} for p in self.passes],
                "at_capture": self.at_capture, "counts": self.counts, "wall_s": self.wall_s}

    def table(self) -> str:
        """The accuracy at the capture time and the passes per station, as text."""
        a = self.at_capture
        lines = [f"navigation of {self.problem}: {self.source}, {len(self.stations)} station(s),"
                 f" {self.hours:g} h of tracking before the release, capture at t = {self.capture_s:g} s",
                 "", "at the planned capture time     σ          actual error",
                 f"  target position          {_m(a['target_sigma_pos_m'])}  {_m(a['target_error_pos_m'])}",
                 f"  target velocity          {_ms(a['target_sigma_vel_m_s'])}  {_ms(a['target_error_vel_m_s'])}"]
        if a.get("relative_sigma_pos_m") is not None:
            lines += [f"  relative position (worst robot) {_m(a['relative_sigma_pos_m'])}  {_m(a['relative_error_pos_m'])}",
                      f"  relative velocity (worst robot) {_ms(a['relative_sigma_vel_m_s'])}  "
                      f"{_ms(a['relative_error_vel_m_s'])}"]
        lines += ["", "station         kind     passes  in view (min)  longest (min)  best elevation (deg)"]
        for s in self.stations:
            mine = [p for p in self.passes if p.station == s["name"]]
            dur = [p.duration_s / 60.0 for p in mine]
            lines.append(f"  {s['name']:<14}{s['kind']:<9}{len(mine):>6}  {sum(dur):>13.1f}  "
                         f"{(max(dur) if dur else 0.0):>13.1f}  "
                         f"{(max(p.max_elevation_deg for p in mine) if mine else float('nan')):>20.1f}")
        return "\n".join(lines)

    def plot(self, path) -> Path:
        """Visibility per station (bars), the target's and the relative position σ and error over
        time (log scale), the release and the capture marked: a PNG at ``path``."""
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt

        h = self.t_s / 3600.0
        fig, ax = plt.subplots(3, 1, figsize=(10, 8), sharex=True,
                               gridspec_kw={"height_ratios": [max(len(self.stations), 1) * 0.35 + 0.6, 2, 2]})
        names = [s["name"] for s in self.stations]
        for k, name in enumerate(names):
            spans = [(p.rise_s / 3600.0, p.duration_s / 3600.0) for p in self.passes if p.station == name]
            ax[0].broken_barh(spans, (k - 0.35, 0.7), color="tab:blue")
        ax[0].set_yticks(range(len(names)), names)
        ax[0].set_ylim(-0.6, max(len(names), 1) - 0.4)
        ax[0].set_title("passes above each station's elevation mask")
        for a, sig, err, what in ((ax[1], self.sigma_target_m, self.error_target_m, "target position"),
                                  (ax[2], self.sigma_relative_m, self.error_relative_m, "relative position (worst robot)")):
            a.semilogy(h, sig, label="filter σ (√trace)", color="tab:orange")
            a.semilogy(h, err, label="actual error", color="k", lw=0.8, alpha=0.7)
            a.set_ylabel(f"{what} (m)")
            a.grid(True, which="both", alpha=0.3)
            a.legend(loc="upper right", fontsize=8)
        for a in ax:
            a.axvline(0.0, color="tab:green", ls="--", lw=1)
            a.axvline(self.capture_s / 3600.0, color="tab:red", ls=":", lw=1)
        ax[2].set_xlabel("time from the robots' release (h); green: release, red: planned capture")
        fig.suptitle(f"{self.problem}: {self.source}")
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
        tl = np.column_stack([self.t_s, self.sigma_target_m, self.error_target_m, self.sigma_relative_m,
                              self.error_relative_m])
        np.savetxt(paths["timeline"], tl, delimiter=",", fmt="%.6g",
                   header="t_s,sigma_target_m,error_target_m,sigma_relative_m,error_relative_m", comments="")
        self.plot(paths["plot"])
        return paths


def _m(v) -> str:
    return f"{v:10.4g} m " if v is not None else "         - "


def _ms(v) -> str:
    return f"{v:10.4g} m/s" if v is not None else "         - "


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


def analyse(problem, hours: float = 24.0, *, record_s: float = 60.0, seed: int = 0, plan=None,
            progress: bool = False) -> NavAnalysis:
    """Track for ``hours`` before the release and along the approach (module docstring). ``plan``:
    the approach plan (default: :func:`tetheropt.plan.approach` of the problem's ``[approach]``;
    without one, the target alone up to t = 0)."""
    import time

    from .ground import GroundTracking, _arc_times, _prior_covariance, arc_objects, prior_arc
    from .orbits import ReferenceOrbit
    from .stations import Station, passes

    t_wall = time.perf_counter()
    orbit = ReferenceOrbit.from_problem(problem)
    stations = Station.from_problem(problem)
    rng = np.random.default_rng(seed)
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
    xa, Pa, hist = prior_arc(problem, orbit, stations, x0_all[tracked], rng, tracked, duration_s=H,
                             record_s=record_s)
    # the series of the arc: the target's σ and error; relative ones only where robots are tracked
    t_list = list(hist[:, 0])
    sig_t, err_t = list(hist[:, 1]), list(hist[:, 2])
    sig_r, err_r = list(hist[:, 3]), list(hist[:, 4])
    counts = {"arc_measurements": 0}
    at_capture: dict = {}
    if R:
        rest = [o for o in range(1, R + 1) if o not in tracked]
        Pr = _prior_covariance(nav, rest)
        x0 = np.empty_like(x0_all)
        x0[tracked] = xa
        x0[rest] = x0_all[rest] + (np.sqrt(np.diag(Pr)) * rng.standard_normal(6 * len(rest))).reshape(-1, 6)
        N = 6 * (R + 1)
        idx = np.concatenate([np.arange(6 * o, 6 * o + 6) for o in tracked + rest])
        P_order = np.zeros((N, N))
        P_order[:Pa.shape[0], :Pa.shape[0]] = Pa
        P_order[Pa.shape[0]:, Pa.shape[0]:] = Pr
        P0 = np.zeros((N, N))
        P0[np.ix_(idx, idx)] = P_order
        relative = nav.source == "ground+relative"
        trk = GroundTracking(problem, orbit, stations, range(R + 1), x0, P0, 0.0, rng, relative)
        # the instants: the plan's nodes (the accelerations change there), the station samples in
        # passes, the relative sensor's samples and the record grid
        rel_t = np.arange(0.0, T, 1.0 / nav.relative_rate_hz) if relative else np.zeros(0)
        station_times = _arc_times(problem, orbit, stations, 0.0, T, record_s)
        times = np.unique(np.round(np.concatenate([node_t, rel_t, station_times, [T]]), 9))
        times = times[(times > 0.0) & (times <= T)]
        density = nav.accelerometer_noise_m_s2_rthz
        prev = 0.0
        for t in trk.visits(times):
            xtrue, a = truth_at(t)
            accel = np.zeros((R + 1, 3))
            # each robot's accelerometer over (prev, t]: the interval's acceleration and its noise
            accel[1:] = truth_at(0.5 * (prev + t))[1] + density / math.sqrt(t - prev) * rng.standard_normal((R, 3))
            trk.sensed(prev, accel)
            trk.step(t, xtrue)
            prev = t
            on_record = abs(t / record_s - round(t / record_s)) < 1e-9 or t == T
            if on_record:
                acc = trk.accuracy(xtrue)
                t_list.append(t)
                sig_t.append(acc["objects"]["sigma_pos"][0])
                err_t.append(acc["objects"]["err_pos"][0])
                sig_r.append(max(acc["relative"]["sigma_pos"]))
                err_r.append(max(acc["relative"]["err_pos"]))
        acc = trk.accuracy(truth_at(T)[0])
        at_capture = {"target_sigma_pos_m": acc["objects"]["sigma_pos"][0],
                      "target_error_pos_m": acc["objects"]["err_pos"][0],
                      "target_sigma_vel_m_s": acc["objects"]["sigma_vel"][0],
                      "target_error_vel_m_s": acc["objects"]["err_vel"][0],
                      "relative_sigma_pos_m": max(acc["relative"]["sigma_pos"]),
                      "relative_error_pos_m": max(acc["relative"]["err_pos"]),
                      "relative_sigma_vel_m_s": max(acc["relative"]["sigma_vel"]),
                      "relative_error_vel_m_s": max(acc["relative"]["err_vel"])}
        counts.update({k: int(v) for k, v in trk.schedule.counts.items()})
    else:
        P = Pa
        at_capture = {"target_sigma_pos_m": math.sqrt(np.trace(P[:3, :3])),
                      "target_error_pos_m": float(np.linalg.norm(xa[0, :3] - target0[:3])),
                      "target_sigma_vel_m_s": math.sqrt(np.trace(P[3:6, 3:6])),
                      "target_error_vel_m_s": float(np.linalg.norm(xa[0, 3:] - target0[3:]))}
    all_passes = passes(problem, H + T, orbit=orbit, start_s=-H) if stations else []
    return NavAnalysis(problem=problem.name, start_utc=orbit.start_utc.isoformat(), hours=float(hours), capture_s=T,
                       source=nav.source, stations=[{"name": s.name, "kind": s.spec.kind} for s in stations],
                       passes=all_passes, t_s=np.array(t_list), sigma_target_m=np.array(sig_t),
                       error_target_m=np.array(err_t), sigma_relative_m=np.array(sig_r),
                       error_relative_m=np.array(err_r), at_capture=at_capture, counts=counts,
                       wall_s=time.perf_counter() - t_wall)
