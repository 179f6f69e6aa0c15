"""The camera row, computed analytically (no rendering).

The analysed row of the pinhole camera is a fan of `camera_width` rays in the horizontal
plane; a pixel's label is the colour of the nearest event cylinder its ray hits, or -1
when it hits nothing or a (grey) robot first. The row sits above the optical axis, so its
rays climb slowly: an object is hit only where the ray is still below the object's top
(robots are 0.045 m tall: they occlude only within about 1 m). It is computed as
per-colour pixel masks from each object's angular span (`camera_masks`), with no loop or
reduction over pixels; `camera_row` unpacks them into labels. `interval_stimuli` is the
cheaper camera without occlusion (Config.camera = "interval").
"""
from __future__ import annotations

import math

import jax
import jax.numpy as jnp
import numpy as np

from . import execution
from .bitmask import ZERO, below, span_word
from .config import Config
from .numerics import argmin_first, chain_or, fold, materialise, select


def focal_px(config: Config) -> float:
    """Pinhole focal length in pixels (square pixels)."""
    return (config.camera_width / 2) / math.tan(config.camera_fov / 2)


def _row_climb(config: Config) -> np.ndarray:
    """(W,) height gained by each pixel's ray per metre of horizontal travel."""
    f = focal_px(config)
    v = config.camera_height / 2 - (config.camera_row + 0.5)  # rows above the optical axis
    u = config.camera_width / 2 - (np.arange(config.camera_width) + 0.5)
    return (v / f / np.sqrt(1 + (u / f) ** 2)).astype(np.float32)


def _circles(config: Config, pose, centres, radius):
    """Circles (K, 2), radius (K,) as seen from the camera of pose (..., 3): the
    outputs of `circles_seen_from`, each (..., K)."""
    c, s = jnp.cos(pose[..., 2:3]), jnp.sin(pose[..., 2:3])                    # (..., 1)
    return circles_seen_from(config, pose[..., 0:1], pose[..., 1:2], c, s,
                              centres[:, 0], centres[:, 1], radius)


def circles_seen_from(config: Config, x: jax.Array, y: jax.Array, c: jax.Array, s: jax.Array,
                      cx: jax.Array, cy: jax.Array, radius: jax.Array) -> tuple:
    """Circles centred at (cx, cy) with `radius` (m) as seen from the camera of a robot
    at (x, y) with heading (c, s) = (cos, sin); all arguments broadcast together.

    Returns fwd, left the centres' forward and leftward offsets in the camera frame (m),
    dist2 their squared distance, reach sqrt(D^2 - r^2) (the distance along a tangent
    ray), near D - r (the near side's distance) and inside whether the camera is inside.
    Written out rather than as sums over size-2 axes or a 2x2 matmul, which XLA's CPU
    backend runs as slow library calls.
    """
    dx = cx - (x + config.camera_offset * c)
    dy = cy - (y + config.camera_offset * s)
    fwd, left = dx * c + dy * s, dy * c - dx * s
    dist2 = fwd * fwd + left * left
    reach = jnp.sqrt(jnp.maximum(dist2 - radius**2, 0.0))
    near = jnp.maximum(jnp.sqrt(dist2) - radius, 0.0)
    return fwd, left, dist2, reach, near, dist2 < radius**2


