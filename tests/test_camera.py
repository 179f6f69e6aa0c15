"""The analysed camera row: pinhole widths, field of view, occlusion, orientation, runs."""
import functools
import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from mjxswarm import Config, sensing

CFG = Config(n_robots=2, n_events=3, horizon_s=3.2)
W = CFG.camera_width
CENTRE = (W - 1) / 2  # 25.5
# Independent of sensing.focal_px: the pinhole focal length from width and field of view.
F = (W / 2) / math.tan(CFG.camera_fov / 2)
CAM_X = CFG.camera_offset  # observer at the origin facing +x: camera at (0.03, 0)


@functools.lru_cache(maxsize=None)
def _row_fn(config):
    return jax.jit(functools.partial(sensing.camera_row, config))


def row(events, robots=(), pose=(0.0, 0.0, 0.0), config=CFG):
    """Labels seen by an observer at `pose` (its own centre is robots_xy[0])."""
    pose = np.asarray(pose, np.float32)
    robots_xy = np.asarray([pose[:2], *robots], np.float32).reshape(-1, 2)
    events = list(events) or [((100.0, 100.0), 0)]  # far away, behind nothing: unseen
    xy = np.asarray([e[0] for e in events], np.float32)
    colour = np.asarray([e[1] for e in events], np.int32)
    return np.asarray(_row_fn(config)(pose, robots_xy, xy, colour))


def stim(labels):
    size, centre = sensing.stimuli(jnp.asarray(labels))
    return np.asarray(size), np.asarray(centre)


def pinhole_width(distance, radius=CFG.event_radius):
    """Expected run width: the circle's tangent rays at +-asin(r/d) through the pinhole."""
    if distance <= radius:
        return W
    return min(W, 2 * F * math.tan(math.asin(radius / distance)))


@pytest.mark.parametrize("d", [0.06, 0.1, 0.2, 0.4, 0.8, 1.5, 2.2])
def test_event_straight_ahead_has_pinhole_width(d):
    labels = row([((CAM_X + d, 0.0), 1)])
    size, centre = stim(labels)
    assert abs(size[1] - pinhole_width(d)) <= 1.0, (d, size[1], pinhole_width(d))
    assert size[0] == size[2] == 0
    assert centre[1] == pytest.approx(CENTRE)  # symmetric about the optical axis
    # one contiguous run: every labelled pixel is part of it
    assert np.sum(labels == 1) == size[1]


def test_width_shrinks_with_distance():
    widths = [stim(row([((CAM_X + d, 0.0), 0)]))[0][0] for d in (0.1, 0.3, 0.9, 2.0)]
    assert widths == sorted(widths, reverse=True) and widths[0] > widths[-1]


def test_camera_inside_an_event_sees_nothing_of_it():
    # as renderers cull a closed cylinder's inside faces; both camera modes agree
    inside = ((CAM_X + 0.01, 0.005), 2)
    assert np.all(row([inside]) == -1)
    # ... but still sees another event beyond it
    size, _ = stim(row([inside, ((CAM_X + 0.5, 0.0), 0)]))
    assert size[0] > 0 and size[2] == 0
    pose = np.zeros(3, np.float32)
    s_i, _ = sensing.interval_stimuli(CFG, pose, np.asarray([inside[0]], np.float32),
                                      np.asarray([2], np.int32))
    assert float(s_i[2]) == 0


@pytest.mark.parametrize("bearing", [0.6, -0.6, 1.5, math.pi, -2.5])
def test_event_outside_field_of_view_is_not_seen(bearing):
    d = 0.5
    xy = (CAM_X + d * math.cos(bearing), d * math.sin(bearing))
    assert np.all(row([(xy, 0)]) == -1)


def test_event_at_edge_of_view_is_partly_seen():
    # centre just outside the half-FOV (0.42 rad) but its disc reaches into the view
    d, bearing = 0.3, CFG.camera_fov / 2 + 0.5 * math.asin(CFG.event_radius / 0.3)
    labels = row([((CAM_X + d * math.cos(bearing), d * math.sin(bearing)), 0)])
    size, centre = stim(labels)
    assert 0 < size[0] < pinhole_width(d)
    assert labels[0] == 0  # cut off at the left edge of the image


def test_left_is_low_pixels_right_is_high():
    left = row([((CAM_X + 0.5 * math.cos(0.25), 0.5 * math.sin(0.25)), 0)])
    right = row([((CAM_X + 0.5 * math.cos(-0.25), -0.5 * math.sin(0.25)), 0)])
    assert stim(left)[1][0] < CENTRE - 5
    assert stim(right)[1][0] > CENTRE + 5
    # bearing 0.25 rad lands at the pixel the pinhole puts it: u = f tan(0.25) left of centre
    assert stim(left)[1][0] == pytest.approx(CENTRE - F * math.tan(0.25), abs=1.0)


