"""3-D snapshots of a capture (paper Figs. 3-4) and the energy audit over time (matplotlib, Agg)."""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from mpl_toolkits.mplot3d.art3d import Poly3DCollection  # noqa: E402

from ..sim.metrics import _quat_matrices  # noqa: E402
from ..sim.trajectory import Trajectory  # noqa: E402


def _draw(ax, traj: Trajectory, k: int, span: float) -> None:
    R = _quat_matrices(traj.target_quat[k:k + 1])[0]
    c = traj.target_pos[k]
    if traj.target_vertices.size and traj.target_faces:
        v = c + traj.target_vertices @ R.T
        polys = [v[f] for f in traj.target_faces]
        ax.add_collection3d(Poly3DCollection(polys, facecolor="#9db4c8", edgecolor="#35506b", alpha=0.45, lw=0.6))
    p = traj.node_pos[k]
    for i, j in traj.edges:
        ax.plot(*np.stack([p[i], p[j]]).T, color="#b3541e", lw=0.9)
    rp = p[traj.robot_nodes]
    gripping = traj.grip[k].astype(bool)
    ax.scatter(*rp[~gripping].T, color="#1b5e20", s=22, depthshade=False)
    if gripping.any():
        ax.scatter(*rp[gripping].T, color="#c2185b", s=30, marker="s", depthshade=False)
    ax.set_xlim(c[0] - span, c[0] + span)
    ax.set_ylim(c[1] - span, c[1] + span)
    ax.set_zlim(c[2] - span, c[2] + span)
    ax.set_box_aspect((1, 1, 1))
    ax.set_title(f"t = {traj.t[k]:.2f} s", fontsize=9)
    ax.set_xlabel("x radial (m)", fontsize=7)
    ax.set_ylabel("y along-track (m)", fontsize=7)
    ax.set_zlabel("z (m)", fontsize=7)
    ax.tick_params(labelsize=6)
    ax.view_init(elev=20, azim=-60)


def plot_snapshots(traj: Trajectory, path: str | Path, times_s=None, title: str | None = None) -> Path:
    """Write a grid of 3-D views at ``times_s`` (default: 8 instants over the run) to ``path``."""
    if times_s is None:
        times_s = np.linspace(traj.t[0], traj.t[-1], 8)
    idx = [int(np.argmin(np.abs(traj.t - t))) for t in times_s]
    span = 2.2 * max(1.0, float(np.linalg.norm(traj.target_vertices, axis=1).max(initial=1.0)))
    cols = 4
    rows = int(np.ceil(len(idx) / cols))
    fig = plt.figure(figsize=(3.2 * cols, 3.2 * rows))
    for n, k in enumerate(idx):
        _draw(fig.add_subplot(rows, cols, n + 1, projection="3d"), traj, k, span)
    fig.suptitle(title or traj.problem.get("name", ""), fontsize=11)
    fig.tight_layout()
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def plot_energy(traj: Trajectory, path: str | Path) -> Path:
    """Energy audit over time: mechanical energy, dissipation by mechanism, residual; and loads."""
    e = traj.energy
    fig, (a1, a2) = plt.subplots(2, 1, figsize=(8, 6), sharex=True)
    a1.plot(traj.t, traj.total_energy(), label="mechanical (kinetic + elastic + contact + grip)", color="k")
    for k in ("dissipated_tether", "dissipated_contact", "dissipated_friction", "dissipated_grip",
              "dissipated_clutch", "dissipated_reel", "work_reel"):
        if k in e and np.any(e[k]):
            a1.plot(traj.t, e[k], label=k.replace("_", " "))
    a1.plot(traj.t, traj.energy_residual(), label="audit residual", color="r", ls="--")
    a1.set_ylabel("J")
    a1.legend(fontsize=7)
    a1.set_title("energy audit")
    a2.plot(traj.t, traj.peak_tension, label="peak tether tension")
    a2.plot(traj.t, traj.peak_contact_force, label="peak contact force")
    a2.axhline(traj.breaking_load_n, color="r", ls=":", label="breaking load")
    a2.set_yscale("symlog", linthresh=1.0)
    a2.set_ylabel("N")
    a2.set_xlabel("t (s)")
    a2.legend(fontsize=7)
    fig.tight_layout()
    path = Path(path)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def plot_reels(traj: Trajectory, path: str | Path) -> Path:
    """Each robot's arm length, reel tension and grip over time (runs with reels)."""
    fig, (a1, a2, a3) = plt.subplots(3, 1, figsize=(8, 7), sharex=True)
    for r in range(traj.arm_length.shape[1]):
        a1.plot(traj.t, traj.arm_length[:, r], label=f"robot {r}")
        a2.plot(traj.t, traj.reel_tension[:, r])
        a3.plot(traj.t, traj.grip[:, r] + 0.03 * r)
    a1.set_ylabel("arm length (m)")
    a1.legend(fontsize=7)
    a2.set_ylabel("reel tension (N)")
    a3.set_ylabel("gripping")
    a3.set_xlabel("t (s)")
    a1.set_title("reels")
    fig.tight_layout()
    path = Path(path)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path
