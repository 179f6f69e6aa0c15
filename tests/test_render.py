"""Rendering: MuJoCo's camera against the analytic camera row, top views, animations.

Skips (with the reason) only when no OpenGL backend can create a context; importing
mujoco through mjxswarm._gl picks OSMesa or EGL when MUJOCO_GL is unset and one is installed.
"""
from __future__ import annotations

from types import SimpleNamespace

import jax
import numpy as np
import pytest

import mjxswarm
from mjxswarm import Config, Params, presets, render, sensing

C = Config()


@pytest.fixture(scope="module")
def gl():
    try:
        from mjxswarm import _gl
        mujoco = _gl.import_mujoco()     # picks OSMesa or EGL when MUJOCO_GL is unset
        m = mujoco.MjModel.from_xml_string("<mujoco><worldbody/></mujoco>")
        mujoco.Renderer(m, 8, 8).close()
    except Exception as e:  # any failure to load or start OpenGL
        pytest.skip(f"no OpenGL backend for mujoco.Renderer (set MUJOCO_GL=egl or "
                    f"osmesa; Debian: apt-get install libosmesa6): {type(e).__name__}: {e}")


def _scene(rng, config=C, clustered=False):
    """Random non-overlapping robots (uniform headings) and uniform events; clustered
    scenes pack everything into a 0.6 m square so robots often occlude events."""
    half = config.arena_size / 2
    box = 0.3 if clustered else half
    centre = rng.uniform(-(half - box), half - box, 2) if clustered else np.zeros(2)
    lo = centre - (box - config.robot_radius)
    hi = centre + (box - config.robot_radius)
    xy = []
    while len(xy) < config.n_robots:
        p = rng.uniform(lo, hi)
        if all(np.linalg.norm(p - q) >= 2 * config.robot_radius for q in xy):
            xy.append(p)
    pose = np.concatenate([np.array(xy), rng.uniform(-np.pi, np.pi, (config.n_robots, 1))], 1)
    ev = rng.uniform(centre - (box - config.event_radius), centre + (box - config.event_radius),
                     (config.n_events, 2))
    return SimpleNamespace(pose=pose.astype(np.float32), events_xy=ev.astype(np.float32),
                           events_colour=rng.integers(0, 3, config.n_events).astype(np.int32))


def camera_validation(n_scenes=200, seed=0, config=C):
    """Analytic `camera_row` vs row `camera_row` of `camera_image` (>= 250 rule) over
    n_scenes scenes (half clustered), every robot's view. Returns a dict of figures."""
    rng = np.random.default_rng(seed)
    analytic = jax.jit(lambda p, r, e, k: sensing.camera_row(config, p, r, e, k))
    unoccluded = jax.jit(lambda p, e, k: sensing.camera_row(config, p, p[None, :2], e, k))
    same = total = runs_ok = views = occluded_views = seen_views = 0
    for s in range(n_scenes):
        st = _scene(rng, config, clustered=s % 2 == 1)
        for i in range(config.n_robots):
            a = np.asarray(analytic(st.pose[i], st.pose[:, :2], st.events_xy, st.events_colour))
            b = render.camera_labels(config, st, i)
            same += int(np.sum(a == b))
            total += a.size
            sa = np.asarray(sensing.stimuli(a)[0])
            sb = np.asarray(sensing.stimuli(b)[0])
            runs_ok += bool(np.all(np.abs(sa - sb) <= 1))
            views += 1
            free = np.asarray(unoccluded(st.pose[i], st.events_xy, st.events_colour))
            occluded_views += bool(np.any((free >= 0) & (a < 0)))
            seen_views += bool(np.any(a >= 0))
    return dict(views=views, pixel_agreement=same / total, run_agreement=runs_ok / views,
                occluded_views=occluded_views, views_with_colour=seen_views)


@pytest.mark.slow   # long (issue 15: the default suite within 6 min)
def test_camera_matches_mujoco_renderer(gl):
    """The issue's validation: >= 200 random scenes; labels agree on >= 98 % of pixels and
    every colour's largest run is within 1 px in >= 95 % of views."""
    fig = camera_validation(200)
    print(fig)
    assert fig["views"] == 200 * C.n_robots
    assert fig["pixel_agreement"] >= 0.98, fig
    assert fig["run_agreement"] >= 0.95, fig
    # the scenes exercised what matters: colours in view, and robots hiding events
    assert fig["views_with_colour"] > 0.5 * fig["views"], fig
    assert fig["occluded_views"] > 0.05 * fig["views"], fig