def test_orientation_follows_heading():
    # observer facing +y (heading pi/2): an event at +x is on its right (clockwise)
    pose = (0.0, 0.0, math.pi / 2)
    event = ((0.2, CAM_X + 0.5), 1)       # ahead and to the right
    size, centre = stim(row([event], pose=pose))
    assert size[1] > 0 and centre[1] > CENTRE
    event = ((-0.2, CAM_X + 0.5), 1)      # ahead and to the left
    size, centre = stim(row([event], pose=pose))
    assert size[1] > 0 and centre[1] < CENTRE


def test_robot_in_front_hides_event_wholly():
    event = ((CAM_X + 0.6, 0.0), 0)
    assert stim(row([event]))[0][0] > 0
    labels = row([event], robots=[(CAM_X + 0.3, 0.0)])
    assert np.all(labels == -1)  # grey robot is no colour


def test_robot_in_front_hides_event_partly():
    d = 0.6
    event = ((CAM_X + d, 0.0), 0)
    full = stim(row([event]))[0][0]
    # robot at 0.3 m offset sideways so its right edge lies on the event's centre line
    labels = row([event], robots=[(CAM_X + 0.3, 0.3 * math.tan(math.asin(0.037 / 0.3)))])
    size, centre = stim(labels)
    assert 0 < size[0] < full
    assert abs(size[0] - full / 2) <= 2   # about half is hidden
    assert centre[0] > CENTRE             # the right half remains


def test_robot_behind_event_does_not_hide_it():
    event = ((CAM_X + 0.3, 0.0), 2)
    full = stim(row([event]))[0][2]
    assert stim(row([event], robots=[(CAM_X + 0.6, 0.0)]))[0][2] == full


def test_far_robot_is_looked_over():
    # row 18 climbs 1 px above the axis: a 4.5 cm robot farther than ~1 m no longer occludes
    event = ((CAM_X + 2.0, 0.0), 1)
    full = stim(row([event]))[0][1]
    assert stim(row([event], robots=[(CAM_X + 0.5, 0.0)]))[0][1] == 0
    assert stim(row([event], robots=[(CAM_X + 1.4, 0.0)]))[0][1] == full


def test_nearer_event_occludes_farther_event():
    far, near = ((CAM_X + 1.0, 0.0), 0), ((CAM_X + 0.3, 0.0), 2)
    labels = row([far, near])
    size, _ = stim(labels)
    assert size[0] == 0 and size[2] == pytest.approx(pinhole_width(0.3), abs=1)


def test_observer_own_body_is_ignored():
    # the camera sits inside the observer's own body (offset 0.03 < radius 0.037)
    labels = row([((CAM_X + 0.5, 0.0), 0)])
    assert np.sum(labels == 0) > 0 and np.sum(labels == -1) > 0


# --- stimuli() on hand-made rows ---------------------------------------------------

def _hand_row(runs, w=W):
    r = np.full(w, -1, np.int32)
    for colour, start, stop in runs:
        r[start:stop] = colour
    return r


def test_stimuli_single_run():
    size, centre = stim(_hand_row([(0, 10, 20)]))
    assert size.tolist() == [10, 0, 0]
    assert centre.tolist() == [14.5, CENTRE, CENTRE]  # absent colours: image centre


def test_stimuli_largest_of_several_runs():
    size, centre = stim(_hand_row([(1, 0, 3), (1, 5, 14), (1, 20, 24), (2, 30, 31), (0, 40, 52)]))
    assert size.tolist() == [12, 9, 1]
    assert centre.tolist() == [45.5, 9.0, 30.0]


def test_stimuli_tie_takes_leftmost_run():
    size, centre = stim(_hand_row([(2, 30, 36), (2, 4, 10)]))
    assert size[2] == 6 and centre[2] == 6.5


def test_stimuli_adjacent_colours_are_separate_runs():
    size, centre = stim(_hand_row([(0, 0, 5), (1, 5, 12), (0, 12, 15)]))
    assert size.tolist() == [5, 7, 0]
    assert centre.tolist() == [2.0, 8.0, CENTRE]


def test_stimuli_full_row_and_empty_row():
    size, centre = stim(np.zeros(W, np.int32))
    assert size[0] == W and centre[0] == CENTRE
    size, _ = stim(np.full(W, -1, np.int32))
    assert size.tolist() == [0, 0, 0]


def test_stimuli_batched_rows():
    rows = np.stack([_hand_row([(0, 0, 4)]), _hand_row([(0, 10, 30)])])
    size, centre = stim(rows)
    assert size[:, 0].tolist() == [4, 20] and centre[:, 0].tolist() == [1.5, 19.5]


