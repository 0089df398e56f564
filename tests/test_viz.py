"""Pictures of a trajectory: the interactive 3-D page, the video, the snapshots and ``tetheropt show``.

The trajectory is made here, not simulated: a tumbling box (unequal edges, so that a wrong
rotation shows), drifting in LVLH, caught by a 3 × 3 net whose corner robots grip one after the
other, every element with its own tension. Expected values come from that construction and from
scipy's rotations, not from the drawing code.
"""

from __future__ import annotations

import base64
import json
import re
import shutil
import subprocess

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from tetheropt.cli import main
from tetheropt.geometry import box
from tetheropt.sim.trajectory import ENERGY_TERMS, Trajectory
from tetheropt.viz import plot_snapshots, write_html, write_video
from tetheropt.viz.snapshots import snapshot_indices

T = 40
AXIS = np.array([1.0, 2.0, 3.0]) / np.sqrt(14.0)
RATE = 1.3  # rad/s about AXIS
GRID = 3
ROBOTS = np.array([0, 2, 6, 8])


def _edges() -> np.ndarray:
    e = []
    for r in range(GRID):
        for c in range(GRID):
            n = r * GRID + c
            if c + 1 < GRID:
                e.append((n, n + 1))
            if r + 1 < GRID:
                e.append((n, n + GRID))
    return np.array(e)


def synthetic() -> Trajectory:
    t = np.linspace(0.0, 2.0, T)
    body = box([1.2, 0.7, 0.4])
    half = 0.5 * RATE * t
    quat = np.column_stack([np.cos(half), np.sin(half)[:, None] * AXIS])  # scalar first
    target = np.column_stack([0.1 * t, 0.3 * t, -0.05 * t])
    u = np.linspace(-1.5, 1.5, GRID)
    gx, gz = np.meshgrid(u, u)
    flat = np.column_stack([gx.ravel(), np.zeros(GRID * GRID), gz.ravel()])
    shrink = 1.0 - 0.3 * t / t[-1]
    nodes = (target[:, None, :] + flat[None] * shrink[:, None, None]
             + np.array([0.0, 1.0, 0.0]) * (2.5 - 2.0 * t)[:, None, None]
             + 0.05 * np.sin(3 * t)[:, None, None] * np.arange(GRID * GRID)[None, :, None] / 8)
    edges = _edges()
    tension = 40.0 * (1 + np.sin(2.0 * t[:, None] + np.arange(len(edges))[None, :])) ** 2
    grip = (t[:, None] > 0.6 + 0.3 * np.arange(len(ROBOTS))[None, :]).astype(np.int8)
    z = np.zeros(T)
    return Trajectory(
        t=t, node_pos=nodes, node_vel=np.zeros_like(nodes), rest_length=np.ones((T, len(edges))),
        tension=tension, thrust=np.zeros((T, len(ROBOTS), 3)), grip=grip, peak_tension=tension.max(1),
        target_pos=target, target_vel=np.tile([0.1, 0.3, -0.05], (T, 1)), target_quat=quat,
        target_omega=np.tile(RATE * AXIS, (T, 1)), contact_force=np.zeros((T, 3)), contact_torque=np.zeros((T, 3)),
        contact_count=z.copy(), peak_contact_force=z.copy(), peak_penetration=z.copy(),
        energy={k: z.copy() for k in ENERGY_TERMS}, node_mass=np.ones(GRID * GRID), edges=edges,
        robot_nodes=ROBOTS, target_vertices=body.vertices, target_faces=[np.asarray(f) for f in body.faces],
        problem={"name": "synthetic-capture"}, dt_s=1e-4, breaking_load_n=1000.0)


@pytest.fixture(scope="module")
def traj() -> Trajectory:
    return synthetic()


@pytest.fixture(scope="module")
def page(traj, tmp_path_factory):
    path = tmp_path_factory.mktemp("page") / "view.html"
    write_html(traj, path, frames=FRAMES)
    return path


FRAMES = 13


def _decode(v):
    """A plotly JSON array: a list, or a typed array ``{"dtype", "bdata"}`` (base64)."""
    if isinstance(v, dict):
        return np.frombuffer(base64.b64decode(v["bdata"]), dtype=np.dtype(v["dtype"]))
    return np.array([np.nan if x is None else x for x in v], float)


def _frames(html: str) -> list[dict]:
    """The frames the page hands to ``Plotly.addFrames``, read back from the file."""
    m = re.search(r"Plotly\.addFrames\(\s*['\"][^'\"]+['\"]\s*,\s*", html)
    assert m, "no Plotly.addFrames call in the page"
    frames, _ = json.JSONDecoder().raw_decode(html, m.end())
    return frames


def _plot_data(html: str) -> tuple[list, dict]:
    m = re.search(r"Plotly\.newPlot\(\s*['\"][^'\"]+['\"]\s*,\s*", html)
    dec = json.JSONDecoder()
    data, end = dec.raw_decode(html, m.end())
    layout, _ = dec.raw_decode(html, re.match(r"\s*,\s*", html[end:]).end() + end)
    return data, layout


