"""An animation of a trajectory as a video file (matplotlib frames, encoded by imageio-ffmpeg's ffmpeg).

The same scene as the interactive page (:mod:`tetheropt.viz.viewer`): a view that follows the
target (origin at its centre of mass, LVLH axes fixed so the whole net stays in view), the target's
polyhedron in its attitude, the tether coloured by tension, free robots as green circles and
gripping robots as magenta squares.
"""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from matplotlib.colors import LinearSegmentedColormap, Normalize  # noqa: E402
from mpl_toolkits.mplot3d.art3d import Line3DCollection, Poly3DCollection  # noqa: E402

from ..sim.trajectory import Trajectory  # noqa: E402
from . import scene as S  # noqa: E402
from .viewer import DEFAULT_FRAMES  # noqa: E402

TENSION_CMAP = LinearSegmentedColormap.from_list("tension", list(S.TENSION_COLORS))


def write_video(traj: Trajectory, path, frames: int | None = DEFAULT_FRAMES, fps: float = 20.0,
                size: tuple[int, int] = (960, 720), title: str | None = None, elev: float = 22.0,
                azim: float = -50.0, progress=None) -> Path:
    """Render ``frames`` samples of ``traj`` (spread evenly over the run, first and last included;
    None: all) as an H.264 video at ``fps`` frames per second, ``size`` pixels (multiples of 16),
    to ``path`` (``.mp4``). ``progress``: optional callable ``(done, total)``."""
    import imageio_ffmpeg

    w, h = (int(size[0]), int(size[1]))
    if w % 16 or h % 16:
        raise ValueError(f"video size must be multiples of 16 pixels (got {w}x{h})")
    idx = S.sample_indices(len(traj.t), frames)
    L = S.half_width(traj, idx)
    norm = Normalize(0.0, S.tension_range(traj, idx))
    name = title or traj.problem.get("name", "trajectory")

    dpi = 100
    fig = plt.figure(figsize=(w / dpi, h / dpi), dpi=dpi)
    ax = fig.add_axes((0.0, 0.02, 0.86, 0.88), projection="3d")
    cax = fig.add_axes((0.87, 0.2, 0.02, 0.55))
    fig.colorbar(plt.cm.ScalarMappable(norm=norm, cmap=TENSION_CMAP), cax=cax).set_label("tether tension (N)")
    for set_lim in (ax.set_xlim, ax.set_ylim, ax.set_zlim):
        set_lim(-L, L)
    ax.set_box_aspect((1, 1, 1))
    for label, axis in zip(S.AXIS_TITLES, (ax.xaxis, ax.yaxis, ax.zaxis)):
        axis.set_label_text(label, fontsize=9)
        axis.set_major_locator(matplotlib.ticker.MaxNLocator(5))
    ax.tick_params(labelsize=8)
    ax.view_init(elev=elev, azim=azim)

    body = Poly3DCollection([], facecolor=S.TARGET_FACE, edgecolor=S.TARGET_EDGE, alpha=0.5, lw=0.8)
    ax.add_collection3d(body, autolim=False)
    tether = Line3DCollection([], cmap=TENSION_CMAP, norm=norm, lw=1.6)
    ax.add_collection3d(tether, autolim=False)
    (free,) = ax.plot([], [], [], "o", color=S.ROBOT_FREE, ms=6, ls="", label="robot, free")
    (grip,) = ax.plot([], [], [], "s", color=S.ROBOT_GRIP, ms=7, ls="", label="robot, gripping")
    ax.legend(loc="upper left", fontsize=8, frameon=False)
    fig.text(0.02, 0.965, f"{name} ({traj.status})", fontsize=12, va="top")
    caption = fig.text(0.02, 0.925, "", fontsize=9, va="top", color="#333333")

    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.name}.tmp{path.suffix}")
    writer = imageio_ffmpeg.write_frames(str(tmp), (w, h), fps=fps, codec="libx264", pix_fmt_in="rgb24",
                                         quality=7, macro_block_size=16, ffmpeg_log_level="error")
    writer.send(None)
    try:
        edges = np.asarray(traj.edges, int).reshape(-1, 2)
        for n, k in enumerate(idx):
            sc = S.scene(traj, int(k))
            body.set_verts([sc.vertices[f] for f in traj.target_faces])
            tether.set_segments(np.stack([sc.nodes[edges[:, 0]], sc.nodes[edges[:, 1]]], axis=1))
            tether.set_array(sc.tension)
            fr, gr = sc.robots[~sc.gripping], sc.robots[sc.gripping]
            free.set_data_3d(fr[:, 0], fr[:, 1], fr[:, 2])
            grip.set_data_3d(gr[:, 0], gr[:, 1], gr[:, 2])
            top = S.largest_tension(sc.tension)
            caption.set_text(f"t = {sc.t:.2f} s   {int(sc.gripping.sum())} of {len(sc.gripping)} robots gripping"
                             f"   largest tension {top:.3g} N")
            fig.canvas.draw()
            rgba = np.asarray(fig.canvas.buffer_rgba())
            writer.send(np.ascontiguousarray(rgba[:h, :w, :3]).tobytes())
            if progress is not None:
                progress(n + 1, len(idx))
    finally:
        writer.close()
        plt.close(fig)
    tmp.replace(path)
    return path
