"""Pictures of an arena: a robot's camera and a top view by MuJoCo's renderer, and
episode animations drawn from a rollout's trajectory.

`camera_image` and `top_view` render the MJCF of `models/` (the same one the MJX backend
simulates) with `mujoco.Renderer` offscreen, for a `SimState` of either backend: robot
poses go into qpos, events into the mocap bodies and their materials. Headless use needs
an OpenGL backend chosen before mujoco is imported: `MUJOCO_GL=egl` (GPU) or
`MUJOCO_GL=osmesa PYOPENGL_PLATFORM=osmesa` (software; Debian: `apt-get install
libosmesa6`). When neither MUJOCO_GL nor DISPLAY is set, mjxswarm picks one of them
itself before its first import of mujoco (`mjxswarm._gl`), if its library is installed. `episode_video` needs no OpenGL: it draws 2-D frames with
Pillow.

Materials (models/arena.xml): events have emission 1 and no specular, so their pixels
read 255 in their own channel and 0 in the others; floor, walls and robots stay under
250 in every channel. A pixel is colour c when channel c >= 250 (`pixel_labels`), the
rule of the reference controller. No multisampling: a pixel is its centre's sample.
"""
from __future__ import annotations

import atexit
import functools
import io
import math
import shutil
import subprocess
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from . import _gl
from . import io as mio
from .config import Config

if TYPE_CHECKING:
    from typing import Sequence

    import jax

    from .config import Params
    from .sim import Rollout, StepInfo
    from .state import SimState


COLOUR_THRESHOLD = 250  # a channel >= this labels the pixel with that colour
_EVENT_MATERIALS = ("event_red", "event_green", "event_blue")


class _Scene:
    """A render-only MjModel/MjData of one Config and its renderers (by image size).
    The model is private to this object: setting event materials never touches the
    physics backend's cached model."""

    def __init__(self, config: Config):
        mujoco = _gl.import_mujoco()
        from .physics.mjx import mjcf
        self.mujoco = mujoco
        self.model = mujoco.MjModel.from_xml_string(mjcf(config, events=True))
        self.data = mujoco.MjData(self.model)
        name = lambda t, n: mujoco.mj_name2id(self.model, t, n)  # noqa: E731
        self.event_geoms = np.array([name(mujoco.mjtObj.mjOBJ_GEOM, f"event{j}")
                                     for j in range(config.n_events)], dtype=np.int64)
        self.materials = np.array([name(mujoco.mjtObj.mjOBJ_MATERIAL, m) for m in _EVENT_MATERIALS])
        self.renderers: dict = {}
        _SCENES.append(self)

    def renderer(self, height: int, width: int):
        key = (height, width)
        if key not in self.renderers:
            self.renderers[key] = self.mujoco.Renderer(self.model, height=height, width=width)
        return self.renderers[key]

    def set_state(self, config: Config, state) -> None:
        pose = np.asarray(state.pose, dtype=np.float64)
        ev_xy = np.asarray(state.events_xy, dtype=np.float64)
        ev_colour = np.asarray(state.events_colour)
        if pose.shape != (config.n_robots, 3):
            raise ValueError(f"state.pose has shape {pose.shape}: allowed ({config.n_robots}, 3) "
                             "(one arena; index a batch first)")
        if ev_xy.shape != (config.n_events, 2) or ev_colour.shape != (config.n_events,):
            raise ValueError(f"state.events_xy/events_colour have shapes {ev_xy.shape}/"
                             f"{ev_colour.shape}: allowed ({config.n_events}, 2)/({config.n_events},)")
        if ev_colour.min(initial=0) < 0 or ev_colour.max(initial=0) >= config.n_colours:
            raise ValueError(f"state.events_colour={ev_colour.tolist()} is out of range: "
                             f"allowed 0 .. {config.n_colours - 1}")
        self.data.qpos[:] = pose.reshape(-1)
        self.data.qvel[:] = 0.0
        self.data.mocap_pos[:, :2] = ev_xy
        self.data.mocap_pos[:, 2] = 0.0
        self.model.geom_matid[self.event_geoms] = self.materials[ev_colour]
        self.mujoco.mj_forward(self.model, self.data)

    def render(self, height: int, width: int, camera: str) -> np.ndarray:
        r = self.renderer(height, width)
        r.update_scene(self.data, camera=camera)
        return np.array(r.render(), dtype=np.uint8)


@functools.lru_cache(maxsize=8)
def _scene(config: Config) -> _Scene:
    return _Scene(config)


