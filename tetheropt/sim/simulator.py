"""The simulation loop: Python at the controller's and the output's rate, numba in between."""

from __future__ import annotations

import time
import warnings
from dataclasses import dataclass
from typing import Callable

import numpy as np

from ..errors import SimulationDiverged, TetheroptError
from ..problem import SURFACE_TOLERANCE_M, Problem
from . import kernels as K
from .free_flight import FreeFlight
from .model import SimModel, compile_model
from .self_contact import SC_OVERFLOW
from .state import SimState, initial_state, relative_omega_body
from .trajectory import ENERGY_TERMS, Trajectory, event


@dataclass(frozen=True)
class Observation:
    """What a controller sees (truth; navigation layers add their errors on top)."""

    t: float
    robot_pos: np.ndarray  # (R, 3) m, LVLH
    robot_vel: np.ndarray  # (R, 3) m/s
    node_pos: np.ndarray  # (N, 3) m
    node_vel: np.ndarray  # (N, 3) m/s
    target_pos: np.ndarray  # (3,) m
    target_vel: np.ndarray  # (3,) m/s
    target_quat: np.ndarray  # (4,) body -> LVLH, scalar first
    target_omega: np.ndarray  # (3,) rad/s, relative to LVLH, body axes
    grip: np.ndarray  # (R,) 1 while robot r grips
    # what each robot senses of its own arm and contact (zeros without reels)
    arm_length: np.ndarray  # (R,) m, tether deployed from robot r's reel to the arm's far end (rest length)
    reel_tension: np.ndarray  # (R,) N, tension of the element at robot r's reel
    stored_length: np.ndarray  # (R,) m, spare tether left on robot r's reel
    contact: np.ndarray  # (R,) 1 while robot r's shell touches the target
    # its gripper's anchor (the robot's centre when it closed, moved by rolling), target body frame
    # (NaN while not gripping); 1 while it rolls toward a Command.roll_to goal; 1 while its arm is
    # whole (0: let go with Command.detach, or broken)
    grip_anchor: np.ndarray | None = None  # (R, 3) m
    rolling: np.ndarray | None = None  # (R,)
    attached: np.ndarray | None = None  # (R,)
    # a navigation filter's covariance of each robot's state relative to the target (R, 6, 6);
    # None: the state is the simulator's truth, or its errors have no covariance
    nav_covariance: np.ndarray | None = None
    # the payload's pose ([payload]): centre of mass (3,) m and attitude payload -> LVLH (4,), LVLH,
    # from the best rigid fit of its truss nodes (tetheropt.sim.payload.pose_lvlh); None without one
    payload_pos: np.ndarray | None = None
    payload_quat: np.ndarray | None = None


@dataclass(frozen=True)
class Command:
    """What a controller commands each robot (a bare (R, 3) thrust array means thrust only).

    ``thrust`` (R, 3) N in LVLH; ``reel_rate`` (R,) m/s, positive reels in (shortens the arm),
    limited to ``reels.max_rate_m_s`` (None: as before); ``grip`` (R,) 1 = gripper armed (closes
    on a slow touch and holds), 0 = open (lets go at once) (None: as before; armed at the start);
    ``clutch`` (R,) N, the slip clutch's setting, at most ``reels.clutch_tension_n`` (None: as
    before; that value at the start); ``roll_to`` (R, 3) m, a point of the target's surface (body
    frame) each gripping robot rolls its gripper to at up to ``robots.roll_speed_m_s`` (a NaN row:
    it stops where it is; a robot that does not grip does not roll; None: as before);
    ``detach`` (R,) 1 = the robot lets go of its tether end now (once; None or 0: nothing)."""

    thrust: np.ndarray
    reel_rate: np.ndarray | None = None
    grip: np.ndarray | None = None
    clutch: np.ndarray | None = None
    roll_to: np.ndarray | None = None
    detach: np.ndarray | None = None


Controller = Callable[[float, Observation], "np.ndarray | Command"]


RUNAWAY_FLOOR_M_S = 0.01  # see Simulator.run