def test_camera_image_sees_event_ahead(gl):
    """An event 0.3 m straight ahead is a centred run of saturated pixels on row 18; the
    robot's own body and the floor are never labelled."""
    st = SimpleNamespace(
        pose=np.array([[0.0, 0.0, 0.5], [0.5, 0.5, 0.0]], np.float32),
        events_xy=np.array([[0.33 * np.cos(0.5), 0.33 * np.sin(0.5)],
                            [-0.7, -0.7]], np.float32),
        events_colour=np.array([2, 0], np.int32))
    c = C.replace(n_robots=2, n_events=2)
    img = render.camera_image(c, st, 0)
    assert img.shape == (39, 52, 3) and img.dtype == np.uint8
    labels = render.pixel_labels(img[c.camera_row])
    blue = np.flatnonzero(labels == 2)
    assert blue.size >= 5 and set(labels.tolist()) <= {-1, 2}
    assert abs(blue.mean() - (c.camera_width - 1) / 2) <= 1.0
    assert np.all(img[c.camera_row, blue, 2] >= 250) and np.all(img[c.camera_row, blue, :2] == 0)
    bottom = render.pixel_labels(img[-1])
    assert np.all(bottom == -1)                      # floor: never a colour
    with pytest.raises(ValueError, match="robot"):
        render.camera_image(c, st, 2)


def test_top_view_and_state_of_mjx_backend(gl):
    c = C.replace(backend="mjx")
    state = mjxswarm.reset(c, Params(), jax.random.PRNGKey(4))
    img = render.top_view(c, state, size=200)
    assert img.shape == (200, 200, 3)
    labels = render.pixel_labels(img)
    for colour in np.unique(np.asarray(state.events_colour)):
        assert np.sum(labels == colour) > 4, f"colour {colour} missing from the top view"
    with pytest.raises(ValueError, match="pose"):
        render.top_view(c.replace(n_robots=4), state)


def test_episode_video_gif(tmp_path):
    """A GIF of a short run: one frame per drawn step, robots and events visible."""
    from PIL import Image
    c = C.replace(horizon_s=3.2)                     # 50 steps
    ro = mjxswarm.rollout(c, presets.get("fig3a").params, mjxswarm.run_key(0, 0, 0))
    path = render.episode_video(c, ro, tmp_path / "run.gif", size=160, every=5)
    with Image.open(path) as im:
        assert im.n_frames == 10 and im.size == (160, 176)
        frame = np.asarray(im.convert("RGB"))
    # events drawn in their colours: some strongly red, green or blue pixels
    strong = (frame.max(-1) > 150) & (frame.min(-1) < 60)
    assert strong.sum() > 20
    with pytest.raises(ValueError, match="suffix"):
        render.episode_video(c, ro.trajectory, tmp_path / "run.avi")


def test_episode_video_mp4(tmp_path, monkeypatch):
    """MP4 goes through ffmpeg: written when it is on PATH, else a ValueError saying so."""
    import shutil
    c = C.replace(horizon_s=3.2)                     # the GIF test's program: 50 steps
    ro = mjxswarm.rollout(c, Params(), mjxswarm.run_key(0, 0, 0))
    if shutil.which("ffmpeg"):
        path = render.episode_video(c, ro, tmp_path / "run.mp4", size=101, every=5)
        assert path.stat().st_size > 1000
    monkeypatch.setattr(render.shutil, "which", lambda name: None)
    with pytest.raises(ValueError, match="ffmpeg"):
        render.episode_video(c, ro, tmp_path / "run2.mp4")


@pytest.mark.parametrize("suffix", [".gif", ".mp4"])
def test_an_interrupted_video_write_leaves_the_earlier_file_as_it_was(tmp_path, monkeypatch,
                                                                     suffix):
    """Ctrl-C while the frames are drawn: the file of that name keeps its old contents and
    no partial or temporary file is left; the next write replaces it whole."""
    import shutil
    if suffix == ".mp4" and not shutil.which("ffmpeg"):
        pytest.skip("ffmpeg not on PATH")
    c = C.replace(horizon_s=3.2)                     # the GIF test's program: 50 steps
    ro = mjxswarm.rollout(c, Params(), mjxswarm.run_key(0, 0, 0))
    path = tmp_path / f"run{suffix}"
    path.write_bytes(b"an earlier video")
    drawn = render._frames

    def interrupted(*a, **k):
        for i, img in enumerate(drawn(*a, **k)):
            if i == 3:
                raise KeyboardInterrupt
            yield img
    monkeypatch.setattr(render, "_frames", interrupted)
    with pytest.raises(KeyboardInterrupt):
        render.episode_video(c, ro, path, size=96, every=5)
    assert path.read_bytes() == b"an earlier video"
    assert [p.name for p in tmp_path.iterdir()] == [path.name]
    monkeypatch.setattr(render, "_frames", drawn)
    render.episode_video(c, ro, path, size=96, every=5)
    assert path.stat().st_size > 1000 and path.read_bytes() != b"an earlier video"
    assert [p.name for p in tmp_path.iterdir()] == [path.name]