@atexit.register
def _close_renderers() -> None:
    # Close GL contexts while the GL library is still loaded: left to the garbage
    # collector at interpreter exit, mujoco.Renderer.__del__ prints a TypeError.
    while _SCENES:
        for r in _SCENES.pop().renderers.values():
            r.close()


_SCENES: list = []


def camera_image(config: Config, state: SimState, robot: int) -> np.ndarray:
    """What robot `robot`'s camera sees: uint8 (camera_height, camera_width, 3) = (39, 52, 3),
    row 0 at the top, column 0 at the image's left (the robot's left).

    state: a SimState of one arena (either backend): pose (R, 3), events_xy (M, 2),
    events_colour (M,). The robot's own body is not drawn (the camera sits inside it,
    and back-face culling hides its inside)."""
    if not isinstance(robot, (int, np.integer)) or not 0 <= robot < config.n_robots:
        raise ValueError(f"robot={robot!r} is out of range: allowed 0 .. {config.n_robots - 1}")
    scene = _scene(config)
    scene.set_state(config, state)
    return scene.render(config.camera_height, config.camera_width, f"cam{int(robot)}")


def top_view(config: Config, state: SimState, size: int = 480) -> np.ndarray:
    """The arena from above, uint8 (size, size, 3), +x to the right, +y up."""
    if not isinstance(size, (int, np.integer)) or not 16 <= size <= 1024:
        raise ValueError(f"size={size!r} is out of range: allowed an integer in [16, 1024]")
    scene = _scene(config)
    scene.set_state(config, state)
    return scene.render(int(size), int(size), "top")


def pixel_labels(image: np.ndarray) -> np.ndarray:
    """(..., W) colour label per pixel from RGB (..., W, 3): the channel >= 250 (0 red,
    1 green, 2 blue), -1 where none is (the first such channel, should several be)."""
    hot = np.asarray(image) >= COLOUR_THRESHOLD
    return np.where(hot.any(axis=-1), np.argmax(hot, axis=-1), -1).astype(np.int32)


def camera_labels(config: Config, state: SimState, robot: int) -> np.ndarray:
    """(W,) labels of the analysed row (`config.camera_row`) of the rendered image:
    the rendered counterpart of `sensing.camera_row`."""
    return pixel_labels(camera_image(config, state, robot)[config.camera_row])


# ---- episode animations (Pillow, no OpenGL) -------------------------------------------

_EVENT_RGB = ((220, 30, 30), (30, 170, 40), (40, 70, 230))
_FSM_RGB = ((150, 150, 150), (245, 150, 20), (150, 60, 200))   # S1 search, S2 go, S3 process
_FSM_NAMES = ("S1 search", "S2 go to task", "S3 process")
MIN_ROBOT_PX, MIN_EVENT_PX = 3.0, 1.5    # drawn radii in a large arena (pixels)


def video_size(config: Config, base: int = 320, most: int = 640) -> int:
    """Image width (pixels) for an animation of `config`'s arena: `base` for the paper's
    1.6 m, growing with the square root of the arena side up to `most` (a 16 m arena of
    500 robots: 640), so that large swarms keep some detail in files of moderate size."""
    return int(min(most, max(base, round(base * math.sqrt(config.arena_size / 1.6)))))