class Simulator:
    """One model, one state; ``run`` advances it and records a :class:`Trajectory`."""

    def __init__(self, problem: Problem, model: SimModel | None = None):
        self.problem = problem
        self.model = model if model is not None else compile_model(problem)
        self.state: SimState = initial_state(self.model)
        self.thrust_saturations = 0
        self.pushes: list[tuple[int, np.ndarray, float]] = []  # (robot, force N LVLH, until s): see push
        # sim.free_flight = "fast": far from the target, macro-steps of the free-flight integrator
        # (a payload rests on the target: its runs take the explicit step throughout)
        self.free_flight = (FreeFlight(self.model, self.state)
                            if problem.sim.free_flight == "fast" and not problem.payload.enabled else None)

    # --- one call into numba --------------------------------------------------------------
    def _arrays(self) -> tuple:
        """Everything ``kernels.advance`` reads or writes after its time argument, in its order
        (built once per model and state: the kernels change the arrays in place)."""
        key = (self.model, self.state)
        cached = getattr(self, "_arrays_cache", None)
        if cached is None or cached[0][0] is not key[0] or cached[0][1] is not key[1]:
            cached = self._arrays_cache = (key, self._build_arrays())
        return cached[1]

    def _build_arrays(self) -> tuple:
        m, s, w = self.model, self.state, self.state.scratch
        return (m.prm, s.pos, s.vel, s.inv_mass, s.body_mass, m.node_K, m.node_radius, m.drag_area, m.robot_nodes,
                m.node_robot, m.node_inv_inertia, s.node_omega, s.thrust, m.edges, m.EA, m.damping, s.rest,
                s.tension, m.seg_K, s.target_pos, s.target_vel, s.target_quat, s.target_omega, m.inertia,
                m.inv_inertia, m.verts, m.face_n, m.face_h, s.node_mem, s.node_depth, s.node_warm, s.seg_mem,
                s.seg_depth, s.seg_warm, s.seg_clear, s.grip_on, s.grip_anchor, s.grip_normal, s.grip_free_at,
                s.audit, s.peaks, s.events, s.ecount, w["frc"], w["tload"], w["R"], w["node_dist"], w["fdrag"],
                w["node_sep"], w["node_face"], w["node_cluster"], w["contact_flag"], w["stiff"], w["face_nw"], w["face_hw"],
                w["x_win"], w["v_win"], w["node_geo"], w["cbuf"], w["node_tq"], w["Iw"], w["vt"], w["wt"],
                w["wrel"], w["wb"], s.node_host, s.rest_rate, m.arm_nodes, m.arm_edges, m.arm_count, s.reel_k,
                s.reel_stored, s.arm_length, s.reel_cmd, s.grip_cmd, m.reel_nominal, m.node_mass, w["reel_book"],
                s.reel_speed, s.reel_clutch, s.grip_slow, s.service, w["roll_warm"], m.edge_robot,
                m.break_load, m.bar, w["sc_pairs"], w["sc_rows"], w["sc_node"], w["sc_elem"], w["sc_order"],
                w["sc_info"])  # (sc_*: self-contact)

    def advance(self, steps: int) -> float:
        """Integrate ``steps`` raw substeps of ``sim.dt_s`` from the current state: no controller
        call, no output sample, no divergence check (what :meth:`run` adds around it). The
        commands in ``state`` (thrust, reel rates, grips) hold throughout. Moves ``state.t`` and
        returns it; if a position became non-finite, returns ``−(node + 1)`` of the first such node
        and leaves ``state.t`` as it was (the state is then not usable)."""
        t = K.advance(steps, self.state.t, *self._arrays())
        if t >= 0:
            self.state.t = t
        if self.state.scratch["sc_info"][SC_OVERFLOW] > 0:  # tether self-contact: never drop a pair silently
            raise TetheroptError(f"tether self-contact: more candidate element pairs than the list's capacity"
                                 f" ({self.state.scratch['sc_pairs'].shape[0]}) at t ≈ {self.state.t:.6g} s")
        return t

    def energy_terms(self) -> np.ndarray:
        """(5,) J: kinetic nodes, kinetic target, elastic, contact potential, grip potential."""
        out = self.state.scratch["energy"]
        K.mechanical_energy(self.state.t, *self._arrays(), out)
        return out.copy()

    def reel_tension(self) -> np.ndarray:
        """(R,) N, the tension the element at each robot's reel applied in the last step."""
        return self.state.scratch["reel_book"][:, 5].copy()

    def observe(self) -> Observation:
        s, rn = self.state, self.model.robot_nodes
        return Observation(t=s.t, robot_pos=s.pos[rn].copy(), robot_vel=s.vel[rn].copy(), node_pos=s.pos.copy(),
                           node_vel=s.vel.copy(), target_pos=s.target_pos.copy(), target_vel=s.target_vel.copy(),
                           target_quat=s.target_quat.copy(),
                           target_omega=relative_omega_body(s, self.model.prm[K.P_N]), grip=s.grip_on.copy(),
                           arm_length=s.arm_length.copy(), reel_tension=self.reel_tension(),
                           stored_length=s.reel_stored.copy(), contact=(s.node_depth[rn] > 0.0).astype(np.int64),
                           grip_anchor=np.where(s.grip_on[:, None] != 0, s.grip_anchor, np.nan),
                           rolling=(s.service[:, K.SV_ROLLING] != 0).astype(np.int64),
                           attached=(s.service[:, K.SV_CUT] == 0).astype(np.int64),
                           **self._payload_pose())

    def _payload_pose(self) -> dict:
        if not self.model.payload_nodes.size:
            return {}
        from .payload import pose_lvlh

        c, q = pose_lvlh(self.model, self.state.pos)
        return {"payload_pos": c, "payload_quat": q}

    def _command(self, controller: Controller) -> None:
        out = controller(self.state.t, self.observe())
        R = self.model.robot_nodes.size
        t = self.state.t
        reel_rate = grip = clutch = roll_to = detach = None
        if isinstance(out, Command):
            thrust, reel_rate, grip, clutch = out.thrust, out.reel_rate, out.grip, out.clutch
            roll_to, detach = out.roll_to, out.detach
        else:
            thrust = out
        thrust = np.asarray(thrust, dtype=float)
        if thrust.shape != (R, 3):
            raise TetheroptError(f"controller returned thrust of shape {thrust.shape}; expected ({R}, 3) N, LVLH")
        if not np.all(np.isfinite(thrust)):
            raise TetheroptError(f"controller returned non-finite thrust at t = {t:.6g} s")
        if reel_rate is not None:
            reel_rate = np.asarray(reel_rate, dtype=float)
            if reel_rate.shape != (R,):
                raise TetheroptError(f"controller returned reel_rate of shape {reel_rate.shape}; expected ({R},) m/s")
            if not np.all(np.isfinite(reel_rate)):
                raise TetheroptError(f"controller returned a non-finite reel_rate at t = {t:.6g} s")
            if np.any(reel_rate != 0.0) and not self.model.prm[K.P_REELS_ON]:
                raise TetheroptError("controller commanded a reel rate but the robots have no reels (reels.enabled, capture.mode)")
            self.state.reel_cmd[:] = reel_rate  # the kernel limits it to reels.max_rate_m_s
        if grip is not None:
            grip = np.asarray(grip)
            if grip.shape != (R,):
                raise TetheroptError(f"controller returned grip of shape {grip.shape}; expected ({R},) 1 armed / 0 open")
            self.state.grip_cmd[:] = (grip != 0).astype(np.int64)
        if clutch is not None:
            clutch = np.asarray(clutch, dtype=float)
            if clutch.shape != (R,) or not np.all(clutch >= 0.0):
                raise TetheroptError(f"controller returned clutch of shape {clutch.shape} (expected ({R},) N, ≥ 0)")
            self.state.reel_clutch[:] = clutch  # the kernel caps it at reels.clutch_tension_n
        if roll_to is not None:
            self._roll_to(np.asarray(roll_to, dtype=float))
        if detach is not None:
            detach = np.asarray(detach)
            if detach.shape != (R,):
                raise TetheroptError(f"controller returned detach of shape {detach.shape}; expected ({R},) 1 = let go")
            for r in np.flatnonzero(detach != 0):
                self.detach(int(r))
        limit = self.problem.robots.max_thrust_n
        norm = np.linalg.norm(thrust, axis=1)
        over = norm > limit * (1 + 1e-9)
        if np.any(over):  # a thruster saturates: physical, but never silent
            self.thrust_saturations += int(over.sum())
            thrust[over] *= (limit / norm[over])[:, None]
        self.pushes = [q for q in self.pushes if q[2] > t + 1e-12]
        for r, force, _ in self.pushes:  # external forces, beside the robots' own thrust
            thrust[r] += force
        self.state.thrust[:] = thrust

    def push(self, robot: int, force_n, duration_s: float) -> None:
        """An external force (N, LVLH) on robot ``robot``'s centre for ``duration_s`` from now — a
        snagged line, a tool's kick, the test of a grip. It acts over whole controller intervals
        (it is added to the robot's thrust at each controller call while it lasts, beyond the
        thrusters' limit), so a run needs a controller; its work is booked with the thrust's."""
        f = np.asarray(force_n, dtype=float)
        if f.shape != (3,) or not np.all(np.isfinite(f)):
            raise TetheroptError(f"push: force_n must be a finite (3,) vector in N (got {force_n!r})")
        if not 0 <= robot < self.model.robot_nodes.size:
            raise TetheroptError(f"push: no robot {robot} (robots.count = {self.model.robot_nodes.size})")
        self.pushes.append((int(robot), f, self.state.t + float(duration_s)))

    def _roll_to(self, goal: np.ndarray) -> None:
        """Set each gripping robot's rolling goal (kernels.roll_anchor moves the anchor): the goal's
        anchor is its surface point stood off the contact core as far as the anchor is now."""
        from .gjk import point_query

        m, s = self.model, self.state
        R = m.robot_nodes.size
        if goal.shape != (R, 3):
            raise TetheroptError(f"controller returned roll_to of shape {goal.shape}; expected ({R}, 3) m, body frame")
        warm = np.zeros(5, np.int64)
        sv = s.service
        for r in range(R):
            g = goal[r]
            if not np.all(np.isfinite(g)) or s.grip_on[r] == 0:
                sv[r, K.SV_ROLLING] = 0.0
                continue
            d, nx, ny, nz, cx, cy, cz = point_query(g[0], g[1], g[2], m.verts, m.face_n, m.face_h, warm)
            off = d - m.prm[K.P_EDGE_R]
            if abs(off) > SURFACE_TOLERANCE_M:
                raise TetheroptError(f"controller returned roll_to[{r}] = {np.round(g, 4).tolist()} m, {off:+.3g} m off"
                                     f" the target's surface (at most {SURFACE_TOLERANCE_M} m)")
            a = s.grip_anchor[r]
            standoff = point_query(a[0], a[1], a[2], m.verts, m.face_n, m.face_h, warm)[0]
            anchor = np.array([cx, cy, cz]) + standoff * np.array([nx, ny, nz])
            sv[r, K.SV_GOAL_X:K.SV_GOAL_Z + 1] = anchor
            sv[r, K.SV_STANDOFF] = standoff
            sv[r, K.SV_ROLLING] = 1.0 if np.linalg.norm(anchor - a) > 1e-9 else 0.0

    def detach(self, r: int) -> None:
        """Robot ``r`` lets go of its tether end: the element at its reel (or at the robot) is
        removed at once, its strain energy booked as ``dissipated_break``; momentum is untouched
        (an internal force stops acting). The reel keeps what it holds."""
        m, s = self.model, self.state
        if m.arm_count[r] <= 0:
            raise TetheroptError(f"detach: robot {r} has no tether (tether.topology = {self.problem.tether.topology!r})")
        if s.service[r, K.SV_CUT] != 0:
            raise TetheroptError(f"detach: robot {r} has no tether left to let go (detached or broken before"
                                 f" t = {s.t:.6g} s)")
        e = int(m.arm_edges[r, s.reel_k[r] if m.prm[K.P_REELS_ON] else 0])
        i, j = m.edges[e]
        L = float(np.linalg.norm(s.pos[j] - s.pos[i]))
        l0 = s.rest[e]
        strain = 0.5 * m.EA[e] / l0 * (L - l0) ** 2 if L > l0 else 0.0
        tension = m.EA[e] / l0 * (L - l0) if L > l0 else 0.0
        s.audit[K.A_DISS_BREAK] += strain
        s.rest[e] = np.inf
        s.rest_rate[e] = 0.0
        s.scratch["stiff"][e] = 0.0
        s.service[r, K.SV_CUT] = 1.0
        s.reel_cmd[r] = 0.0
        n = int(s.ecount[0])
        if n < s.events.shape[0]:
            s.events[n] = (s.t, K.EV_DETACH, r, tension)
            s.ecount[0] = n + 1

    # --- the run -----------------------------------------------------------------------------
    def run(self, controller: Controller | None = None, duration_s: float | None = None,
            progress: bool | None = None) -> Trajectory:
        """Simulate ``duration_s`` (default ``sim.duration_s``) and return the trajectory.

        Raises :class:`SimulationDiverged` (with ``.trajectory`` holding what was simulated)."""
        p, m, s = self.problem, self.model, self.state
        dt = p.sim.dt_s
        total = int(round((duration_s if duration_s is not None else p.sim.duration_s) / dt))
        out_every = max(1, int(round(1.0 / (p.sim.output_rate_hz * dt))))
        ctl_every = max(1, int(round(1.0 / (p.sim.control_rate_hz * dt))))
        n_out = total // out_every + 1 + (1 if total % out_every else 0)  # the end is always a sample
        rec = _Recorder(m, n_out)
        wall0 = time.perf_counter()
        base_audit = s.audit.copy()
        rec.base_ff = float(s.audit_ff[0])
        rec.sample(0, self, base_audit)
        # the runaway check's scale: the energy at the start, at least that of the whole system moving
        # at RUNAWAY_FLOOR_M_S (a run starting at rest is not a runaway for its first millijoule)
        e_floor = 0.5 * (m.node_mass.sum() + p.target.mass_kg) * RUNAWAY_FLOOR_M_S ** 2
        e_ref = max(abs(rec.energy_total(0)), e_floor)
        bar = _progress_bar(progress, total * dt, p.name)
        step, k_out, error = 0, 1, None
        try:
            while step < total:
                if controller is not None and step % ctl_every == 0:
                    self._command(controller)
                nxt = min(total, (step // out_every + 1) * out_every)
                if controller is not None:
                    nxt = min(nxt, (step // ctl_every + 1) * ctl_every)
                t_new = None
                if self.free_flight is not None:
                    self.free_flight.state = s  # (a caller may have replaced the state)
                    # whole output intervals before the next controller call: flown and sampled in one call
                    end = total if controller is None else min(total, (step // ctl_every + 1) * ctl_every)
                    n = (end - step) // out_every if step % out_every == 0 else 0
                    if n > 0:
                        j = self.free_flight.advance_samples(n, out_every, rec, k_out, base_audit, e_ref,
                                                             p.sim.energy_growth_limit)
                        if j < 0:
                            error = f"non-finite position of node {-j - 1} near t ≈ {s.t:.6g} s"
                            break
                        if j > 0:
                            rec.held(k_out, k_out + j, self)
                            step += j * out_every
                            if bar is not None:
                                bar.update(j * out_every * dt)
                            if self.free_flight.runaway:  # the last sample's energy ran away: the recorder's message
                                error, k_out = rec.check_growth(k_out, k_out + j, e_ref, p.sim.energy_growth_limit)
                                if error is not None:
                                    break
                            else:
                                k_out += j
                            continue
                    t_new = self.free_flight.advance(nxt - step)
                if t_new is None:
                    t_new = self.advance(nxt - step)
                if t_new < 0:
                    node = int(-t_new) - 1
                    error = f"non-finite position of node {node} at t ≈ {s.t + (nxt - step) * dt:.6g} s"
                    step = nxt
                    break
                self._drain_events(rec)
                if bar is not None:
                    bar.update((nxt - step) * dt)
                step = nxt
                if step % out_every == 0 or step == total:
                    rec.sample(k_out, self, base_audit)
                    work_in = abs(rec.series["energy_work"][k_out])
                    if rec.energy_total(k_out) > p.sim.energy_growth_limit * (e_ref + work_in):
                        error = (f"runaway energy at t = {s.t:.6g} s: {rec.energy_total(k_out):.4g} J against"
                                 f" {e_ref:.4g} J at start and {work_in:.4g} J of work in (limit"
                                 f" ×{p.sim.energy_growth_limit:g}); node {rec.fastest_node(k_out)} is the fastest")
                        k_out += 1
                        break
                    k_out += 1
        finally:
            if bar is not None:
                bar.close()
        traj = rec.trajectory(k_out, self, time.perf_counter() - wall0)
        if self.thrust_saturations:
            warnings.warn(f"thrust saturated at robots.max_thrust_n in {self.thrust_saturations} commands",
                          stacklevel=2)
        if error is not None:
            traj.status, traj.message = "diverged", error
            raise SimulationDiverged(f"simulation diverged: {error}", traj)
        return traj

    def _drain_events(self, rec: "_Recorder") -> None:
        s = self.state
        n = int(s.ecount[0])
        for row in s.events[:n]:
            rec.events.append(event(*row))
        s.ecount[0] = 0


def _progress_bar(progress: bool | None, total_s: float, name: str):
    if not progress:
        return None
    from tqdm.auto import tqdm

    return tqdm(total=total_s, unit="s sim", desc=name, bar_format="{desc}: {percentage:3.0f}%|{bar}| "
                "{n:.2f}/{total:.2f} s simulated [{elapsed}<{remaining}]")


class _Recorder:
    """Preallocated output arrays; one ``sample`` per output instant."""

    def __init__(self, model: SimModel, n: int):
        N, E, R = model.node_count, model.edge_count, model.robot_nodes.size
        self.cords = model.bar == 0  # the tether's elements (a payload's bars are its structure, not tether)
        z = np.zeros
        self.series = {
            "t": z(n), "node_pos": z((n, N, 3)), "node_vel": z((n, N, 3)), "rest_length": z((n, E)),
            "tension": z((n, E)), "thrust": z((n, R, 3)), "grip": z((n, R), np.int8), "peak_tension": z(n),
            "robot_omega": z((n, R, 3)), "arm_length": z((n, R)), "reel_tension": z((n, R)),
            "stored_length": z((n, R)), "reel_k": z((n, R), np.int64), "reel_speed": z((n, R)),
            "reel_command": z((n, R)), "grip_anchor": z((n, R, 3)),
            "grip_normal": z((n, R, 3)), "contact": z((n, R), np.int8), "rolling": z((n, R), np.int8),
            "attached": z((n, R), np.int8),
            "target_pos": z((n, 3)), "target_vel": z((n, 3)), "target_quat": z((n, 4)), "target_omega": z((n, 3)),
            "contact_force": z((n, 3)), "contact_torque": z((n, 3)), "contact_count": z(n, np.int32),
            "peak_contact_force": z(n), "peak_robot_contact_force": z(n), "peak_tether_contact_force": z(n),
            "peak_penetration": z(n), "energy_work": z(n),
        }
        P = 1 if model.payload_nodes.size else 0  # the payload's pose (empty without one)
        self.series["payload_pos"], self.series["payload_quat"] = z((n * P, 3)), z((n * P, 4))
        self.energy_rows = z((n, len(ENERGY_TERMS)))  # one row a sample; ``energy`` its columns
        self.energy = {k: self.energy_rows[:, i] for i, k in enumerate(ENERGY_TERMS)}
        # (peak tension, penetration, contact force, contacts, on the robots, on the tether) of free-flight samples
        self.peaks = z((n, 6))
        self.events: list[dict] = []
        self.base_ff = 0.0  # the free-flight audit at the run's start

    def sample(self, k: int, sim: Simulator, base_audit: np.ndarray) -> None:
        s, S = sim.state, self.series
        peaks = s.peaks.copy()
        tload = s.scratch["tload"].copy()  # the last substep's load on the target
        terms = sim.energy_terms()  # also refreshes tensions at this state
        S["t"][k] = s.t
        S["node_pos"][k], S["node_vel"][k] = s.pos, s.vel
        S["rest_length"][k], S["tension"][k], S["thrust"][k] = s.rest, s.tension, s.thrust
        S["grip"][k] = s.grip_on
        S["robot_omega"][k] = s.node_omega[sim.model.robot_nodes]
        S["arm_length"][k], S["reel_tension"][k], S["stored_length"][k] = (s.arm_length, sim.reel_tension(),
                                                                            s.reel_stored)
        S["reel_k"][k], S["grip_anchor"][k], S["grip_normal"][k] = s.reel_k, s.grip_anchor, s.grip_normal
        S["reel_speed"][k], S["reel_command"][k] = s.reel_speed, s.reel_cmd
        S["contact"][k] = s.node_depth[sim.model.robot_nodes] > 0.0
        S["rolling"][k], S["attached"][k] = s.service[:, K.SV_ROLLING] != 0, s.service[:, K.SV_CUT] == 0
        S["target_pos"][k], S["target_vel"][k], S["target_quat"][k] = s.target_pos, s.target_vel, s.target_quat
        S["target_omega"][k] = relative_omega_body(s, sim.model.prm[K.P_N])
        S["contact_force"][k], S["contact_torque"][k] = tload[:3], tload[3:]
        S["peak_tension"][k] = max(peaks[K.K_TENSION], s.tension[self.cords].max(initial=0.0))
        S["peak_penetration"][k] = peaks[K.K_PENETRATION]
        S["peak_contact_force"][k] = peaks[K.K_CONTACT_FORCE]
        S["peak_robot_contact_force"][k] = peaks[K.K_ROBOT_CONTACT_FORCE]
        S["peak_tether_contact_force"][k] = peaks[K.K_TETHER_CONTACT_FORCE]
        S["contact_count"][k] = peaks[K.K_CONTACTS]
        if S["payload_pos"].shape[0]:
            from .payload import pose_lvlh

            S["payload_pos"][k], S["payload_quat"][k] = pose_lvlh(sim.model, s.pos)
        s.peaks[:] = 0.0
        a = s.audit - base_audit
        e = self.energy
        e["kinetic_nodes"][k], e["kinetic_target"][k], e["elastic"][k] = terms[0], terms[1], terms[2]
        e["contact_potential"][k], e["grip_potential"][k] = terms[3], terms[4]
        e["dissipated_tether"][k], e["dissipated_contact"][k] = a[K.A_DISS_TETHER], a[K.A_DISS_CONTACT]
        e["dissipated_friction"][k], e["dissipated_grip"][k] = a[K.A_DISS_FRICTION], a[K.A_DISS_GRIP]
        e["work_switching"][k] = a[K.A_WORK_SWITCH]
        e["dissipated_free_flight"][k] = s.audit_ff[0] - self.base_ff
        e["dissipated_self_contact"][k] = a[K.A_DISS_SELF]
        e["work_reel"][k], e["dissipated_clutch"][k], e["dissipated_reel"][k] = (a[K.A_WORK_REEL], a[K.A_DISS_CLUTCH],
                                                                                 a[K.A_DISS_REEL])
        e["dissipated_break"][k], e["work_roll"][k] = a[K.A_DISS_BREAK], a[K.A_WORK_ROLL]
        e["work_thrust"][k], e["work_drag"][k], e["work_orbit"][k] = (a[K.A_WORK_THRUST], a[K.A_WORK_DRAG],
                                                                       a[K.A_WORK_ORBIT])
        S["energy_work"][k] = (a[K.A_WORK_THRUST] + a[K.A_WORK_DRAG] + a[K.A_WORK_ORBIT] + max(a[K.A_WORK_REEL], 0.0)
                               + max(a[K.A_WORK_ROLL], 0.0))

    def held(self, k0: int, k1: int, sim: Simulator) -> None:
        """Samples k0…k1−1 recorded by the free flight: the series it leaves to the caller (what
        holds over its macro-steps: thrust, rest lengths, grips, reels, robot spin; no contact: the
        contact force, torque and potentials keep their allocated zeros, every sample being written once)."""
        s, S, rn = sim.state, self.series, sim.model.robot_nodes
        sl = slice(k0, k1)
        S["rest_length"][sl], S["thrust"][sl], S["grip"][sl] = s.rest, s.thrust, s.grip_on
        S["robot_omega"][sl] = s.node_omega[rn]
        S["arm_length"][sl], S["reel_tension"][sl], S["stored_length"][sl] = (s.arm_length,
                                                                             s.scratch["reel_book"][:, 5], s.reel_stored)
        S["reel_k"][sl], S["grip_anchor"][sl], S["grip_normal"][sl] = s.reel_k, s.grip_anchor, s.grip_normal
        S["reel_speed"][sl], S["reel_command"][sl] = s.reel_speed, s.reel_cmd
        S["contact"][sl] = s.node_depth[rn] > 0.0
        S["rolling"][sl], S["attached"][sl] = s.service[:, K.SV_ROLLING] != 0, s.service[:, K.SV_CUT] == 0
        P = self.peaks
        S["peak_tension"][sl], S["peak_penetration"][sl] = P[sl, 0], P[sl, 1]
        S["peak_contact_force"][sl], S["contact_count"][sl] = P[sl, 2], P[sl, 3]
        S["peak_robot_contact_force"][sl], S["peak_tether_contact_force"][sl] = P[sl, 4], P[sl, 5]

    def check_growth(self, k0: int, k1: int, e_ref: float, limit: float) -> tuple[str | None, int]:
        """(the runaway-energy message of the first of samples k0…k1−1 whose energy (the first five
        terms: the state's) exceeds ``limit`` × (the start's + the work in), or None; the samples to
        keep)."""
        work = np.abs(self.series["energy_work"][k0:k1])
        over = np.nonzero(self.energy_rows[k0:k1, :5].sum(axis=1) > limit * (e_ref + work))[0]
        if not over.size:
            return None, k1
        k = k0 + int(over[0])
        return (f"runaway energy at t = {self.series['t'][k]:.6g} s: {self.energy_total(k):.4g} J against"
                f" {e_ref:.4g} J at start and {work[k - k0]:.4g} J of work in (limit ×{limit:g}); node"
                f" {self.fastest_node(k)} is the fastest"), k + 1

    def energy_total(self, k: int) -> float:
        e = self.energy
        return float(sum(e[x][k] for x in ("kinetic_nodes", "kinetic_target", "elastic", "contact_potential",
                                           "grip_potential")))

    def fastest_node(self, k: int) -> int:
        return int(np.argmax(np.linalg.norm(self.series["node_vel"][k], axis=1)))

    def trajectory(self, n: int, sim: Simulator, wall_s: float) -> Trajectory:
        m = sim.model
        S = {k: v[:n] for k, v in self.series.items() if k != "energy_work"}
        poly = sim.problem.target.polyhedron
        faces = [np.asarray(f, np.int64) for f in poly.faces] if poly is not None else []
        return Trajectory(**S, energy={k: v[:n].copy() for k, v in self.energy.items()}, node_mass=m.node_mass.copy(),
                          edges=m.edges.copy(), robot_nodes=m.robot_nodes.copy(), target_vertices=m.shape_verts.copy(),
                          target_faces=faces, events=list(self.events), problem=sim.problem.to_dict(),
                          dt_s=sim.problem.sim.dt_s, wall_time_s=wall_s, breaking_load_n=m.breaking_load_n,
                          arm_nodes=m.arm_nodes.copy())


def simulate(problem: Problem, controller: Controller | None = None, progress: bool | None = None) -> Trajectory:
    """Simulate ``problem`` (paper §3-4) with an optional controller; returns the Trajectory.

    ``controller(t, observation) -> thrust (robots, 3)`` N in LVLH is called at
    ``sim.control_rate_hz``; its command is held in between (and saturated at
    ``robots.max_thrust_n`` with a warning). It may return a :class:`Command` instead. Without
    a controller the problem's own flies: the capture controller when ``capture.mode`` is
    "active" (``tetheropt.capture.controller_for``)."""
    if controller is None:
        from ..capture import controller_for

        controller = controller_for(problem)
    return Simulator(problem).run(controller, progress=progress)


def restart(problem: Problem, trajectory: Trajectory, t_s: float) -> Simulator:
    """A simulator at the sample of ``trajectory`` nearest ``t_s``: nodes, rest lengths, target,
    robot spin, grips, reels (with their motors' rates and the held reel command) and the held
    thrust as recorded. Contacts open new episodes (their impact speeds are not recorded), so the
    first step of a contact may differ from the run's."""
    sim = Simulator(problem)
    m, s, tr = sim.model, sim.state, trajectory
    k = int(np.argmin(np.abs(tr.t - t_s)))
    if abs(tr.t[k] - t_s) > 0.5 / problem.sim.output_rate_hz + 1e-12:
        raise TetheroptError(f"restart: no sample near t = {t_s:.6g} s (the trajectory covers"
                             f" {tr.t[0]:.6g}-{tr.t[-1]:.6g} s)")
    if tr.node_pos.shape[1] != m.node_count or tr.edges.shape != m.edges.shape:
        raise TetheroptError(f"restart: the trajectory has {tr.node_pos.shape[1]} nodes and {tr.edges.shape[0]}"
                             f" elements, the problem {m.node_count} and {m.edge_count} (another tether or reels)")
    s.t = float(tr.t[k])
    s.pos[:], s.vel[:], s.rest[:] = tr.node_pos[k], tr.node_vel[k], tr.rest_length[k]
    s.target_pos[:], s.target_vel[:], s.target_quat[:] = tr.target_pos[k], tr.target_vel[k], tr.target_quat[k]
    R = np.zeros((3, 3))
    K.quat_to_matrix(s.target_quat, R)
    s.target_omega[:] = tr.target_omega[k] + m.prm[K.P_N] * R[2, :]  # recorded relative to LVLH
    s.thrust[:] = tr.thrust[k]
    s.grip_on[:] = tr.grip[k]
    if tr.robot_omega.size:
        s.node_omega[m.robot_nodes] = tr.robot_omega[k]
    if tr.grip_anchor.size:
        s.grip_anchor[:], s.grip_normal[:] = tr.grip_anchor[k], tr.grip_normal[k]
    if tr.reel_k.size:
        s.reel_k[:], s.reel_stored[:], s.arm_length[:] = tr.reel_k[k], tr.stored_length[k], tr.arm_length[k]
        s.scratch["reel_book"][:, 5] = tr.reel_tension[k]  # what the first observation senses
    if tr.attached.size:  # an arm let go of or broken stays cut (a roll in progress does not resume)
        s.service[:, K.SV_CUT] = (tr.attached[k] == 0).astype(float)
    if tr.reel_speed.size:  # the motors keep turning at their rates (they slew to a new command)
        s.reel_speed[:], s.reel_cmd[:] = tr.reel_speed[k], tr.reel_command[k]
    s.body_mass[:] = m.node_mass
    s.node_host[:] = -1
    for r in range(m.robot_nodes.size):
        rb = m.arm_nodes[r, 0]
        for n in m.arm_nodes[r, 1:1 + s.reel_k[r]]:
            s.node_host[n] = rb
            s.body_mass[rb] += s.body_mass[n]
            s.body_mass[n] = 0.0
    s.inv_mass[:] = np.divide(1.0, s.body_mass, out=np.zeros_like(s.body_mass), where=s.body_mass > 0)
    s.scratch["stiff"][:] = m.EA / s.rest
    return sim