def span_pixels(config: Config, circles: tuple, radius: jax.Array) -> tuple[jax.Array,
                jax.Array]:
    """Angular-width projection of circles onto the image row, without trigonometry.

    A circle at camera-frame offset (x, y), distance D, radius r, has its tangent rays
    along (x q -+ y r, y q +- x r) with q = sqrt(D^2 - r^2) (left edge, right edge).
    An edge pointing forward lands at image coordinate W/2 - f * tan(edge); one pointing
    sideways or back lies beyond the image's border on the side of the circle's centre
    (the span, at most 180 degrees wide, runs from that edge through the centre's
    bearing; the sign of the edge's own y is wrong once an edge wraps past straight
    back, as for a camera almost touching a circle). Pixel j is covered when
    its centre j + 0.5 lies between the two: exactly the pixels whose rays hit the circle.
    circles: `_circles`' output for K circles; radius (K,). Returns first, last (K,)
    int32 (first > last when out of view; the whole row when the camera is inside).
    """
    w = config.camera_width
    f = focal_px(config)
    x, y, _, q, _, inside = circles
    far = 1e6
    lx, ly = x * q - y * radius, y * q + x * radius          # left edge direction
    rx, ry = x * q + y * radius, y * q - x * radius          # right edge direction
    beyond = jnp.where((y > 0) | ((y == 0) & (x < 0)), -far, far)  # centre left or behind: left
    p_left = jnp.where(lx > 0, w / 2 - f * ly / jnp.where(lx > 0, lx, 1.0), beyond)
    p_right = jnp.where(rx > 0, w / 2 - f * ry / jnp.where(rx > 0, rx, 1.0), beyond)
    first = jnp.clip(jnp.ceil(p_left - 0.5), 0, w).astype(jnp.int32)
    last = jnp.clip(jnp.floor(p_right - 0.5), -1, w - 1).astype(jnp.int32)
    return jnp.where(inside, 0, first), jnp.where(inside, w - 1, last)


def _spans(config: Config, pose, centres, radius):
    """Pixel spans of circles centres (K, 2), radius (K,) seen from pose (3,):
    first, last (K,) int32 as `span_pixels`, and near (K,) = D - r (m)."""
    circles = _circles(config, pose, centres, radius)
    first, last = span_pixels(config, circles, radius)
    return first, last, circles[4]


# Largest packed key: "no object here".
_NO_HIT = np.int32(2**31 - 1)


def object_keys(config: Config, circles: tuple, top: jax.Array, label: jax.Array,
                excluded: jax.Array) -> tuple[jax.Array, jax.Array]:
    """Which objects the camera row sees, and their occlusion keys.

    circles: `circles_seen_from`'s output; top: the objects' heights (m); label: 0 for
    a (grey) robot, colour + 1 for an event; excluded: objects not seen whatever their
    place (the observer's own body, an event the camera is inside). Returns seen (bool)
    and key (int32: depth in 1/65536 m and label packed, so that equal keys are the same
    depth and colour; _NO_HIT where unseen)."""
    fwd, _, dist2, _, near, _ = circles
    # Ray height at the object: camera_z + near * climb, climb = (v / f) cos(bearing).
    climb = _row_climb(config).max() * fwd / jnp.maximum(jnp.sqrt(dist2), 1e-9)
    seen = (config.camera_z + near * climb <= top) & ~excluded
    key = (jnp.minimum(near, 30.0) * 65536.0).astype(jnp.int32) * 4 + label
    return seen, jnp.where(seen, key, _NO_HIT)


def _object_table(config: Config, m: int, r: int) -> tuple[np.ndarray, np.ndarray]:
    """(K,) float32 radius and top height of the camera's K = m + r objects: the m
    events, then the r robots."""
    radius = np.concatenate([np.full(m, config.event_radius),
                             np.full(r, config.robot_radius)]).astype(np.float32)
    top = np.concatenate([np.full(m, config.event_height),
                          np.full(r, config.robot_height)]).astype(np.float32)
    return radius, top


