"""Camera row and IR proximity readings, computed analytically (no rendering).

Camera: the analysed row of the pinhole camera is a fan of `camera_width` rays in the
horizontal plane; a pixel's label is the colour of the nearest event cylinder its ray
hits, or -1 when it hits nothing or a (grey) robot first. The row sits above the optical
axis, so its rays climb slowly: an object is hit only where the ray is still below the
object's top (robots are 0.045 m tall: they occlude only within about 1 m). It is computed
as per-colour pixel masks from each object's angular span (`camera_masks`), with no loop
or reduction over pixels; `camera_row` unpacks them into labels.
"""
from __future__ import annotations

import math

import jax
import jax.numpy as jnp
import numpy as np

from .config import IR_HEADINGS, IR_LUT_DISTANCE, IR_LUT_VALUE, IR_WORLD_DISTANCE, IR_WORLD_VALUE, Config
from . import execution
from .geometry import ray_circle_distance, ray_wall_distance
from .numerics import argmin_first, chain_min, chain_or, select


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
    outputs of `_circles_seen_from`, each (..., K)."""
    c, s = jnp.cos(pose[..., 2:3]), jnp.sin(pose[..., 2:3])                    # (..., 1)
    return _circles_seen_from(config, pose[..., 0:1], pose[..., 1:2], c, s,
                              centres[:, 0], centres[:, 1], radius)


def _circles_seen_from(config: Config, x, y, c, s, cx, cy, radius):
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


def _span_pixels(config: Config, circles, radius):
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
    first, last (K,) int32 as `_span_pixels`, and near (K,) = D - r (m)."""
    circles = _circles(config, pose, centres, radius)
    first, last = _span_pixels(config, circles, radius)
    return first, last, circles[4]


# Largest packed key: "no object here".
_NO_HIT = np.int32(2**31 - 1)
_ZERO = np.uint32(0)


def _low_bits(bits):
    """uint32 words with their `bits` lowest bits set; bits int32 in [0, 32]."""
    return jnp.where(bits >= 32, np.uint32(0xFFFFFFFF),
                     (np.uint32(1) << jnp.minimum(bits, 31).astype(jnp.uint32)) - np.uint32(1))


def _below(n):
    """64-bit masks with bits 0 .. n-1 set, as (..., 2) uint32 words (lo, hi); n int32
    (...) in [0, 63]. The two words share each operation (one array, not a pair), so
    XLA fuses them as one value."""
    return _low_bits(jnp.clip(n[..., None] - np.array([0, 32], np.int32), 0, 32))