def _frames(config: Config, traj, size: int, every: int, fov_length: float):
    from PIL import Image, ImageDraw
    pose = np.asarray(traj.pose)
    fsm = np.asarray(traj.fsm)
    chosen = np.asarray(traj.chosen)
    ev_xy = np.asarray(traj.events_xy)
    ev_colour = np.asarray(traj.events_colour)
    done = np.cumsum(np.asarray(traj.completed))
    legend = 16
    scale = size / config.arena_size
    half = config.arena_size / 2

    def px(x, y):  # arena metres -> image pixels (y up)
        return (x + half) * scale, (half - y) * scale + legend

    # in a large arena robots and events are drawn larger than to scale (at least
    # MIN_ROBOT_PX and MIN_EVENT_PX), so that every robot's state colour stays visible; the
    # view rays and heading ticks only where robots are drawn to scale
    true_size = config.robot_radius * scale >= MIN_ROBOT_PX
    r_rob = max(config.robot_radius * scale, MIN_ROBOT_PX)
    r_ev = max(config.event_radius * scale, MIN_EVENT_PX)
    ring_width = 2 if r_rob >= 5 else 1
    fov = config.camera_fov / 2
    for t in range(0, pose.shape[0], every):
        img = Image.new("RGB", (size, size + legend), (245, 245, 240))
        d = ImageDraw.Draw(img)
        d.rectangle([0, legend, size - 1, size + legend - 1], outline=(60, 60, 60), width=2)
        for (x, y), c in zip(ev_xy[t], ev_colour[t]):
            cx, cy = px(x, y)
            d.ellipse([cx - r_ev, cy - r_ev, cx + r_ev, cy + r_ev], fill=_EVENT_RGB[int(c)])
        for i, (x, y, h) in enumerate(pose[t]):
            cx, cy = px(x, y)
            s = int(fsm[t, i])
            if true_size:   # field of view: a wedge whose edges are the camera's outer rays
                for a in (h + fov, h - fov):
                    d.line([cx, cy, cx + fov_length * scale * math.cos(a),
                            cy - fov_length * scale * math.sin(a)], fill=(190, 190, 210), width=1)
            ring = _EVENT_RGB[int(chosen[t, i])] if chosen[t, i] >= 0 else (40, 40, 40)
            d.ellipse([cx - r_rob, cy - r_rob, cx + r_rob, cy + r_rob], fill=_FSM_RGB[s],
                      outline=ring, width=ring_width)
            if true_size:
                d.line([cx, cy, cx + r_rob * math.cos(h), cy - r_rob * math.sin(h)],
                       fill=(0, 0, 0), width=2)
        d.text((3, 2), f"t {(t + 1) * config.dt:6.1f} s  tasks {int(done[t])}", fill=(0, 0, 0))
        widths = [11 + d.textlength(name) + 7 for name in _FSM_NAMES]   # legend, right-aligned
        x = size - sum(widths) - 2
        for k, name in enumerate(_FSM_NAMES):
            d.rectangle([x, 4, x + 8, 12], fill=_FSM_RGB[k])
            d.text((x + 11, 2), name, fill=(0, 0, 0))
            x += widths[k]
        yield img