def camera_masks(config: Config, pose: jax.Array, robots_xy: jax.Array, events_xy: jax.Array,
                 events_colour: jax.Array) -> tuple[jax.Array, jax.Array]:
    """Per colour, the analysed camera row's pixels of that colour, as 64-bit masks.

    Arguments as `camera_row`, except that pose may hold several observers, (..., 3).
    Returns (lo, hi), each (..., C) uint32: bit j of colour c's mask (bit j - 32 of hi
    for j >= 32) is set where pixel j shows colour c.

    Angular-width projection: each object (event cylinder or other robot's body, a
    circle in the plane) covers the span of pixels between its two tangent rays
    (`span_pixels`), a mask of consecutive bits. Occlusion: an object is visible on the
    pixels of its span that no nearer object covers, nearer by the distance D - r to its
    near side; depth and label are packed into one integer key, so "nearer" is one
    integer compare per pair of an event and an object (M K = 150 per robot, against
    K W = 780 ray tests for a per-pixel minimum, and no reduction over pixels). Equal
    keys mean the same label, so a tie shows that label either way. Robots are grey:
    they hide, and show no colour. An object counts only where the row's climbing ray
    still passes below its top. `camera_kernel` computes the same for batches, in one GPU kernel.
    """
    pose = jnp.asarray(pose, jnp.float32)
    robots_xy = jnp.asarray(robots_xy, jnp.float32)
    events_xy = jnp.asarray(events_xy, jnp.float32)
    m, r = events_xy.shape[0], robots_xy.shape[0]
    centres = jnp.concatenate([events_xy, robots_xy], axis=0)                   # (K, 2)
    radius, top = _object_table(config, m, r)
    label = jnp.concatenate([jnp.asarray(events_colour, jnp.int32) + 1,
                             jnp.zeros(r, jnp.int32)])                           # 0 = grey robot
    circles = _circles(config, pose, centres, radius)                         # (..., K)
    # A camera inside an event sees nothing of it, as in MuJoCo's (and Webots') renderers,
    # which cull a closed cylinder's inside faces; not a full row of its colour (checked
    # against mujoco.Renderer in tests/test_render.py).
    inside_event = circles[5] & (np.arange(m + r) < m)
    own = (robots_xy[:, 0] - pose[..., 0:1]) ** 2 + (robots_xy[:, 1] - pose[..., 1:2]) ** 2
    is_self = jnp.concatenate([jnp.zeros(own.shape[:-1] + (m,), bool),
                               own < config.robot_radius**2], axis=-1)
    excluded = inside_event | is_self
    if math.isfinite(config.camera_range):   # a bounded view (Config.camera_range)
        excluded = excluded | (circles[4] > config.camera_range)
    seen, key = object_keys(config, circles, top, label, excluded)              # (..., K)
    first, last = span_pixels(config, circles, radius)
    if execution.current().materialise:
        return _cpu_masks(config, key, seen, first, last, label[:m])
    cover = jnp.where(seen[..., None], below(last + 1) & ~below(first), ZERO)  # (..., K, 2)
    # An event's pixels that any nearer object j (key_j < key_k) covers are hidden.
    nearer = key[..., :, None] < key[..., None, :m]                             # (..., K_j, M)
    hidden = chain_or(jnp.where(nearer[..., None], cover[..., :, None, :], ZERO), axis=-3)
    visible = cover[..., :m, :] & ~hidden                                       # (..., M, 2)
    colour = label[:m] == jnp.arange(1, config.n_colours + 1)[:, None]          # (C, M)
    word = chain_or(jnp.where(colour[..., None], visible[..., None, :, :], ZERO), axis=-2)
    return word[..., 0], word[..., 1]                                           # (..., C) x 2


def _cpu_masks(config: Config, key, seen, first, last, label) -> tuple[jax.Array, jax.Array]:
    """The end of `camera_masks` in the CPU's form (Plan.materialise): the same words.
    The span's ends are materialised (K,) rather than its two words (K, 2) (the scatter
    of the words recomputed the span's arithmetic per word, in a transposed layout), an
    unseen object gets the empty span [0, 0) (zero words), and each word is reduced over
    the last axis (objects, then events), which XLA's CPU backend runs faster than a
    reduction over a middle axis. Bitwise ORs: exact in any order."""
    m = label.shape[0]
    key, start, stop = materialise(key, jnp.where(seen, first, 0), jnp.where(seen, last + 1, 0))
    nearer = key[..., None, :] < key[..., :m, None]              # (..., M, K): j nearer than k
    colour = label == jnp.arange(1, config.n_colours + 1)[:, None]               # (C, M)
    out = []
    for offset in (0, 32):   # the mask's low and high words
        word = span_word(start, stop, offset)
        hidden = chain_or(jnp.where(nearer, word[..., None, :], ZERO), axis=-1)  # (..., M)
        visible = word[..., :m] & ~hidden
        out.append(chain_or(jnp.where(colour, visible[..., None, :], ZERO), axis=-1))  # (..., C)
    return out[0], out[1]