def _object_keys(config: Config, circles, top, label, excluded):
    """Which objects the camera row sees, and their occlusion keys.

    circles: `_circles_seen_from`'s output; top: the objects' heights (m); label: 0 for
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


def _materialise(*arrays):
    """The (K,) arrays unchanged, but computed once. XLA's CPU compiler would otherwise
    fuse their arithmetic into each of its consumers and redo it there; a scatter is never
    fused into its consumers (optimization_barrier is dropped before fusion on CPU). On a
    GPU recomputing is cheaper than the scatter, so it applies where the execution plan
    says (`Plan.materialise`, CPUs)."""
    if not execution.current().materialise:
        return arrays
    index = jnp.arange(arrays[0].shape[0])
    return tuple(jnp.zeros_like(a).at[index].set(a, unique_indices=True) for a in arrays)


def camera_masks(config: Config, pose, robots_xy, events_xy, events_colour):
    """Per colour, the analysed camera row's pixels of that colour, as 64-bit masks.

    Arguments as `camera_row`, except that pose may hold several observers, (..., 3).
    Returns (lo, hi), each (..., C) uint32: bit j of colour c's mask (bit j - 32 of hi
    for j >= 32) is set where pixel j shows colour c.

    Angular-width projection: each object (event cylinder or other robot's body, a
    circle in the plane) covers the span of pixels between its two tangent rays
    (`_span_pixels`), a mask of consecutive bits. Occlusion: an object is visible on the
    pixels of its span that no nearer object covers, nearer by the distance D - r to its
    near side; depth and label are packed into one integer key, so "nearer" is one
    integer compare per pair of an event and an object (M K = 150 per robot, against
    K W = 780 ray tests for a per-pixel minimum, and no reduction over pixels). Equal
    keys mean the same label, so a tie shows that label either way. Robots are grey:
    they hide, and show no colour. An object counts only where the row's climbing ray
    still passes below its top. On GPUs, `camera_kernel` computes the same for batches.
    """
    pose = jnp.asarray(pose, jnp.float32)
    robots_xy = jnp.asarray(robots_xy, jnp.float32)
    events_xy = jnp.asarray(events_xy, jnp.float32)
    m, r = events_xy.shape[0], robots_xy.shape[0]
    centres = jnp.concatenate([events_xy, robots_xy], axis=0)                   # (K, 2)
    radius = np.concatenate([np.full(m, config.event_radius),
                             np.full(r, config.robot_radius)]).astype(np.float32)
    top = np.concatenate([np.full(m, config.event_height),
                          np.full(r, config.robot_height)]).astype(np.float32)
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
    seen, key = _object_keys(config, circles, top, label, inside_event | is_self)   # (..., K)
    first, last = _span_pixels(config, circles, radius)
    cover = jnp.where(seen[..., None], _below(last + 1) & ~_below(first), _ZERO)  # (..., K, 2)
    key, cover = _materialise(key, cover)
    # An event's pixels that any nearer object j (key_j < key_k) covers are hidden.
    nearer = key[..., :, None] < key[..., None, :m]                             # (..., K_j, M)
    hidden = chain_or(jnp.where(nearer[..., None], cover[..., :, None, :], _ZERO), axis=-3)
    visible = cover[..., :m, :] & ~hidden                                       # (..., M, 2)
    colour = label[:m] == jnp.arange(1, config.n_colours + 1)[:, None]          # (C, M)
    word = chain_or(jnp.where(colour[..., None], visible[..., None, :, :], _ZERO), axis=-2)
    return word[..., 0], word[..., 1]                                           # (..., C) x 2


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


def camera_row(config: Config, pose, robots_xy, events_xy, events_colour):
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


def _shift_right(word, s):
    """Logical right shift of 64-bit masks held as (lo, hi) uint32 words; 0 <= s < 64
    (a Python int or an int array). JAX keeps 64-bit integers off by default."""
    lo, hi = word
    s = jnp.asarray(s, jnp.uint32)
    big = s >= 32
    small = jnp.where(big, 0, s)
    carry = jnp.where(small == 0, 0, hi << jnp.where(small == 0, 1, 32 - small))
    lo_small = (lo >> small) | carry
    lo_big = hi >> jnp.where(big, s - 32, 0)
    return jnp.where(big, lo_big, lo_small), jnp.where(big, 0, hi >> small)


def _and(a, b):
    return a[0] & b[0], a[1] & b[1]


def _lowest_bit(word):
    """Index of the lowest set bit of a (lo, hi) mask (64 where none)."""
    lo, hi = word

    def ctz(x):
        return 31 - jax.lax.clz((x & (~x + 1)).astype(jnp.int32)).astype(jnp.int32)

    return jnp.where(lo != 0, ctz(lo), jnp.where(hi != 0, 32 + ctz(hi), 64))


def pack_row(row, n_colours: int = 3):
    """Per colour, a label row's pixels as 64-bit masks (lo, hi), each (..., C) uint32,
    the form `camera_masks` returns. row (..., W) labels (-1 none), W <= 63."""
    row = jnp.asarray(row, jnp.int32)
    w = row.shape[-1]
    # Two words of 32 pixels (padded with "no colour"), one integer sum each.
    halves = jnp.concatenate([row, jnp.full(row.shape[:-1] + (64 - w,), -1, jnp.int32)], axis=-1)
    halves = halves.reshape(row.shape[:-1] + (1, 2, 32))                       # (..., 1, 2, 32)
    bit = np.left_shift(np.uint32(1), np.arange(32, dtype=np.uint32))          # pixel j -> 2^(j % 32)
    mask = halves == jnp.arange(n_colours, dtype=jnp.int32)[:, None, None]     # (..., C, 2, 32)
    word = jnp.sum(jnp.where(mask, bit, _ZERO), axis=-1, dtype=jnp.uint32)      # (..., C, 2)
    return word[..., 0], word[..., 1]


def stimuli(row, n_colours: int = 3):
    """Per colour, the largest run of consecutive pixels and its centre pixel.

    row: (..., W) labels (-1 none), W <= 63. Returns (size (..., C) float32 px, centre
    (..., C) float32 pixel index; the image centre (W-1)/2 where the colour is absent).
    Ties: the leftmost run."""
    row = jnp.asarray(row, jnp.int32)
    w = row.shape[-1]
    # Lifting by 32 + 16 + ... + 1 reaches runs of 63 at most: a full 64-px row read 63.
    if w > 63:
        raise ValueError(f"camera_width={w} is out of range for stimuli: allowed <= 63")
    return mask_stimuli(pack_row(row, n_colours), w)


def mask_stimuli(word, w: int):
    """`stimuli` from per-colour pixel masks word = (lo, hi), each (...) uint32, of a row
    of w <= 63 pixels.

    No loop over pixels and no scan: y_n = "a run of n ones starts here" is built for
    n = 1, 2, 4, ..., 32 by shifted ANDs, and the longest run is found by binary lifting
    (add 32, 16, ..., 1 while some start survives); the surviving lowest bit is the
    leftmost longest run.
    """
    starts = [word]                                   # starts[k]: runs of 2**k ones
    for k in range(1, 6):
        starts.append(_and(starts[-1], _shift_right(starts[-1], 2 ** (k - 1))))
    full = np.uint32((1 << min(w, 32)) - 1), np.uint32((1 << max(w - 32, 0)) - 1)
    alive = (jnp.full(word[0].shape, full[0], jnp.uint32), jnp.full(word[1].shape, full[1], jnp.uint32))
    size = jnp.zeros(word[0].shape, jnp.int32)
    for k in range(5, -1, -1):
        trial = _and(alive, _shift_right(starts[k], size))
        ok = (trial[0] != 0) | (trial[1] != 0)
        alive = (jnp.where(ok, trial[0], alive[0]), jnp.where(ok, trial[1], alive[1]))
        size = jnp.where(ok, size + 2 ** k, size)
    first = _lowest_bit(alive)
    centre = jnp.where(size > 0, first + (size - 1) / 2.0, (w - 1) / 2.0)
    return size.astype(jnp.float32), centre.astype(jnp.float32)


def interval_stimuli(config: Config, pose, events_xy, events_colour):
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
    key = jnp.where(candidate, near[None, :], jnp.inf)                         # (C, M)
    nearest, pick = argmin_first(key, axis=1)
    found = jnp.isfinite(nearest)
    size = jnp.where(found, select(jnp.broadcast_to(count, key.shape), pick, axis=1), 0).astype(jnp.float32)
    centre = jnp.where(found, select(jnp.broadcast_to(first, key.shape), pick, axis=1) + (size - 1) / 2.0,
                       (w - 1) / 2.0)
    return size, centre.astype(jnp.float32)


def all_stimuli(config: Config, poses, events_xy, events_colour):
    """Camera stimuli of every robot: (size (R, C), centre (R, C))."""
    if config.camera == "interval":
        return jax.vmap(lambda p: interval_stimuli(config, p, events_xy, events_colour))(poses)
    if execution.current().camera == "kernel":
        # one kernel for the whole camera of the vmapped batch (camera_kernel.py); the plan
        # picks it on one GPU for large batches (it has no sharding rule)
        from .camera_kernel import arena_masks
        masks = arena_masks(config, poses, events_xy, events_colour, min_batch=1)
    else:
        masks = arena_camera_masks(config, poses, events_xy, events_colour)
    return mask_stimuli(masks, config.camera_width)


def arena_camera_masks(config: Config, poses, events_xy, events_colour):
    """`camera_masks` of every robot of one arena, poses (R, 3): (lo, hi), each (R, C)."""
    return jax.vmap(lambda p: camera_masks(config, p, poses[:, :2], events_xy, events_colour))(poses)


def ir_readings(config: Config, poses):
    """(R, 8) IR values of every robot through the Webots look-up table (linear
    interpolation, clamped at its ends). Sensors sit on the body's rim, one ray each, and
    see other robots and the walls, not events."""
    n = poses.shape[0]
    # Sensor directions: the constant headings rotated by each robot's heading (two
    # trigonometric calls per robot rather than per sensor).
    c, s = jnp.cos(poses[:, 2:3]), jnp.sin(poses[:, 2:3])                      # (R, 1)
    hc, hs = np.cos(IR_HEADINGS).astype(np.float32), np.sin(IR_HEADINGS).astype(np.float32)
    ux, uy = c * hc - s * hs, s * hc + c * hs                                   # (R, 8)
    origin = (poses[:, 0:1] + config.robot_radius * ux, poses[:, 1:2] + config.robot_radius * uy)  # (R, 8) x 2
    to_robots = ray_circle_distance(origin, (ux, uy), poses[:, :2], config.robot_radius)  # (R,8,R)
    own = jnp.eye(n, dtype=bool)[:, None, :]
    to_robots = jnp.where(own, jnp.inf, to_robots)
    to_wall = ray_wall_distance(origin, (ux, uy), config.arena_size / 2)
    dist = jnp.minimum(chain_min(to_robots, axis=-1), to_wall)
    if config.ir_table == "world":
        return lut_reading(dist, IR_WORLD_DISTANCE, IR_WORLD_VALUE)
    return lut_reading(dist)


def _table(distance, value):
    d = np.asarray(distance, np.float32)
    v = np.asarray(value, np.float32)
    slope = (np.diff(np.asarray(value, np.float64)) / np.diff(np.asarray(distance, np.float64))
             ).astype(np.float32)
    return d, v, slope


def lut_reading(dist, distance=IR_LUT_DISTANCE, value=IR_LUT_VALUE):
    """Webots look-up table by linear interpolation, clamped at both ends. dist in m;
    the table's knots `distance` (m) and readings `value` (default DESIGN.md's e-puck table).
    One multiply-add on the segment the distance falls in, chosen by a chain of selects
    over the knots passed: no float reduction (the same bits for any batch), no search
    and no gather (each a kernel of its own on a GPU)."""
    lut_d, lut_v, lut_slope = _table(distance, value)
    d = jnp.clip(dist, 0.0, lut_d[-1])
    out = lut_v[0] + lut_slope[0] * (d - lut_d[0])
    for k in range(1, len(lut_slope)):
        out = jnp.where(d >= lut_d[k], lut_v[k] + lut_slope[k] * (d - lut_d[k]), out)
    return out