def test_render_command_line_writes_an_episode_gif(tmp_path, capsys):
    """`python -m mjxswarm.render PRESET --seconds S -o FILE` (here in-process; 3.2 s of
    the default Config: the program of the GIF test above)."""
    from PIL import Image
    out = tmp_path / "episode.gif"
    assert render.main(["fig9a", "--seconds", "3.2", "-o", str(out), "--size", "160"]) == 0
    assert "fig9a, seed 0, run 0, 3.2 s, 5 robots in a 1.6 m arena" in capsys.readouterr().out
    with Image.open(out) as im:
        assert im.n_frames == 50 and im.size == (160, 176)      # 50 steps of 64 ms
    assert render.main(["fig9a", "--seconds", "3.2", "-o", str(tmp_path / "x.avi")]) == 2
    capsys.readouterr()
    assert render.main(["fig99z"]) == 2      # neither preset nor sweep nor folder: named
    err = capsys.readouterr().err
    assert "fig99z: file not found" in err and "fig3a, fig3b" in err and "scaling" in err


def test_top_view_and_camera_of_a_large_swarm(gl):
    """Issue 17: rendering takes large counts (the MJCF generated for 500 robots and 1000
    events in a 16 m arena): every colour shows in the top view; a robot's camera renders."""
    import math
    n = 500
    c = Config(n_robots=n, n_events=2 * n, arena_size=1.6 * math.sqrt(n / 5), camera_range=1.0)
    rng = np.random.default_rng(0)
    half = c.arena_size / 2 - 0.05
    state = SimpleNamespace(       # robots on a grid 0.7 m apart, events uniform
        pose=np.stack(list(np.meshgrid(np.linspace(-half, half, 25), np.linspace(-half, half, 20)))
                      + [np.zeros((20, 25))], -1).reshape(n, 3).astype(np.float32),
        events_xy=rng.uniform(-half, half, (2 * n, 2)).astype(np.float32),
        events_colour=rng.integers(0, 3, 2 * n).astype(np.int32))
    img = render.top_view(c, state, size=400)
    labels = render.pixel_labels(img)
    for colour in range(c.n_colours):      # ~330 events of each colour, about a pixel each
        assert np.sum(labels == colour) > 100, f"colour {colour}: {np.sum(labels == colour)} px"
    assert render.camera_image(c, state, n - 1).shape == (c.camera_height, c.camera_width, 3)


def test_episode_video_of_a_large_swarm_shows_every_robots_state(tmp_path):
    """Issue 17: in a 16 m arena of 500 robots a robot is under a pixel to scale; the
    animation draws it at least MIN_ROBOT_PX in radius, so that the robots in S2 (orange)
    and S3 (purple) show as such; the report draws such an arena larger."""
    import math
    from PIL import Image
    n, steps = 500, 2
    c = Config(n_robots=n, n_events=2 * n, arena_size=1.6 * math.sqrt(n / 5), camera_range=1.0)
    rng = np.random.default_rng(1)
    half = c.arena_size / 2 - 0.1
    xy = np.stack(np.meshgrid(np.linspace(-half, half, 25), np.linspace(-half, half, 20)), -1)
    pose = np.concatenate([xy.reshape(n, 2), rng.uniform(-3, 3, (n, 1))], -1)
    fsm = np.arange(n) % 3                                # a third of them in each state
    traj = SimpleNamespace(
        pose=np.repeat(pose[None], steps, 0).astype(np.float32),
        fsm=np.repeat(fsm[None], steps, 0).astype(np.int32),
        chosen=np.repeat(np.where(fsm == 0, -1, fsm % 3)[None], steps, 0).astype(np.int32),
        events_xy=np.repeat(rng.uniform(-half, half, (1, 2 * n, 2)), steps, 0).astype(np.float32),
        events_colour=np.repeat(rng.integers(0, 3, (1, 2 * n)), steps, 0).astype(np.int32),
        completed=np.zeros(steps, np.int32))
    path = render.episode_video(c, traj, tmp_path / "swarm.gif", size=320, every=1)
    with Image.open(path) as im:
        frame = np.asarray(im.convert("RGB")).astype(int)
    for name, rgb in (("S2", (245, 150, 20)), ("S3", (150, 60, 200))):
        px = np.sum(np.abs(frame - np.array(rgb)).sum(-1) < 40)
        assert px > 3 * n / 3, f"{name}: {px} pixels for {n // 3} robots"
    assert render.video_size(c) == 640 and render.video_size(Config()) == 320