def batch_minor_masks(config: Config, poses: jax.Array, events_xy: jax.Array,
                      events_colour: jax.Array) -> tuple[jax.Array, jax.Array]:
    """`arena_camera_masks` of B arenas at once, with the arena axis last (innermost):
    poses (R, 3, B), events_xy (M, 2, B), events_colour (M, B) int. Returns (lo, hi),
    each (R, C, B) uint32, the same words as `arena_camera_masks` of each arena.

    Execution plan "batch_minor" (CPUs, `sensing.all_stimuli` under vmap): the same
    operations on the same values as `camera_masks` with `_cpu_masks`, laid out as
    (observer, object, arena) so that every elementwise loop runs over the B arenas
    (the vector units' width) rather than over the K = M + R objects. The occlusion and
    colour ORs are static chains over objects and events (each term a (R, M, B) or
    (R, B) array): bitwise ORs, exact in any order.
    """
    poses = jnp.asarray(poses, jnp.float32)
    events_xy = jnp.asarray(events_xy, jnp.float32)
    m, r = events_xy.shape[0], poses.shape[0]
    k = m + r
    centres = jnp.concatenate([events_xy, poses[:, :2]], axis=0)               # (K, 2, B)
    radius, top = (a[:, None] for a in _object_table(config, m, r))             # (K, 1)
    label = jnp.concatenate([jnp.asarray(events_colour, jnp.int32) + 1,
                             jnp.zeros((r,) + events_colour.shape[1:], jnp.int32)])  # (K, B)
    x, y = poses[:, 0:1], poses[:, 1:2]                                         # (R, 1, B)
    # once per robot (each consumer would redo them per object: XLA's CPU sine and
    # cosine are not vectorised)
    c, s = materialise(jnp.cos(poses[:, 2:3]), jnp.sin(poses[:, 2:3]))
    circles = circles_seen_from(config, x, y, c, s, centres[None, :, 0], centres[None, :, 1],
                                radius)                                         # (R, K, B)
    inside_event = circles[5] & (np.arange(k) < m)[:, None]
    own = (poses[None, :, 0] - x) ** 2 + (poses[None, :, 1] - y) ** 2            # (R, R, B)
    is_self = jnp.concatenate([jnp.zeros((r, m) + own.shape[2:], bool),
                               own < config.robot_radius**2], axis=1)
    excluded = inside_event | is_self
    if math.isfinite(config.camera_range):   # a bounded view (Config.camera_range)
        excluded = excluded | (circles[4] > config.camera_range)
    seen, key = object_keys(config, circles, top, label, excluded)              # (R, K, B)
    first, last = span_pixels(config, circles, radius)
    key, start, stop = materialise(key, jnp.where(seen, first, 0), jnp.where(seen, last + 1, 0))
    # the mask's low and high words of each object's span, computed once (each term of
    # the chains below would redo them)
    words = materialise(*[span_word(start, stop, offset) for offset in (0, 32)])
    out = []
    for word in words:
        # an event's pixels that any nearer object j (key_j < key_k) covers are hidden
        hidden = fold(jnp.bitwise_or, [jnp.where(key[:, j:j + 1] < key[:, :m], word[:, j:j + 1],
                                                 ZERO) for j in range(k)])       # (R, M, B)
        visible = word[:, :m] & ~hidden
        out.append(jnp.stack([
            fold(jnp.bitwise_or, [jnp.where(label[e] == colour + 1, visible[:, e], ZERO)
                                  for e in range(m)])
            for colour in range(config.n_colours)], axis=1))                    # (R, C, B)
    return out[0], out[1]