def _samples(n: int, k: int) -> np.ndarray:
    return np.rint(np.linspace(0, n - 1, k)).astype(int)


def _xyz(trace) -> np.ndarray:
    return np.column_stack([_decode(trace[c]) for c in "xyz"]).astype(float)


def test_page_embeds_plotly_and_has_one_frame_per_sample(page, traj):
    """One self-contained file: plotly.js inside (no script loaded from anywhere), a frame per
    requested sample at the evenly spread sample times, a slider step per frame, play and pause."""
    html = page.read_text()
    assert re.search(r"plotly\.js v\d+\.\d+\.\d+", html) and len(html) > 3_000_000
    assert not re.search(r"<script[^>]+src=", html)
    frames = _frames(html)
    assert [f["name"] for f in frames] == [f"f{n:04d}" for n in range(FRAMES)]
    _, layout = _plot_data(html)
    steps = layout["sliders"][0]["steps"]
    assert [s["args"][0] for s in steps] == [[f["name"]] for f in frames]
    assert [float(s["label"]) for s in steps] == pytest.approx(traj.t[_samples(T, FRAMES)], abs=0.006)
    labels = [b["label"] for b in layout["updatemenus"][0]["buttons"]]
    assert any("play" in x for x in labels) and any("pause" in x for x in labels)


def test_target_mesh_is_the_polyhedron_in_its_attitude_about_its_centre(page, traj):
    """The mesh's vertices in each frame are the body's vertices turned by the attitude at that
    sample (scipy's rotation of the scalar-first quaternion), about the target's centre."""
    html = page.read_text()
    data, _ = _plot_data(html)
    body = box([1.2, 0.7, 0.4])
    tri = np.column_stack([_decode(data[0][c]) for c in "ijk"]).astype(int)
    assert tri.shape == (12, 3)  # a box: 6 quadrilaterals, 2 triangles each
    area = sum(np.linalg.norm(np.cross(body.vertices[b] - body.vertices[a], body.vertices[c] - body.vertices[a]))
               for a, b, c in tri) / 2
    assert area == pytest.approx(2 * (1.2 * 0.7 + 1.2 * 0.4 + 0.7 * 0.4))
    for frame, k in zip(_frames(html), _samples(T, FRAMES)):
        q = traj.target_quat[k]
        expect = Rotation.from_quat([q[1], q[2], q[3], q[0]]).apply(np.array(body.vertices))
        assert np.abs(_xyz(frame["data"][0]) - expect).max() < 1e-3
        angle = RATE * traj.t[k]
        assert Rotation.from_quat([q[1], q[2], q[3], q[0]]).magnitude() == pytest.approx(angle)


def test_tether_segments_and_colours_are_the_elements_and_their_tensions(page, traj):
    """The tether trace holds every element as a segment between its nodes (relative to the target's
    centre) with both ends coloured by the element's tension; the colour scale runs from 0 to the
    largest tension shown; robots are split by grip state."""
    html = page.read_text()
    data, _ = _plot_data(html)
    idx = _samples(T, FRAMES)
    line = data[2]["line"]
    assert line["cmin"] == 0 and line["cmax"] == pytest.approx(traj.tension[idx].max())
    edges = _edges()
    for frame, k in zip(_frames(html), idx):
        seg = _xyz(frame["data"][2]).reshape(len(edges), 3, 3)
        rel = traj.node_pos[k] - traj.target_pos[k]
        assert np.abs(seg[:, 0] - rel[edges[:, 0]]).max() < 1e-3
        assert np.abs(seg[:, 1] - rel[edges[:, 1]]).max() < 1e-3
        assert np.isnan(seg[:, 2]).all()  # a gap between elements
        colour = _decode(frame["data"][2]["line"]["color"]).reshape(len(edges), 3)
        assert np.abs(colour - traj.tension[k][:, None]).max() <= 0.005 + 1e-9
        free, held = (x[~np.isnan(x).any(axis=1)] for x in (_xyz(frame["data"][3]), _xyz(frame["data"][4])))
        gripping = traj.grip[k].astype(bool)
        assert len(held) == gripping.sum() and len(free) == (~gripping).sum()
        assert np.abs(held - rel[ROBOTS[gripping]]).max(initial=0) < 1e-3
    assert data[3]["marker"]["symbol"] != data[4]["marker"]["symbol"]
    assert data[3]["marker"]["color"] != data[4]["marker"]["color"]


def test_view_holds_the_whole_net_about_the_target(page, traj):
    """Fixed, equal axes about the target's centre hold every node at every frame."""
    _, layout = _plot_data(page.read_text())
    scene = layout["scene"]
    lo, hi = scene["xaxis"]["range"]
    assert lo == -hi and all(scene[a]["range"] == [lo, hi] for a in ("yaxis", "zaxis"))
    assert scene["aspectmode"] == "cube"
    rel = traj.node_pos - traj.target_pos[:, None, :]
    assert np.abs(rel).max() <= hi < 1.5 * np.abs(rel).max()


