"""An interactive 3-D page of a trajectory: one self-contained HTML file (plotly, embedded plotly.js).

The page plays the capture (play, pause, a time slider) in a view that follows the target: the
origin is the target's centre of mass, axes are LVLH and fixed so that the whole net stays in view
over the run. The target is drawn as its polyhedron in its attitude, the tether element by element
coloured by its tension, the robots as markers: green circles when free, magenta squares while
their gripper holds.

Traces (in this order, each frame updates all of them): target faces (Mesh3d), target edges,
tether, free robots, gripping robots (a single NaN point when there is none, which keeps the
legend entry).
"""

from __future__ import annotations

import html as _html
from pathlib import Path

import numpy as np

from ..sim.trajectory import Trajectory
from . import scene as S

DEFAULT_FRAMES = 200
TRACE_NAMES = ("target", "target edges", "tether", "robot, free", "robot, gripping")


def _f32(a, decimals: int) -> np.ndarray:
    return np.round(np.asarray(a, float), decimals).astype(np.float32)


def _frame_data(traj: Trajectory, k: int, decimals: int, go) -> list:
    sc = S.scene(traj, k)
    outline = S.face_outline(sc.vertices, traj.target_faces)
    seg = S.segments(sc.nodes, traj.edges)
    color = np.repeat(np.round(sc.tension, 2), 3).tolist()
    hidden = np.full((1, 3), np.nan)  # an empty trace would drop its legend entry
    free, grip = (sc.robots[m] if m.any() else hidden for m in (~sc.gripping, sc.gripping))
    return [
        go.Mesh3d(x=_f32(sc.vertices[:, 0], decimals), y=_f32(sc.vertices[:, 1], decimals),
                  z=_f32(sc.vertices[:, 2], decimals)),
        go.Scatter3d(x=_f32(outline[:, 0], decimals), y=_f32(outline[:, 1], decimals),
                     z=_f32(outline[:, 2], decimals)),
        go.Scatter3d(x=_f32(seg[:, 0], decimals), y=_f32(seg[:, 1], decimals), z=_f32(seg[:, 2], decimals),
                     line=dict(color=color)),
        go.Scatter3d(x=_f32(free[:, 0], decimals), y=_f32(free[:, 1], decimals), z=_f32(free[:, 2], decimals)),
        go.Scatter3d(x=_f32(grip[:, 0], decimals), y=_f32(grip[:, 1], decimals), z=_f32(grip[:, 2], decimals)),
    ]


def _caption(traj: Trajectory, k: int) -> str:
    n_grip = int(S.grip_state(traj, k).sum())
    top = S.largest_tension(traj.tension[k])
    return (f"t = {traj.t[k]:.2f} s · {n_grip} of {len(traj.robot_nodes)} robots gripping"
            f" · largest tension {top:.3g} N")