def episode_video(config: Config, trajectory: Rollout | StepInfo, path: str | Path, *, size: int = 400, every: int | None = None,
                  fps: float = 15.0, fov_length: float = 0.25) -> Path:
    """Write an animation of a whole run seen from above; returns the path.

    trajectory: a `Rollout` (from `mjxswarm.rollout`) or its `.trajectory` StepInfo
    (fields with a leading (T,) step axis). Robots are discs coloured by FSM state
    (grey S1, orange S2, purple S3) with a ring in the colour of the chosen task, a black
    heading tick and the camera's field of view (two rays `fov_length` m long); events
    are discs in their colours. Where a robot would be drawn smaller than `MIN_ROBOT_PX`
    (a large arena at this `size`, e.g. 500 robots in 16 m), robots and events are drawn
    at least `MIN_ROBOT_PX` and `MIN_EVENT_PX` in radius, without the rays and ticks, so
    that each robot's state still shows. `every`: draw every k-th step (default: about
    300 frames). path ending .gif: Pillow; .mp4: ffmpeg on PATH (H.264).
    """
    traj = getattr(trajectory, "trajectory", trajectory)
    n = np.shape(traj.pose)[0] if np.ndim(traj.pose) == 3 else 0
    if n < 1 or np.shape(traj.pose)[1:] != (config.n_robots, 3):
        raise ValueError(f"trajectory.pose has shape {np.shape(traj.pose)}: allowed "
                         f"(T, {config.n_robots}, 3) with T >= 1 (one run)")
    every = max(1, n // 300) if every is None else every
    if not isinstance(every, (int, np.integer)) or every < 1:
        raise ValueError(f"every={every!r} is out of range: allowed an integer >= 1")
    if not (isinstance(size, (int, np.integer)) and 64 <= size <= 2048):
        raise ValueError(f"size={size!r} is out of range: allowed an integer in [64, 2048]")
    if not (isinstance(fps, (int, float)) and 0 < fps <= 100):
        raise ValueError(f"fps={fps!r} is out of range: allowed (0, 100]")
    path = Path(path)
    suffix = path.suffix.lower()
    if suffix not in (".gif", ".mp4"):
        raise ValueError(f"path={str(path)!r} has suffix {suffix!r}: allowed .gif or .mp4")
    frames = _frames(config, traj, int(size), int(every), fov_length)
    # both forms are written whole or not at all: an interrupted or failed write leaves
    # an earlier file of that name as it was (mjxswarm.io's temp-file-and-rename)
    if suffix == ".gif":
        first, buf = next(frames), io.BytesIO()
        first.save(buf, format="GIF", save_all=True, append_images=list(frames),
                   duration=int(1000 / fps), loop=0)
        return mio.atomic_write_bytes(path, buf.getvalue())
    ffmpeg = shutil.which("ffmpeg")
    if ffmpeg is None:
        raise ValueError(f"path={str(path)!r}: .mp4 needs ffmpeg on PATH (not found); allowed "
                         ".gif without it")
    h = int(size) + 16
    h_even, w_even = h + h % 2, int(size) + int(size) % 2     # H.264 wants even sizes
    with mio.atomic_path(path) as tmp:
        cmd = [ffmpeg, "-y", "-loglevel", "error", "-f", "rawvideo", "-pix_fmt", "rgb24",
               "-s", f"{w_even}x{h_even}", "-r", str(fps), "-i", "-", "-pix_fmt", "yuv420p",
               "-f", "mp4", str(tmp)]
        with subprocess.Popen(cmd, stdin=subprocess.PIPE) as proc:
            for img in frames:
                canvas = np.full((h_even, w_even, 3), 255, np.uint8)
                canvas[:h, : int(size)] = np.asarray(img)
                proc.stdin.write(canvas.tobytes())
            proc.stdin.close()
            if proc.wait() != 0:
                raise RuntimeError(f"ffmpeg failed writing {path}")
    return path


# ---- command line ---------------------------------------------------------------------

def episode_gif(config: Config, params: "Params", key: "jax.Array", path: str | Path, *,
                seconds: float = 30.0, size: int = 320, every: int | None = None,
                fps: float = 15.0) -> Path:
    """Roll out one episode of `seconds` (capped at the config's horizon) with `key` and
    write it as an animation (`episode_video`); returns the path."""
    from .sim import rollout
    if not (isinstance(seconds, (int, float)) and math.isfinite(seconds) and seconds > 0):
        raise ValueError(f"seconds={seconds!r} is out of range: allowed a number > 0")
    short = config.replace(horizon_s=min(float(seconds), config.horizon_s))
    ro = rollout(short, params, key)
    n = short.n_steps
    every = max(1, n // 150) if every is None else every   # about 150 frames
    return episode_video(short, ro, path, size=size, every=every, fps=fps)


def _episode_source(source: str, setting: str | None, run: int, seed: int | None,
                    backend: str | None) -> tuple:
    """What `python -m mjxswarm.render SOURCE` draws: (Config, Params, key, description).

    SOURCE is a preset of the paper (the default Config; key: run `run` of setting 0 with
    `seed`, default 0), a sweep file or shipped sweep name (its Config, the setting
    labelled `setting`, default its first; key: that run of that setting exactly as the
    sweep computes it, with the file's seed unless `seed` is given), or a sweep's or tuning
    run's output folder (its Config, Params and seed, read from the run's row: the episode
    whose metrics that row holds). Raises ValueError naming what is wrong."""
    import jax

    from . import presets, results
    from .sim import run_key
    if not isinstance(run, int) or run < 0:
        raise ValueError(f"--run {run!r} is out of range: allowed an integer >= 0")
    folder = Path(source)
    if folder.is_dir() and any((folder / f).is_file() for f in ("runs.parquet", "final.parquet")):
        res = results.load(folder)
        if seed is not None:
            raise ValueError(f"--seed {seed}: {folder} fixes each run's key (its seed column); "
                             "leave --seed out")
        if backend is not None and backend != res.config.backend:
            raise ValueError(f"--backend {backend}: {folder} was run with backend "
                             f"{res.config.backend!r}; leave --backend out")
        labels = list(dict.fromkeys(res.runs["label"].astype(str)))
        label = labels[0] if setting is None else setting
        if label not in labels:
            raise ValueError(f"--setting {label!r} is not in {folder}: its settings are "
                             f"{', '.join(labels)}")
        rows = res.runs[(res.runs["label"].astype(str) == label) & (res.runs["run"] == run)]
        if rows.empty:
            have = sorted(int(r) for r in res.runs.loc[res.runs["label"].astype(str) == label, "run"])
            raise ValueError(f"--run {run}: {folder} holds runs {have[0]}..{have[-1]} of "
                             f"setting {label}" if have else f"no runs of {label}")
        row = rows.iloc[0]
        params = results.row_params(row)
        key_of = (int(row["seed"]), int(row["setting"]), run)
        return (res.config, params, run_key(*key_of),
                f"{folder} setting {label}, run {run} (key: seed {key_of[0]}, setting "
                f"{key_of[1]}, run {run})")
    if source in presets.NAMES:
        if setting is not None:
            raise ValueError(f"--setting {setting!r}: a preset is one setting; --setting "
                             "picks a setting of a sweep file or output folder")
        seed = 0 if seed is None else seed
        config = Config() if backend is None else Config(backend=backend)
        return (config, presets.get(source).params, run_key(seed, 0, run),
                f"{source}, seed {seed}, run {run}")
    from .files import resolve_file
    from .spec import SpecError
    from .sweep.schema import load
    try:
        sweep = load(resolve_file(source), seed=seed, backend=backend)
    except SpecError as e:
        raise ValueError(f"{e}; SOURCE is a preset of the paper ({', '.join(presets.NAMES)}), "
                         "a sweep file or shipped sweep name, or an output folder") from None
    label = sweep.labels[0] if setting is None else setting
    if label not in sweep.labels:
        raise ValueError(f"--setting {label!r} is not in {sweep.path or sweep.name}: its "
                         f"settings are {', '.join(map(str, sweep.labels))}")
    i = sweep.labels.index(label)
    params = jax.tree_util.tree_map(lambda a: a[i], sweep.params)
    return (sweep.config, params, run_key(sweep.seed, i, run),
            f"sweep {sweep.name} setting {label}, run {run} (key: seed {sweep.seed}, "
            f"setting {i}, run {run})")


@mio.one_line_on_signals("an earlier file of that name is left as it was", "rerun it to start over")
def main(argv: "Sequence[str] | None" = None) -> int:
    """`python -m mjxswarm.render SOURCE [--setting L] [--run R] --seconds 30 -o episode.gif`."""
    import argparse
    import sys

    from . import presets
    from .config import BACKENDS
    p = argparse.ArgumentParser(
        prog="python -m mjxswarm.render",
        description="Draw one episode, seen from above, as a GIF (Pillow) or MP4 (ffmpeg): "
                    "robots coloured by state, events in their colours. SOURCE is a preset "
                    "of the paper, a sweep file (or the name of a shipped one) or an output "
                    "folder of a sweep or tuning run; for the last two the episode is run "
                    "RUN of setting LABEL exactly as that sweep computes it, at its swarm "
                    "size and arena.",
        epilog="Examples: python -m mjxswarm.render fig9a --seconds 30 -o episode.gif; "
               "python -m mjxswarm.render scaling --setting 9a -o swarm50.gif; "
               "python -m mjxswarm.render results/paper --setting 9a --run 3")
    p.add_argument("source", metavar="SOURCE",
                   help=f"a setting of the paper ({', '.join(presets.NAMES)}), a sweep file "
                        "or shipped sweep name (e.g. scaling), or an output folder "
                        "(e.g. results/paper)")
    p.add_argument("--setting", default=None, metavar="LABEL",
                   help="the setting of a sweep file or output folder (default: its first)")
    p.add_argument("--seconds", type=float, default=30.0, help="simulated seconds (default 30)")
    p.add_argument("-o", "--output", default="episode.gif", help="output file, .gif or .mp4 "
                   "(default episode.gif)")
    p.add_argument("--seed", type=int, default=None,
                   help="base seed (default 0 for a preset, the file's for a sweep; an output "
                        "folder's runs fix theirs)")
    p.add_argument("--run", type=int, default=0,
                   help="run number: the episode has the key of run RUN (default 0); for a "
                        "preset, of setting 0 of a sweep with this seed")
    p.add_argument("--size", type=int, default=None,
                   help="image width in pixels (default 320 for the paper's 1.6 m arena, "
                        "more for larger arenas, at most 640)")
    p.add_argument("--every", type=int, default=None,
                   help="draw every k-th 64 ms step (default: about 150 frames)")
    p.add_argument("--fps", type=float, default=15.0, help="frames per second (default 15)")
    p.add_argument("--backend", choices=BACKENDS, default=None,
                   help="physics backend (default planar, or the sweep file's)")
    mio.one_line_parser_error(p)
    args = p.parse_args(argv)
    try:
        config, params, key, what = _episode_source(args.source, args.setting, args.run,
                                                    args.seed, args.backend)
        size = video_size(config) if args.size is None else args.size
        path = episode_gif(config, params, key, args.output, seconds=args.seconds,
                           size=size, every=args.every, fps=args.fps)
    except (ValueError, OSError) as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    print(f"wrote {path} ({Path(path).stat().st_size / 1e3:.0f} kB): {what}, "
          f"{min(args.seconds, config.horizon_s):g} s, {config.n_robots} robots in a "
          f"{config.arena_size:g} m arena")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
