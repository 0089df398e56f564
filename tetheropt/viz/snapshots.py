"""3-D snapshots of a capture (paper Figs. 3-4) and the energy audit over time (matplotlib, Agg)."""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from matplotlib.colors import Normalize  # noqa: E402
from matplotlib.lines import Line2D  # noqa: E402
from matplotlib.patches import Patch  # noqa: E402
from matplotlib.ticker import FormatStrFormatter, MultipleLocator  # noqa: E402
from mpl_toolkits.mplot3d.art3d import Line3DCollection, Poly3DCollection  # noqa: E402

from ..sim.trajectory import Trajectory  # noqa: E402
from . import scene as S  # noqa: E402
from .video import TENSION_CMAP  # noqa: E402

MAX_PANELS = 6


def _panel(ax, traj: Trajectory, k: int, norm: Normalize) -> None:
    """One 3-D view at sample ``k``: centred on the target, the whole net in view, equal aspect."""
    sc = S.scene(traj, k)
    L = S.half_width(traj, k, margin=1.12)
    if sc.vertices.size and traj.target_faces:
        ax.add_collection3d(Poly3DCollection([sc.vertices[f] for f in traj.target_faces], facecolor=S.TARGET_FACE,
                                             edgecolor=S.TARGET_EDGE, alpha=0.45, lw=0.7), autolim=False)
    e = np.asarray(traj.edges, int).reshape(-1, 2)
    if e.size:
        lines = Line3DCollection(np.stack([sc.nodes[e[:, 0]], sc.nodes[e[:, 1]]], axis=1), cmap=TENSION_CMAP,
                                 norm=norm, lw=1.3)
        lines.set_array(sc.tension)
        ax.add_collection3d(lines, autolim=False)
    for mask, marker, color, size in ((~sc.gripping, "o", S.ROBOT_FREE, 26), (sc.gripping, "s", S.ROBOT_GRIP, 34)):
        if mask.any():
            ax.scatter(*sc.robots[mask].T, color=color, marker=marker, s=size, depthshade=False)
    for set_lim in (ax.set_xlim, ax.set_ylim, ax.set_zlim):
        set_lim(-L, L)
    ax.set_box_aspect((1, 1, 1))
    step = _tick_step(L)
    for axis, label in zip((ax.xaxis, ax.yaxis, ax.zaxis), ("x (m)", "y (m)", "z (m)")):
        axis.set_major_locator(MultipleLocator(step))
        axis.set_major_formatter(FormatStrFormatter("%g"))
        axis.set_label_text(label, fontsize=8)
        axis.labelpad = -2
    ax.tick_params(labelsize=7, pad=-2)
    ax.view_init(elev=20, azim=-55)
    n_grip = int(sc.gripping.sum())
    grips = f", {n_grip} gripping" if n_grip else ""
    ax.set_title(f"t = {sc.t:.2f} s{grips}", fontsize=10, pad=0)


def _tick_step(half: float) -> float:
    """A round tick step that gives two or three ticks each side of the centre."""
    raw = half / 2.0
    mag = 10 ** np.floor(np.log10(raw))
    for m in (1, 2, 2.5, 5, 10):
        if m * mag >= raw:
            return float(m * mag)
    return float(10 * mag)


def snapshot_indices(traj: Trajectory, times_s=None, max_panels: int = MAX_PANELS) -> list[int]:
    """The samples drawn: the nearest to each of ``times_s`` (default: evenly over the run), at most
    ``max_panels`` of them (spread evenly over the given times, first and last kept)."""
    if times_s is None:
        times_s = np.linspace(traj.t[0], traj.t[-1], max_panels)
    times = np.asarray(sorted(times_s), float)
    if len(times) > max_panels:
        times = times[S.sample_indices(len(times), max_panels)]
    idx = [int(np.argmin(np.abs(traj.t - t))) for t in times]
    return list(dict.fromkeys(idx))


def plot_snapshots(traj: Trajectory, path: str | Path, times_s=None, title: str | None = None,
                   max_panels: int = MAX_PANELS) -> Path:
    """Write 3-D views of ``traj`` at ``times_s`` (default: evenly over the run; at most
    ``max_panels``, 2 or 3 per row) to ``path``. Each view is centred on the target at that
    instant (LVLH axes, metres from its centre of mass) and sized to hold the whole net; the tether
    is coloured by tension, robots are green circles (free) or magenta squares (gripping)."""
    idx = snapshot_indices(traj, times_s, max_panels)
    norm = Normalize(0.0, S.tension_range(traj, idx))
    n = len(idx)
    cols = n if n <= 3 else (2 if n == 4 else 3)
    rows = int(np.ceil(n / cols))
    fig = plt.figure(figsize=(4.6 * cols + 1.0, 4.5 * rows + 0.7))
    gs = fig.add_gridspec(rows, cols, left=0.0, right=0.9, bottom=0.02, top=1 - 0.75 / (4.5 * rows + 0.7),
                          wspace=0.02, hspace=0.08)
    for m, k in enumerate(idx):
        _panel(fig.add_subplot(gs[m // cols, m % cols], projection="3d"), traj, k, norm)
    cax = fig.add_axes((0.915, 0.3, 0.014, 0.4))
    fig.colorbar(plt.cm.ScalarMappable(norm=norm, cmap=TENSION_CMAP), cax=cax).set_label("tether tension (N)")
    handles = [Line2D([], [], marker="o", ls="", color=S.ROBOT_FREE, label="robot, free"),
               Line2D([], [], marker="s", ls="", color=S.ROBOT_GRIP, label="robot, gripping"),
               Patch(facecolor=S.TARGET_FACE, edgecolor=S.TARGET_EDGE, label="target")]
    fig.legend(handles=handles, loc="upper right", fontsize=8, frameon=False, ncols=3)
    height = 4.5 * rows + 0.7
    fig.text(0.02, 1 - 0.12 / height, title or traj.problem.get("name", ""), fontsize=12, va="top")
    fig.text(0.02, 1 - 0.42 / height, "each view: LVLH axes (x radial, y along-track, z cross-track) in metres"
             " from the target's centre, sized to hold the whole net", fontsize=8, color="#555555", va="top")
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
    if traj.peak_robot_contact_force.size:  # the contact force by body: a robot's landing, the tether's
        a2.plot(traj.t, traj.peak_robot_contact_force, label="peak contact force, robots")
        a2.plot(traj.t, traj.peak_tether_contact_force, label="peak contact force, tether")
    else:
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