def figure(traj: Trajectory, frames: int | None = DEFAULT_FRAMES, decimals: int = 3, title: str | None = None,
           frame_ms: int = 50):
    """The plotly figure of :func:`write_html`: ``frames`` samples spread evenly over the run (all
    when None), coordinates rounded to ``decimals`` (metres), ``frame_ms`` per frame when playing."""
    import plotly.graph_objects as go

    idx = S.sample_indices(len(traj.t), frames)
    L = S.half_width(traj, idx)
    top = S.tension_range(traj, idx)
    tri = S.triangles(traj.target_faces)
    name = title or traj.problem.get("name", "trajectory")
    head = f"{name} ({traj.status})"

    first = _frame_data(traj, int(idx[0]), decimals, go)
    mesh, edges, tether, free, grip = first
    mesh.update(i=tri[:, 0], j=tri[:, 1], k=tri[:, 2], color=S.TARGET_FACE, opacity=0.55, flatshading=True,
                name=TRACE_NAMES[0], showlegend=True, hoverinfo="skip",
                lighting=dict(ambient=0.6, diffuse=0.6, specular=0.1))
    edges.update(mode="lines", line=dict(color=S.TARGET_EDGE, width=3), name=TRACE_NAMES[1], hoverinfo="skip",
                 showlegend=False)
    scale = [[v, c] for v, c in S.TENSION_COLORS]
    tether.update(mode="lines", name=TRACE_NAMES[2], connectgaps=False, hoverinfo="skip", showlegend=False,
                  line=dict(width=4, colorscale=scale, cmin=0.0, cmax=top, showscale=True,
                            colorbar=dict(title=dict(text="tether<br>tension (N)"), len=0.6, thickness=14, x=1.0)))
    free.update(mode="markers", name=TRACE_NAMES[3], hoverinfo="skip",
                marker=dict(size=7, color=S.ROBOT_FREE, symbol="circle"))
    grip.update(mode="markers", name=TRACE_NAMES[4], hoverinfo="skip",
                marker=dict(size=8, color=S.ROBOT_GRIP, symbol="square"))

    fr, steps = [], []
    for n, k in enumerate(idx):
        fname = f"f{n:04d}"
        data = _frame_data(traj, int(k), decimals, go)
        fr.append(go.Frame(name=fname, data=data, traces=list(range(len(TRACE_NAMES))),
                           layout=dict(title=dict(text=f"{_html.escape(head)}<br><sub>{_caption(traj, int(k))}</sub>"))))
        steps.append(dict(method="animate", label=f"{traj.t[k]:.2f}",
                          args=[[fname], dict(mode="immediate", frame=dict(duration=0, redraw=True),
                                              transition=dict(duration=0))]))
    axis = dict(range=[-L, L], autorange=False, nticks=7, zeroline=False, showspikes=False, backgroundcolor="#f4f6f8",
                gridcolor="#d5dbe1", showbackground=True)
    play = dict(label="▶ play", method="animate",
                args=[None, dict(frame=dict(duration=frame_ms, redraw=True), transition=dict(duration=0),
                                 fromcurrent=True, mode="immediate")])
    pause = dict(label="❚❚ pause", method="animate",
                 args=[[None], dict(frame=dict(duration=0, redraw=False), transition=dict(duration=0),
                                    mode="immediate")])
    layout = go.Layout(
        template="none", height=760, margin=dict(l=0, r=0, t=70, b=0),
        title=dict(text=f"{_html.escape(head)}<br><sub>{_caption(traj, int(idx[0]))}</sub>", x=0.02),
        legend=dict(x=0.01, y=0.92, bgcolor="rgba(255,255,255,0.7)"),
        scene=dict(xaxis=dict(axis, title=dict(text=S.AXIS_TITLES[0])),
                   yaxis=dict(axis, title=dict(text=S.AXIS_TITLES[1])),
                   zaxis=dict(axis, title=dict(text=S.AXIS_TITLES[2])),
                   aspectmode="cube", camera=dict(eye=dict(x=1.5, y=-1.5, z=0.9), up=dict(x=0, y=0, z=1))),
        updatemenus=[dict(type="buttons", direction="left", x=0.02, y=0.0, xanchor="left", yanchor="top",
                          pad=dict(t=8, r=8), showactive=False, buttons=[play, pause])],
        sliders=[dict(active=0, x=0.2, y=0.0, len=0.78, xanchor="left", yanchor="top", pad=dict(t=8),
                      currentvalue=dict(prefix="t = ", suffix=" s", visible=True), steps=steps,
                      ticklen=0, minorticklen=0, font=dict(color="rgba(0,0,0,0)"),
                      transition=dict(duration=0))],
        uirevision="view")
    return go.Figure(data=first, layout=layout, frames=fr)


def write_html(traj: Trajectory, path, frames: int | None = DEFAULT_FRAMES, decimals: int = 3,
               title: str | None = None, frame_ms: int = 50, plotlyjs: bool | str = True) -> Path:
    """Write the interactive page of ``traj`` to ``path``; it opens offline.

    ``frames``: samples shown (spread evenly, first and last included; None: all);
    ``decimals``: rounding of the coordinates (m); ``frame_ms``: time per frame when playing;
    ``plotlyjs``: True embeds plotly.js (one self-contained file, about 4.8 MB of it), ``"directory"``
    loads it from ``plotly.min.js`` written once beside the page (pages that share a folder)."""
    if plotlyjs not in (True, "directory"):
        raise ValueError(f"plotlyjs must be True or 'directory' (got {plotlyjs!r})")
    fig = figure(traj, frames=frames, decimals=decimals, title=title, frame_ms=frame_ms)
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.name}.tmp")
    fig.write_html(tmp, include_plotlyjs=plotlyjs, full_html=True, auto_play=False,
                   config=dict(displaylogo=False, responsive=True))
    tmp.replace(path)
    return path