def test_video_has_the_requested_frames_and_size(traj, tmp_path):
    """The mp4 read back has the requested frame count, rate and size, and the picture moves."""
    import imageio_ffmpeg

    path = write_video(traj, tmp_path / "capture.mp4", frames=12, fps=6, size=(320, 240))
    n, secs = imageio_ffmpeg.count_frames_and_secs(str(path))
    assert (n, secs) == (12, pytest.approx(2.0))
    reader = imageio_ffmpeg.read_frames(str(path))
    meta = next(reader)
    assert tuple(meta["size"]) == (320, 240) and meta["fps"] == pytest.approx(6)
    images = [np.frombuffer(f, np.uint8).reshape(240, 320, 3) for f in reader]
    assert len(images) == 12
    assert np.abs(images[0].astype(int) - images[-1].astype(int)).mean() > 0.5
    assert (images[0] < 200).any(axis=2).mean() > 0.01  # something drawn on the white page


def test_snapshots_are_at_most_six_panels_each_holding_the_net(traj, tmp_path):
    """Nine requested instants become six panels (first and last kept), and the picture is written."""
    times = np.linspace(0, 2, 9)
    idx = snapshot_indices(traj, times)
    assert len(idx) == 6 and idx[0] == 0 and idx[-1] == T - 1
    path = plot_snapshots(traj, tmp_path / "snapshots.png", times_s=times)
    assert path.stat().st_size > 20_000


def test_show_writes_page_and_video(traj, tmp_path, capsys):
    """`tetheropt show trajectory.h5 --html --video --frames --fps` writes both; bad --frames is refused."""
    h5 = traj.save(tmp_path / "trajectory.h5")
    html, mp4 = tmp_path / "view.html", tmp_path / "capture.mp4"
    assert main(["show", str(h5), "--html", str(html), "--video", str(mp4), "--frames", "5", "--fps", "5"]) == 0
    out = capsys.readouterr().out
    assert "synthetic-capture" in out and str(html) in out and "5 frames at 5 fps" in out
    assert len(_frames(html.read_text())) == 5
    import imageio_ffmpeg

    assert imageio_ffmpeg.count_frames_and_secs(str(mp4))[0] == 5
    with pytest.raises(SystemExit):
        main(["show", str(h5), "--html", str(html), "--frames", "0"])


CHROMIUM_NOTES = ("willReadFrequently", "GL Driver Message")  # the browser's performance notes, not errors


def test_page_draws_the_scene_in_headless_chromium(page, tmp_path):
    """Headless Chromium opens the page from file:// with no console error and draws the scene:
    robots (free green, gripping magenta) and the target's edges inside the plot, away from the
    legend and the colour bar."""
    exe = next((p for p in map(shutil.which, ("chromium", "chromium-browser", "google-chrome")) if p), None)
    if exe is None:
        pytest.skip("chromium is not installed (.ci/run installs it with apt-get)")
    shot = tmp_path / "shot.png"
    res = subprocess.run([exe, "--headless", "--no-sandbox", "--enable-unsafe-swiftshader", "--use-angle=swiftshader",
                          "--no-first-run", "--disable-background-networking", "--disable-component-update",
                          f"--user-data-dir={tmp_path / 'profile'}", "--window-size=1200,800",
                          "--virtual-time-budget=8000", "--enable-logging=stderr", "--v=0", f"--screenshot={shot}",
                          page.resolve().as_uri()], capture_output=True, text=True, timeout=180)
    assert res.returncode == 0 and shot.exists(), res.stderr[-2000:]
    console = [x for x in res.stderr.splitlines() if ":CONSOLE" in x and not any(n in x for n in CHROMIUM_NOTES)]
    assert console == [], console
    import matplotlib.image

    img = (matplotlib.image.imread(shot)[..., :3] * 255).astype(int)
    h, w, _ = img.shape
    scene = img[int(0.12 * h):int(0.85 * h), int(0.15 * w):int(0.85 * w)]

    def near(hex_colour: str, tol: int = 40) -> int:
        rgb = np.array([int(hex_colour[i:i + 2], 16) for i in (1, 3, 5)])
        return int((np.abs(scene - rgb).max(axis=2) < tol).sum())

    from tetheropt.viz import scene as S

    assert near(S.ROBOT_FREE) > 30, "no free robot drawn"
    assert near(S.TARGET_EDGE, 30) > 100, "no target edges drawn"
    assert near(S.TENSION_COLORS[-1][1], 50) > 20, "no element drawn in the colour of the largest tension"


def test_a_single_sample_without_tether_elements_is_drawn(traj, tmp_path):
    """A run stopped after its first sample, with no tether elements: one frame, nothing fails."""
    import dataclasses

    bare = dataclasses.replace(traj, edges=np.zeros((0, 2), int), tension=np.zeros((T, 0)),
                               rest_length=np.zeros((T, 0))).truncated(1)
    html = write_html(bare, tmp_path / "view.html").read_text()
    assert len(_frames(html)) == 1
    import imageio_ffmpeg

    video = write_video(bare, tmp_path / "one.mp4", size=(320, 240))
    assert imageio_ffmpeg.count_frames_and_secs(str(video))[0] == 1
    assert plot_snapshots(bare, tmp_path / "one.png").exists()