def _check_camera_inputs(config: Config, pose, robots_xy, events_xy, events_colour) -> None:
    """Shapes, finiteness and colours of concrete (not traced) inputs of `camera_row`."""
    arrays = {"pose": pose, "robots_xy": robots_xy, "events_xy": events_xy,
              "events_colour": events_colour}
    if any(isinstance(a, jax.core.Tracer) for a in arrays.values()):
        return   # inside jit: checked by the caller, if anywhere
    a = {k: np.asarray(v) for k, v in arrays.items()}
    shapes = {"pose": (3,), "robots_xy": (None, 2), "events_xy": (None, 2), "events_colour": (None,)}
    for k, want in shapes.items():
        if a[k].ndim != len(want) or any(w is not None and w != g for w, g in zip(want, a[k].shape)):
            raise ValueError(f"{k} has shape {a[k].shape}: allowed "
                             f"({', '.join('N' if w is None else str(w) for w in want)})")
    if a["events_xy"].shape[0] != a["events_colour"].shape[0]:
        raise ValueError(f"events_colour has {a['events_colour'].shape[0]} entries for "
                         f"{a['events_xy'].shape[0]} events")
    for k in ("pose", "robots_xy", "events_xy"):
        if a[k].dtype.kind not in "iuf" or not np.all(np.isfinite(a[k])):
            raise ValueError(f"{k} holds a non-finite or non-numeric value: allowed finite "
                             "numbers (m, rad)")
    c = a["events_colour"]
    if c.dtype.kind not in "iu" or (c.size and (c.min() < 0 or c.max() >= config.n_colours)):
        raise ValueError(f"events_colour={c.tolist()!r} is out of range: allowed integers "
                         f"0..{config.n_colours - 1} (n_colours={config.n_colours})")


def camera_row(config: Config, pose: jax.Array, robots_xy: jax.Array, events_xy: jax.Array,
               events_colour: jax.Array) -> jax.Array:
    """Labels of the analysed camera row for one observing robot.

    pose: (3,) x, y (m), heading (rad, CCW from +x); robots_xy: (R, 2) all robots'
    centres (entries within one body radius of the observer are the observer itself and
    are ignored); events_xy: (M, 2); events_colour: (M,) 0 red, 1 green, 2 blue.
    Returns (W,) int32: colour per pixel, -1 where none; pixel 0 at the image's left.
    Per pixel, the colour of the nearest object whose angular width covers the pixel's
    ray, none where that is a (grey) robot: the masks of `camera_masks` unpacked.
    """
    _check_camera_inputs(config, pose, robots_xy, events_xy, events_colour)
    lo, hi = camera_masks(config, pose, robots_xy, events_xy, events_colour)
    j = np.arange(config.camera_width, dtype=np.uint32)
    word = jnp.where(j < 32, lo[:, None] >> np.minimum(j, 31), hi[:, None] >> np.maximum(j, 32) - 32)
    shows = (word & 1) == 1                                                     # (C, W)
    return jnp.where(jnp.any(shows, axis=0), jnp.argmax(shows, axis=0), -1).astype(jnp.int32)


def interval_stimuli(config: Config, pose: jax.Array, events_xy: jax.Array,
                     events_colour: jax.Array) -> tuple[jax.Array, jax.Array]:
    """Cheaper camera: per colour, the pixel span (clipped to the field of view) of the
    nearest event of that colour in view; no occlusion by robots or other events.
    Same outputs as `stimuli(camera_row(...))`."""
    w = config.camera_width
    radius = jnp.full(events_xy.shape[0], config.event_radius, jnp.float32)
    first, last, near = _spans(config, pose, events_xy, radius)
    count = jnp.maximum(last - first + 1, 0)
    colours = jnp.arange(config.n_colours)[:, None]
    # As in camera_row, a camera inside an event sees nothing of it (near == 0).
    candidate = ((jnp.asarray(events_colour)[None, :] == colours) & (count[None, :] > 0)
                 & (near[None, :] > 0))
    if math.isfinite(config.camera_range):   # a bounded view (Config.camera_range)
        candidate = candidate & (near[None, :] <= config.camera_range)
    key = jnp.where(candidate, near[None, :], jnp.inf)                         # (C, M)
    nearest, pick = argmin_first(key, axis=1)
    found = jnp.isfinite(nearest)
    size = jnp.where(found, select(jnp.broadcast_to(count, key.shape), pick, axis=1), 0).astype(jnp.float32)
    centre = jnp.where(found, select(jnp.broadcast_to(first, key.shape), pick, axis=1) + (size - 1) / 2.0,
                       (w - 1) / 2.0)
    return size, centre.astype(jnp.float32)


def arena_camera_masks(config: Config, poses: jax.Array, events_xy: jax.Array,
                       events_colour: jax.Array) -> tuple[jax.Array, jax.Array]:
    """`camera_masks` of every robot of one arena, poses (R, 3): (lo, hi), each (R, C)."""
    return jax.vmap(lambda p: camera_masks(config, p, poses[:, :2], events_xy, events_colour))(poses)