def test_stimuli_widest_row_across_word_boundary():
    # the widest row allowed (63 px): runs crossing pixel 32 and reaching the last pixel
    size, centre = stim(_hand_row([(2, 31, 33), (0, 20, 45), (1, 50, 63), (2, 0, 1)], w=63))
    # colour 2's pixels 31..32 are overwritten by colour 0's run: only pixel 0 remains
    assert size.tolist() == [25, 13, 1]
    assert centre.tolist() == [32.0, 56.0, 0.0]
    size, centre = stim(np.zeros(63, np.int32))
    assert size[0] == 63 and centre[0] == 31.0
    for start, stop in [(0, 40), (30, 63), (31, 33), (33, 63)]:
        size, centre = stim(_hand_row([(1, start, stop)], w=63))
        assert size[1] == stop - start and centre[1] == (start + stop - 1) / 2


def test_too_wide_camera_is_refused_when_configured():
    with pytest.raises(ValueError, match="camera_width=64"):
        Config(camera_width=64)
    with pytest.raises(ValueError, match="camera_width"):
        stim(np.zeros(64, np.int32))


# --- interval mode ------------------------------------------------------------------

def test_interval_mode_matches_occlusion_without_occluders():
    """One event, no other robots: both cameras agree within 1 px on size and centre."""
    rng = np.random.default_rng(0)
    n = 400
    pose = np.zeros(3, np.float32)
    dist = rng.uniform(0.05, 2.2, n)
    bearing = rng.uniform(-0.6, 0.6, n)
    xy = np.stack([CAM_X + dist * np.cos(bearing), dist * np.sin(bearing)], -1)[:, None, :]
    xy = xy.astype(np.float32)
    colour = rng.integers(0, 3, (n, 1)).astype(np.int32)
    occl = jax.jit(jax.vmap(lambda e, c: sensing.stimuli(
        sensing.camera_row(CFG, pose, pose[None, :2], e, c))))
    intv = jax.jit(jax.vmap(lambda e, c: sensing.interval_stimuli(CFG, pose, e, c)))
    s_o, c_o = map(np.asarray, occl(xy, colour))
    s_i, c_i = map(np.asarray, intv(xy, colour))
    assert np.max(np.abs(s_o - s_i)) <= 1
    seen = (s_o > 0) & (s_i > 0)
    assert seen.sum() > n / 2
    assert np.max(np.abs(c_o - c_i)[seen]) <= 1


def test_interval_mode_ignores_robots_but_occlusion_does_not():
    pose = np.zeros(3, np.float32)
    ev = np.asarray([[CAM_X + 0.6, 0.0]], np.float32)
    col = np.asarray([0], np.int32)
    robots = np.asarray([[0.0, 0.0], [CAM_X + 0.3, 0.0]], np.float32)
    s_i, _ = sensing.interval_stimuli(CFG, pose, ev, col)
    s_o, _ = sensing.stimuli(sensing.camera_row(CFG, pose, robots, ev, col))
    assert float(s_i[0]) > 0 and float(s_o[0]) == 0


def _ray_hits(bearing, half_width):
    """Per pixel, whether its ray (pixel centre) lies within bearing +- half_width (rad),
    in float64: the angular-width rule itself, independent of the code's projection."""
    u = W / 2 - (np.arange(W) + 0.5)
    angle = np.arctan(u / F)
    off = (angle - bearing + np.pi) % (2 * np.pi) - np.pi
    return np.abs(off) <= half_width, np.abs(np.abs(off) - half_width)


def test_pixels_covered_are_those_whose_rays_fall_in_the_angular_width():
    # one event at random bearings and distances (down to almost touching the camera):
    # every pixel agrees with the float64 angular test, except within 1e-4 rad of an edge
    rng = np.random.default_rng(7)
    r = CFG.event_radius
    checked = 0
    for _ in range(300):
        d = r * (1 + 10 ** rng.uniform(-3, 1.5))
        bearing = rng.uniform(-np.pi, np.pi)
        xy = (CAM_X + d * math.cos(bearing), d * math.sin(bearing))
        got = row([(xy, 1)]) == 1
        want, margin = _ray_hits(bearing, math.asin(r / d))
        wrong = got != want
        assert np.all(margin[wrong] < 1e-4), (d, bearing, np.nonzero(wrong))
        checked += want.sum()
    assert checked > 1000  # many covered pixels were compared


def test_camera_almost_touching_an_event_on_its_right_sees_it_on_the_right():
    # the event's right tangent wraps past straight back (half-width near 90 degrees);
    # the covered span still runs from its left edge to the image's right border
    d = CFG.event_radius * 1.002
    for bearing in (-1.64, -1.5, -1.3):
        xy = (CAM_X + d * math.cos(bearing), d * math.sin(bearing))
        labels = row([(xy, 2)])
        want, _ = _ray_hits(bearing, math.asin(CFG.event_radius / d))
        assert want[-1] and np.array_equal(labels == 2, want), (bearing, labels)
        mirrored = row([((xy[0], -xy[1]), 2)])                 # and on the left, the left
        assert np.array_equal(mirrored[::-1], labels)
