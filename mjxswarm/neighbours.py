"""Neighbour structure for large swarms: uniform grids over cell-sorted lists, read
through windows of fixed capacity.

With `Plan.neighbours = "grid"` (chosen by `execution.plan_for` for large robot counts),
the step finds each robot's neighbours through grids instead of looking at every robot
and event. Every interaction reads the same numbers as the all-pairs path and adds them
in the same order, so a step gives the same bits as the all-pairs step of the same
Config as long as nothing overflows (tests/test_neighbours.py checks every sensor
reading, contact push and credit on random scenes).

Each grid sorts its objects by cell once per step (`build`: one sort of cell-index keys;
each cell's objects in increasing index, and where each cell begins). A query reads a
window of span x span cells: for each of its `span` grid rows, the `span` consecutive
cells are contiguous in the sorted list, so the window row is one slice of `capacity`
slots (`window`, `read`). A capacity per window row rather than per cell pools the
cells' slack: a row of 3 cells holding 0.9 robots on average needs 12 slots, where
3 cells of their own would need 3 x 9.

- robots: one grid per step on the poses at the start of the step, cells of at least
  `Plan.comm_reach` (0.4 m, the paper's radio range); each robot's candidates are the
  robots in its 3 x 3 cells: reception (up to `Params.comm_range`) reads the first
  `Plan.radio_candidates` of them within the grid's reach, sorted by index (so that the
  order-fixed sums add the same terms in the same order). IR (rays of 0.144 m centre to
  centre) and the contact passes of the planar physics read the robots in the 2 x 2
  cells nearest each robot (with `Plan.near_candidates`, the CPU plan's default, only
  the first that many of them within `near_reach` at the step's start: `near`, so that
  the rays and passes do not run over the window's empty slots); an event's candidates (contact, credit, the respawn's
  clearance) are the robots in the 2 x 2 cells nearest it. Robots move at most 8 mm per
  step, far less than a cell, so a pair that comes into contact during the step was
  already among the candidates.
- the camera (only with a finite `Config.camera_range`): one grid of events and one of
  robots with cells of at least half of camera_range + 3 object radii, so that
  everything the camera can see lies in the 3 x 3 cells around its view cone; of those
  objects, those that pass a cheap test (within the range and the field of view's cone,
  a superset of those that cover a pixel of the row) are kept, the first
  `Plan.camera_candidates` of them, and the exact camera (occlusion among those) is
  computed on them (a view with more objects in it is counted as overflow). With
  `camera_range = inf` the camera stays the exact all-pairs one.

Overflow is counted, never silently dropped: objects beyond the capacity of any window
row of a grid (`overflow`: every window row, read or not, so at times too often, never
too rarely), objects in view beyond the camera's candidates, robots within the radio's
reach beyond its candidates, robots within IR reach beyond `Plan.near_candidates`,
events finishing in one step beyond `Plan.respawn_slots`
(only the first that many are drawn and placed, `finishing`: the others stay in place),
and a `Params.comm_range` larger than the grid's reach (then every robot counts one per
step: pairs may be missed). The run's total is the metric `neighbour_overflow` (0 for
an exact run).

No Python loop over robots or events: the static loops are over a window's rows, and
the grid's shapes depend on the counts only through array sizes.

For XLA's CPU backend (measured, docs/performance.md "The grid on the CPU plan"): values
read by many candidates (the sorted positions, cosines, ray origins, `first_bits`'
positions) are materialised (`numerics.materialise`, Plan.materialise), windows are read
by whole slices, and no scatter, sort op inside a row, prefix sum over many slots or
per-round unrolled loop is used (`first_bits`, `sort_rows`): a gather fused into its
consumer, a reduce-window cumsum and a sort call per row each cost more than the
arithmetic they serve.
"""
from __future__ import annotations

import dataclasses
import math
from typing import Callable, NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from . import camera as _camera
from .bitmask import ZERO, span_word
from .config import IR_HEADINGS, IR_LUT_DISTANCE, IR_WORLD_DISTANCE, IR_WORLD_VALUE, Config, Params
from .execution import Plan, plan_for
from .geometry import ray_wall_distance
from .state import S2, SimState
from .numerics import chain_all, chain_any, chain_min, chain_or, materialise, ordered_sum

# Where empty slots of a cell list point: a position far from everything (m).
FAR = 1.0e4
# Cells are this much larger than the reach they serve, so that float rounding of the
# cell index cannot put two objects within reach two cells apart.
_SLACK = 1e-4


@dataclasses.dataclass(frozen=True)
class Grid:
    """A uniform grid over the arena: `side` x `side` cells of `cell` m; objects within
    `reach` of each other are in neighbouring cells. Its queries read windows of `span`
    x `span` cells, each window row (`span` consecutive cells of a grid row, contiguous
    in the cell-sorted list) holding at most `capacity` objects."""
    side: int
    cell: float
    capacity: int
    half: float
    reach: float
    span: int = 2


def make_grid(extent: float, reach: float, capacity: int, span: int = 2) -> Grid:
    side = max(1, int(math.floor(extent / (reach * (1 + _SLACK)))))
    return Grid(side=side, cell=extent / side, capacity=int(capacity), half=extent / 2,
                reach=reach, span=span)


def _capacity(count: int, extent: float, area: float, cap: int, cells: int) -> int:
    """Objects per window row of `cells` cells covering `area` m^2: `cells` x the Plan's
    per-cell capacity, or from the mean count m in that area (uniform density):
    2 m + 6 sqrt(m) + 4 (robots gather at events), at most `count`."""
    if cap:
        return min(int(cap) * cells, count)
    mean = count * area / extent**2
    return int(min(count, math.ceil(2 * mean + 6 * math.sqrt(mean) + 4)))


def _sized(grid: Grid, count: int, extent: float, cap: int, span: int) -> Grid:
    """grid with windows of span x span cells and their rows' capacity for `count`
    objects."""
    cells = min(span, grid.side)
    return dataclasses.replace(grid, span=span, capacity=_capacity(
        count, extent, cells * grid.cell * grid.cell, cap, cells))


class Layout(NamedTuple):
    robots: Grid            # IR, contacts, events, respawn clearance: 2 x 2 windows
    radio: Grid             # the same cells, 3 x 3 windows (reception)
    radio_keep: int         # robots within the radio's reach kept per robot
    camera_robots: Grid | None   # None with a merged camera grid
    camera_events: Grid | None   # the camera's events, or (merged) its events and robots
    camera_keep: int        # nearest objects in view kept per robot
    respawn_keep: int       # events finishing in a step tested for clearance
    near_keep: int          # robots within IR reach kept per robot (0: the whole window)

    @property
    def camera_merged(self) -> bool:
        """Whether the camera's events and robots share one cell list (Plan.camera_grid)."""
        return self.camera_events is not None and self.camera_robots is None


def ir_reach(config: Config) -> float:
    """Largest centre distance at which an IR ray can hit another robot's body and read
    anything but free space: the body's rim, the table's last knot, the other body."""
    table = IR_WORLD_DISTANCE if config.ir_table == "world" else IR_LUT_DISTANCE
    return 2 * config.robot_radius + table[-1]


def layout(config: Config, plan: Plan) -> Layout:
    """The grids of `config` under `plan` (static: Python numbers only)."""
    extent = config.arena_size
    # radio within a cell (3 x 3 cells); IR, contacts (plus a step's motion, 2 x 8 mm) and
    # event contact within half a cell (2 x 2 cells)
    reach = max(plan.comm_reach, 2 * ir_reach(config), 2 * (2 * config.robot_radius + 0.02),
                2 * config.contact_distance)
    g = make_grid(extent, reach, 1)
    robots = _sized(g, config.n_robots, extent, plan.cell_capacity, 2)
    radio = _sized(g, config.n_robots, extent, plan.cell_capacity, 3)
    cam_r = cam_e = None
    keep = 0
    if math.isfinite(config.camera_range):
        # the view's bounding box (`_view_corner`) fits in 3 x 3 cells of half its width
        g = make_grid(extent, (config.camera_range + 3 * max(config.event_radius,
                                                             config.robot_radius)) / 2, 1)
        if plan.camera_grid == "merged":   # events first, then robots: one list
            cam_e = _sized(g, config.n_events + config.n_robots, extent, plan.cell_capacity, 3)
            slots = 3 * cam_e.capacity
        else:
            cam_e = _sized(g, config.n_events, extent, plan.cell_capacity, 3)
            cam_r = _sized(g, config.n_robots, extent, plan.cell_capacity, 3)
            slots = 3 * (cam_e.capacity + cam_r.capacity)
        keep = min(slots, plan.camera_candidates or 16)
    radio_keep = min(3 * radio.capacity, plan.radio_candidates or 16)
    respawn = min(config.n_events, plan.respawn_slots or max(16, -(-config.n_events // 32)))
    # compacting to as many slots as the window has would only add work
    near_keep = plan.near_candidates if plan.near_candidates < 2 * robots.capacity else 0
    return Layout(robots, radio, radio_keep, cam_r, cam_e, keep, respawn, near_keep)


def signature(config: Config, plan: Plan) -> str | None:
    """The grid's sizes under `plan` as text (cells, window rows' capacities, kept
    candidates): what of a plan can change a run's results, since a table that overflows
    drops other entries under other sizes (sweeps refuse to resume across a change of
    it). None on the all-pairs path."""
    if plan.neighbours != "grid":
        return None
    lay = layout(config, plan)
    parts = [f"cell {lay.robots.cell:.6g} m", f"robots {lay.robots.capacity}",
             f"radio {lay.radio.capacity} kept {lay.radio_keep}",
             f"near kept {lay.near_keep or 'all'}", f"respawn {lay.respawn_keep}"]
    if lay.camera_merged:
        parts.append(f"camera cell {lay.camera_events.cell:.6g} m, events and robots "
                     f"{lay.camera_events.capacity}, kept {lay.camera_keep}")
    elif lay.camera_events is not None:
        parts.append(f"camera cell {lay.camera_events.cell:.6g} m, events "
                     f"{lay.camera_events.capacity}, robots {lay.camera_robots.capacity}, "
                     f"kept {lay.camera_keep}")
    return "; ".join(parts)


def platform_signature(config: Config) -> str | None:
    """`signature` under the default plan of this process's platform (`plan_for`; the
    sizes depend on the platform only, not on the batch or device count): what sweeps and
    tuning runs record, to resume only under the sizes they began with."""
    return signature(config, plan_for(config, 1))


class Table(NamedTuple):
    order: jax.Array      # (N,) int32 the objects sorted by cell, each cell's in increasing index
    start: jax.Array      # (side * side + 1,) int32 where each cell's objects begin in
    #                       `order`; the last entry: N (an empty cell, for cells off the grid)


def _cells(grid: Grid, xy: jax.Array) -> tuple[jax.Array, jax.Array]:
    i = jnp.floor((xy + grid.half) / grid.cell).astype(jnp.int32)
    i = jnp.clip(i, 0, grid.side - 1)
    return i[..., 0], i[..., 1]


def build(grid: Grid, xy: jax.Array) -> Table:
    """The cell-sorted list of the objects at xy (N, 2): one sort of the keys
    cell * 2^b + index (unique, so any sort is the stable sort by cell), and where each
    cell begins (a prefix sum of the cells' counts; the empty last cell begins at N)."""
    n = xy.shape[0]
    ix, iy = _cells(grid, xy)
    cell = ix + grid.side * iy
    n_cells = grid.side * grid.side
    b = max(1, (n - 1).bit_length())
    if (n_cells << b) >= 2**31:
        raise ValueError(f"a grid of {n_cells} cells for {n} objects does not fit the "
                         "int32 sort key: allowed n_cells * 2^ceil(log2 n) < 2^31")
    keys = jax.lax.sort((cell << b) + jnp.arange(n, dtype=jnp.int32))
    order = keys & ((1 << b) - 1)
    count = jnp.zeros((n_cells + 1,), jnp.int32).at[cell].add(1)
    # computed once on CPUs: every window's slice reads it
    return Table(order, materialise(jnp.cumsum(count) - count))


def row_counts(grid: Grid, table: Table) -> jax.Array:
    """(side * (side - span + 1),) int32 the objects in every window row of the grid
    (`span` consecutive cells of a grid row; the rows at the grid's edge, with fewer
    cells, hold no more), grid row by grid row."""
    side, span = grid.side, min(grid.span, grid.side)
    x = np.arange(side - span + 1)
    lo = (x[None, :] + side * np.arange(side)[:, None]).reshape(-1)
    return table.start[lo + span] - table.start[lo]


def overflow(grid: Grid, table: Table) -> jax.Array:
    """() int32 the objects beyond the capacity of every window row of the grid
    (`row_counts`), whether or not a query read it: counted too often (windows overlap),
    never too rarely."""
    return jnp.sum(jnp.maximum(row_counts(grid, table) - grid.capacity, 0)).astype(jnp.int32)


class Window(NamedTuple):
    """The window rows read around P points: S rows of `capacity` slots each, laid end to
    end (K = S capacity)."""
    first: jax.Array      # (P, S) int32 where each window row begins in the sorted list
    valid: jax.Array      # (P, K) bool: the slot holds an object of its window row


def window(grid: Grid, table: Table, corner: tuple[jax.Array, jax.Array]) -> Window:
    """The span x span cells from corner (ix, iy) (P,) each (cells off the grid: none):
    for each of the `span` grid rows, the first `capacity` objects of its `span`
    consecutive cells (contiguous in the sorted list)."""
    ix, iy = corner
    n_cells = grid.side * grid.side
    lo = jnp.clip(ix, 0, grid.side - 1)
    hi = jnp.clip(ix + grid.span - 1, 0, grid.side - 1)
    across = (ix + grid.span - 1 >= 0) & (ix < grid.side)
    slot = np.arange(grid.capacity, dtype=np.int32)
    first, valid = [], []
    for dy in range(grid.span):       # static: the window's rows
        row = iy + dy
        inside = across & (row >= 0) & (row < grid.side)
        f = table.start[jnp.where(inside, lo + grid.side * row, n_cells)]
        count = table.start[jnp.where(inside, hi + 1 + grid.side * row, n_cells)] - f
        first.append(f)
        valid.append(slot < count[..., None])
    return Window(jnp.stack(first, -1), jnp.concatenate(valid, -1))


def sorted_values(table: Table, v: jax.Array, fill: float | int, pad: int) -> jax.Array:
    """(N + pad,) the values v (N,) in the cell-sorted order, `fill` beyond (so that a
    window row starting at N reads `pad` fills): windows' slots read it (`read`).
    Materialised on CPUs (else each consumer's entry redoes this gather too)."""
    return materialise(_pad(v[table.order], fill, pad))


def read(values: jax.Array, win: Window, fill: float | int) -> jax.Array:
    """(P, K) the sorted values (`sorted_values`, padded by at least a row's capacity) at
    the window's slots, `fill` where a slot is empty: one slice of `capacity` values per
    window row (a gather of whole rows: XLA's CPU backend runs a gather of single values
    fused into its consumer one element at a time)."""
    cap = win.valid.shape[-1] // win.first.shape[-1]
    rows = jax.vmap(jax.vmap(lambda f: jax.lax.dynamic_slice(values, (f,), (cap,))))(win.first)
    return jnp.where(win.valid, rows.reshape(win.valid.shape), fill)


def index(table: Table, win: Window, n: int) -> jax.Array:
    """(P, K) int32 the window's objects, n where a slot is empty."""
    cap = win.valid.shape[-1] // win.first.shape[-1]
    return read(_pad(table.order, n, cap), win, n)


def candidates(grid: Grid, table: Table, points: jax.Array, n: int,
               ordered: bool = True) -> jax.Array:
    """(P, 3 capacity) int32: the objects in the 3 x 3 cells around each of points (P, 2)
    (`grid.span` = 3), in increasing index when `ordered` (empty slots, index n, last).
    Every object within `grid.reach` of a point is among them (unless a window row
    overflowed), each once."""
    ix, iy = _cells(grid, points)
    out = index(table, window(grid, table, (ix - 1, iy - 1)), n)
    return jnp.sort(out, axis=-1) if ordered else out


def _view_corner(config: Config, grid: Grid, pose: jax.Array) -> tuple[jax.Array, jax.Array]:
    """(ix, iy) (R,) the lower-left cell of the 3 x 3 cells that hold every object the
    camera of pose (R, 3) can see within Config.camera_range.

    Such an object's centre lies in the view cone from the camera (half-angle fov / 2,
    radius camera_range + r) widened by its radius r. The cone's bounding box is at most
    camera_range + r wide along each axis (its apex and an arc of 0.84 rad); widened by r
    on each side it is at most camera_range + 3 r, no more than two cells: it lies in the
    3 x 3 cells from the cell of its lower-left corner. The box's lower edges come from
    the cosine and sine of the heading and the angle-sum rules (two transcendentals per
    robot, not six); their rounding (a few 1e-7) is far inside the margins (1e-3 rad on
    the half-angle, 1e-4 m on the corner)."""
    rad = max(config.event_radius, config.robot_radius)
    rho = config.camera_range + rad
    a = config.camera_fov / 2 + 1e-3
    ca, sa = np.float32(math.cos(a)), np.float32(math.sin(a))
    c, s = jnp.cos(pose[:, 2]), jnp.sin(pose[:, 2])
    cx = pose[:, 0] + config.camera_offset * c
    cy = pose[:, 1] + config.camera_offset * s
    # the cone holds the direction -x (heading within a of pi) where cos(h - pi) >= cos a
    lo_c = jnp.where(-c >= ca, -1.0, jnp.minimum(c * ca + s * sa, c * ca - s * sa))
    # and -y where cos(h + pi / 2) = -sin h >= cos a
    lo_s = jnp.where(-s >= ca, -1.0, jnp.minimum(s * ca - c * sa, s * ca + c * sa))
    x0 = cx + rho * jnp.minimum(lo_c, 0.0) - rad - 1e-4
    y0 = cy + rho * jnp.minimum(lo_s, 0.0) - rad - 1e-4
    ix, iy = _cells(grid, jnp.stack([x0, y0], axis=-1))
    top = max(grid.side - grid.span, 0)
    return jnp.minimum(ix, top), jnp.minimum(iy, top)


def _close_corner(grid: Grid, points: jax.Array):
    """(ix, iy) (P,) the lower-left cell of the 2 x 2 cells nearest each point (P, 2)."""
    frac = (points + grid.half) / grid.cell - 0.5
    start = jnp.clip(jnp.floor(frac).astype(jnp.int32), 0, max(grid.side - 2, 0))
    return start[..., 0], start[..., 1]


def close(grid: Grid, table: Table, points: jax.Array, n: int, ordered: bool = True) -> jax.Array:
    """(P, 2 capacity) the objects in the 2 x 2 cells nearest each point: every object
    within half a cell of it (unless a window row overflowed), each once; in increasing
    index when `ordered`."""
    out = index(table, window(grid, table, _close_corner(grid, points)), n)
    return jnp.sort(out, axis=-1) if ordered else out


def _pad(a: jax.Array, fill, count: int = 1) -> jax.Array:
    """a with `count` more entries, `fill`, from index len(a) (where empty slots point;
    a window row starting at len(a) reads `count` fills)."""
    return jnp.concatenate([a, jnp.full((count,) + a.shape[1:], fill, a.dtype)], axis=0)


class Block(NamedTuple):
    """Camera candidates: the objects of the 3 x 3 cells around each robot's view, with
    their positions read from the cell-sorted list's windows (slices, not one gather per
    entry)."""
    index: jax.Array    # (R, K) int32 object index, n where empty
    x: jax.Array        # (R, K) m, FAR where empty
    y: jax.Array


class Neighbours(NamedTuple):
    """One step's neighbour tables (one arena)."""
    radio: jax.Array            # (R, radio_keep) robots within a cell, increasing index
    robots: jax.Array           # (R, 2 cap) robots within half a cell (IR, contacts),
    #                             or (R, near_keep) those within `near_reach`
    events: jax.Array           # (M, 2 cap) robots within half a cell of each event
    table: Table                # the robot grid (for the respawn's clearance)
    cam_events: Block | None    # (R, Ke) camera candidates: events (merged camera grid:
    #                             (R, K) events and robots, robot i as index M + i)
    cam_robots: Block | None    # (R, Kr) camera candidates: robots (None when merged)
    overflow: jax.Array         # () int32 dropped entries of this step's tables
    layout: Layout              # static


def _camera_block(grid: Grid, table: Table, xy: jax.Array, corner) -> Block:
    """The objects xy (N, 2) of the 3 x 3 cells from corner, with their positions."""
    win = window(grid, table, corner)
    n, cap = xy.shape[0], grid.capacity
    return Block(index(table, win, n), read(sorted_values(table, xy[:, 0], FAR, cap), win, FAR),
                 read(sorted_values(table, xy[:, 1], FAR, cap), win, FAR))


def radio(lay: Layout, table: Table, xy: jax.Array) -> tuple[jax.Array, jax.Array]:
    """(R, radio_keep) each robot's other robots within the radio's reach, in increasing
    index (n where empty: last), and (R,) those beyond the kept ones. Of the 3 x 3 cells'
    robots, the first radio_keep within reach (`first_bits`), then sorted by index by
    ranks (`sort_rows`: no sort op, which XLA's CPU backend runs as a slow library call
    per row)."""
    grid = lay.radio
    ix, iy = _cells(grid, xy)
    kept, dropped = _within(grid, table, xy, (ix - 1, iy - 1), grid.reach, lay.radio_keep)
    return sort_rows(kept), dropped


def _within(grid: Grid, table: Table, xy: jax.Array, corner, reach: float,
            keep: int) -> tuple[jax.Array, jax.Array]:
    """(R, keep) int32 of the robots xy (R, 2) in the window from corner, each robot's
    first `keep` others (in the window's order) within `reach` m (n where empty), and (R,)
    int32 those within reach beyond them."""
    n = xy.shape[0]
    win = window(grid, table, corner)
    cand = index(table, win, n)                                                  # (R, K)
    dx = xy[:, 0:1] - read(sorted_values(table, xy[:, 0], FAR, grid.capacity), win, FAR)
    dy = xy[:, 1:2] - read(sorted_values(table, xy[:, 1], FAR, grid.capacity), win, FAR)
    reach = (reach * (1 + 1e-4)) ** 2
    within = (dx * dx + dy * dy <= reach) & (cand != jnp.arange(n)[:, None]) & (cand < n)
    slot, dropped = first_bits([within], keep)
    padded = jnp.concatenate([cand, jnp.full((n, 1), n, jnp.int32)], axis=-1)
    flat = (jnp.arange(n, dtype=jnp.int32)[:, None] * padded.shape[1] + slot).reshape(-1)
    return padded.reshape(-1)[flat].reshape(n, -1), dropped


def near_reach(config: Config) -> float:
    """Largest centre distance (m), at a step's start, at which a pair of robots can
    matter to the step's IR readings (`ir_reach`: the readings use the poses at the
    start) or contact passes (2 robot radii plus both robots' motion in a step and the
    passes' pushes, the 2 cm the robot grid's cells are sized by)."""
    return max(ir_reach(config), 2 * config.robot_radius + 0.02)


def near(config: Config, lay: Layout, table: Table, xy: jax.Array) -> tuple[jax.Array, jax.Array]:
    """(R, near_keep) int32 each robot's other robots within `near_reach` (n where
    empty), in the order of the 2 x 2 cells' window (IR and the contact passes take
    candidates in any order), and (R,) int32 those within reach beyond the kept ones:
    `close` with the robots out of reach dropped before the IR rays and contact passes
    run over them (the first near_keep by `first_bits`)."""
    grid = lay.robots
    return _within(grid, table, xy, _close_corner(grid, xy), near_reach(config), lay.near_keep)


def sort_rows(x: jax.Array) -> jax.Array:
    """x (R, L) int32 with each row sorted ascending, by ranks (an entry's rank: the
    entries below it, and equal ones before it) and a select per output: (R, L, L)
    compares, few ops (compile time), no sort op (XLA's CPU backend runs it as a library
    call per row)."""
    size = x.shape[-1]
    a, b = x[:, :, None], x[:, None, :]                          # (R, k, j)
    earlier = np.arange(size)[None, :] < np.arange(size)[:, None]
    rank = jnp.sum((b < a) | ((b == a) & earlier), axis=-1, dtype=jnp.int32)    # (R, L)
    at = rank[:, None, :] == np.arange(size, dtype=np.int32)[:, None]           # (R, out, k)
    return jnp.max(jnp.where(at, x[:, None, :], jnp.iinfo(jnp.int32).min), axis=-1)


def find(config: Config, lay: Layout, pose: jax.Array, events_xy: jax.Array) -> Neighbours:
    """The step's neighbour tables from the poses (R, 3) and events (M, 2) at its start."""
    r = pose.shape[0]
    xy = pose[:, :2]
    table = build(lay.robots, xy)
    kept, dropped = radio(lay, table, xy)
    if lay.near_keep:
        robots, beyond = near(config, lay, table, xy)
    else:
        robots = close(lay.robots, table, xy, r, ordered=False)
    ev = close(lay.robots, table, events_xy, r, ordered=False)
    lost = overflow(lay.robots, table) + overflow(lay.radio, table) + jnp.sum(dropped)
    if lay.near_keep:   # after the sum above, so that without it the program is as before
        lost = lost + jnp.sum(beyond)
    cam_e = cam_r = None
    if lay.camera_merged:
        both = jnp.concatenate([events_xy, xy], axis=0)                        # (M + R, 2)
        tb = build(lay.camera_events, both)
        corner = _view_corner(config, lay.camera_events, pose)
        cam_e = _camera_block(lay.camera_events, tb, both, corner)
        lost = lost + overflow(lay.camera_events, tb)
    elif lay.camera_events is not None:
        te = build(lay.camera_events, events_xy)
        tr = build(lay.camera_robots, xy)
        corner = _view_corner(config, lay.camera_events, pose)
        cam_e = _camera_block(lay.camera_events, te, events_xy, corner)
        cam_r = _camera_block(lay.camera_robots, tr, xy, corner)
        lost = lost + overflow(lay.camera_events, te) + overflow(lay.camera_robots, tr)
    return Neighbours(kept, robots, ev, table, cam_e, cam_r, lost, lay)


# ---------------------------------------------------------------- sense

def ir_readings(config: Config, poses: jax.Array, cand: jax.Array) -> jax.Array:
    """`ir.ir_readings` over the candidate robots cand (R, K) only: the same bits."""
    from .ir import lut_reading
    n = poses.shape[0]
    c, s = jnp.cos(poses[:, 2:3]), jnp.sin(poses[:, 2:3])
    hc, hs = np.cos(IR_HEADINGS).astype(np.float32), np.sin(IR_HEADINGS).astype(np.float32)
    ux, uy = c * hc - s * hs, s * hc + c * hs                                   # (R, 8)
    origin = (poses[:, 0:1] + config.robot_radius * ux, poses[:, 1:2] + config.robot_radius * uy)
    # computed once on CPUs: else each (ray, candidate) entry redoes them
    ux, uy, *origin = materialise(ux, uy, *origin)
    cx = _pad(poses[:, 0], FAR)[cand][:, None, :]                               # (R, 1, K)
    cy = _pad(poses[:, 1], FAR)[cand][:, None, :]
    # geometry.ray_circle_distance with each robot's own centres
    dx, dy = ux[..., None], uy[..., None]
    rx = cx - origin[0][..., None]
    ry = cy - origin[1][..., None]
    along = rx * dx + ry * dy
    dist2 = rx * rx + ry * ry
    r2 = jnp.asarray(config.robot_radius) ** 2
    disc = r2 - (dist2 - along**2)
    t = along - jnp.sqrt(jnp.maximum(disc, 0.0))
    inside = dist2 < r2
    hit = (disc >= 0.0) & (t >= 0.0)
    to_robots = jnp.where(inside, 0.0, jnp.where(hit, t, jnp.inf))              # (R, 8, K)
    other = (cand != jnp.arange(n)[:, None]) & (cand < n)
    to_robots = jnp.where(other[:, None, :], to_robots, jnp.inf)
    to_wall = ray_wall_distance(origin, (ux, uy), config.arena_size / 2)
    dist = jnp.minimum(chain_min(to_robots, axis=-1), to_wall)
    if config.ir_table == "world":
        return lut_reading(dist, IR_WORLD_DISTANCE, IR_WORLD_VALUE)
    return lut_reading(dist)


def _pairs(params: Params, positions: jax.Array, cand: jax.Array):
    """comms._pair_strength for the candidate pairs (R, K)."""
    px = _pad(positions[:, 0], FAR)[cand]
    py = _pad(positions[:, 1], FAR)[cand]
    dx = positions[:, None, 0] - px
    dy = positions[:, None, 1] - py
    r2 = dx * dx + dy * dy
    strength = jnp.minimum(1.0 / jnp.maximum(r2, 1e-12), params.saturation) / params.saturation
    other = (cand != jnp.arange(positions.shape[0])[:, None]) & (cand < positions.shape[0])
    return r2, strength, other


def hear(config: Config, params: Params, state: SimState, cand: jax.Array) -> jax.Array:
    """`comms.hear` over the candidate senders cand (R, K) (in increasing index, so the
    order-fixed sums add the same terms in the same order: the same bits)."""
    n_col = config.n_colours
    pos = state.pose[:, :2]
    r2, strength, other = _pairs(params, pos, cand)
    if config.emission == "sticky":
        packets = 1 + (state.fsm == S2).astype(jnp.int32)
        heard = (r2 < params.comm_range**2) & other
        copies = jnp.where(heard, _pad(packets, 0)[cand].astype(jnp.float32), 0.0)
        weight = copies * strength
        vectors = _pad(state.emission_colours, 0.0)[cand]                      # (R, K, C)
        total = ordered_sum(weight[:, :, None] * vectors, axis=1)
        count = ordered_sum(copies, axis=1)[:, None]
        return jnp.where(count > 1, total / jnp.maximum(count, 1.0), total)
    emission = _pad(state.emission, 0.0)[cand]                                  # (R, K)
    colour = _pad(state.chosen, -1)[cand]
    heard = (r2 <= params.comm_range**2) & other & (emission > 0)
    weight = jnp.where(heard, strength * emission, 0.0)
    onehot = (colour[:, :, None] == jnp.arange(n_col)).astype(jnp.float32)      # (R, K, C)
    return jnp.minimum(ordered_sum(weight[:, :, None] * onehot, axis=1), 1.0)


def comm_overflow(params: Params, lay: Layout, n_robots: int) -> jax.Array:
    """n_robots when Params.comm_range exceeds the grid's reach (pairs may be missed)."""
    return jnp.where(params.comm_range > lay.robots.reach, n_robots, 0).astype(jnp.int32)


def _in_view(config: Config, fwd, left, dist2, radius) -> jax.Array:
    """A superset of the objects (circles at camera-frame offsets fwd, left, squared
    distance dist2, radius) that cover a pixel of the camera row within
    Config.camera_range: near side within the range, and the circle within its radius of
    the field of view's cone (|left| <= fwd tan(a) + r / cos(a) holds for every circle
    meeting the cone, the apex's neighbourhood included), with margins for rounding; and
    every circle within 2 r + 1 cm (span_pixels' edge cases for a camera almost touching
    a circle)."""
    a = config.camera_fov / 2
    reach = (config.camera_range + radius) * (1 + 1e-4) + 1e-4
    cone = jnp.abs(left) <= fwd * np.float32(math.tan(a) * (1 + 1e-4)) \
        + radius * np.float32(1 / math.cos(a)) + 1e-4
    return (dist2 <= reach * reach) & (cone | (dist2 <= (2 * radius + 0.01) ** 2))


def first_bits(masks: list[jax.Array], keep: int) -> tuple[jax.Array, jax.Array]:
    """(R, keep) int32 the positions of the first `keep` True entries of the rows of the
    masks (R, K_i) laid end to end (K = sum K_i), in increasing order, K where there are
    fewer; and (R,) int32 the True entries beyond them. Through 32-bit words: each mask
    packed into ceil(K_i / 32) words (the bits materialised first on CPUs, so that the
    packing's reduction does not redo the masks' arithmetic); output j is the t-th set bit
    of the word whose prefix count brackets j, found by a binary search of popcounts, for
    all j at once: no prefix sum over K (XLA's CPU backend runs it as a quadratic
    reduce-window), no scatter, no sort, and few ops (compile time)."""
    words, base = [], []
    offset = 0
    for mask in masks:
        r, k = mask.shape
        nw = -(-k // 32)
        shift = np.uint32(1) << (np.arange(nw * 32, dtype=np.uint32) % 32)
        # materialised before the padding: a fusion ending in a pad runs element by element
        bits = materialise(jnp.where(mask, shift[:k], np.uint32(0)))
        if nw * 32 > k:
            bits = jnp.pad(bits, ((0, 0), (0, nw * 32 - k)))
        packed = jnp.sum(bits.reshape(r, nw, 32), axis=-1, dtype=jnp.uint32)
        words.append(packed)
        base += [offset + 32 * w for w in range(nw)]
        offset += k
    total = offset
    words = jnp.concatenate(words, axis=-1)                                      # (R, W)
    nw = words.shape[1]
    ones = jax.lax.population_count(words).astype(jnp.int32)
    before = [jnp.zeros_like(ones[:, 0])]
    for w in range(nw):            # static: the words' prefix counts (W is a handful)
        before.append(before[-1] + ones[:, w])
    count = before[-1]
    before = jnp.stack(before[:-1], axis=-1)                                     # (R, W)
    # output j lies in the word w with before[w] <= j < before[w] + ones[w]: its t-th bit
    j = np.arange(keep, dtype=np.int32)[:, None]                                # (L, 1)
    holds = (before[:, None, :] <= j) & (j < (before + ones)[:, None, :])       # (R, L, W)
    word = jnp.max(jnp.where(holds, words[:, None, :], np.uint32(0)), axis=-1)  # (R, L)
    t = j[:, 0] - jnp.max(jnp.where(holds, before[:, None, :], 0), axis=-1)
    start = jnp.max(jnp.where(holds, np.asarray(base, np.int32), 0), axis=-1)
    bit = jnp.zeros_like(t)
    for width in (16, 8, 4, 2, 1):   # the t-th set bit of the word: a binary search
        low = jax.lax.population_count(word & np.uint32((1 << width) - 1)).astype(jnp.int32)
        up = t >= low
        t = jnp.where(up, t - low, t)
        word = jnp.where(up, word >> np.uint32(width), word)
        bit = jnp.where(up, bit + width, bit)
    out = jnp.where(j[:, 0] < count[:, None], start + bit, total)
    # CPUs: computed once, else every gather through these positions redoes the search
    return materialise(out), jnp.maximum(count - keep, 0)


def camera_masks(config: Config, lay: Layout, pose: jax.Array, events_xy: jax.Array,
                 events_colour: jax.Array, cand_e: Block,
                 cand_r: Block | None) -> tuple[tuple[jax.Array, jax.Array], jax.Array]:
    """`camera.arena_camera_masks` from the camera candidates: ((lo, hi) each (R, C),
    dropped (R,) int32, each robot's objects in view beyond the `camera_keep` kept; a
    view with none dropped is exact). cand_r None: cand_e holds events and robots (a
    merged camera grid, robot i as index M + i).

    A cheap test (`_in_view`: a superset of the objects that cover a pixel) over the
    candidates, the first `camera_keep` passing it kept (`first_bits`), and the exact
    camera among those: objects that cover no pixel can neither show nor hide anything.
    An object beyond the kept ones is counted even where the exact test would not have
    kept it (counted too often, never too rarely). The masks do not depend on the order
    of the kept objects (occlusion compares depth keys; the ORs are exact in any order)."""
    m, r = events_xy.shape[0], pose.shape[0]
    # computed once on CPUs: else each candidate's entry redoes the cosine and sine
    c, s = materialise(jnp.cos(pose[:, 2:3]), jnp.sin(pose[:, 2:3]))

    def rough(block, radius, real):
        fwd, left, dist2, _, _, _ = _camera.circles_seen_from(
            config, pose[:, 0:1], pose[:, 1:2], c, s, block.x, block.y, radius)
        return _in_view(config, fwd, left, dist2, radius) & real
    if cand_r is None:
        k = cand_e.index.shape[1]
        is_event = cand_e.index < m
        radius = jnp.where(is_event, np.float32(config.event_radius),
                           np.float32(config.robot_radius))
        real = (cand_e.index < m + r) & (cand_e.index != (m + jnp.arange(r))[:, None])
        slot, dropped = first_bits([rough(cand_e, radius, real)], lay.camera_keep)   # (R, L)
        rows = jnp.arange(r, dtype=jnp.int32)[:, None]

        def take(name, fill):   # flat gathers: take_along_axis's index pairs cost more on CPUs
            v = getattr(cand_e, name).reshape(-1)[rows * k + jnp.minimum(slot, k - 1)]
            return jnp.where(slot < k, v, fill)
        sx, sy, obj = take("x", FAR), take("y", FAR), take("index", m + r)
        event, robot = obj < m, (obj >= m) & (obj < m + r)
    else:
        ke, kr = cand_e.index.shape[1], cand_r.index.shape[1]
        slot, dropped = first_bits(
            [rough(cand_e, np.float32(config.event_radius), cand_e.index < m),
             rough(cand_r, np.float32(config.robot_radius),
                   (cand_r.index < r) & (cand_r.index != jnp.arange(r)[:, None]))],
            lay.camera_keep)                                                     # (R, L)
        event = slot < ke
        robot = (slot >= ke) & (slot < ke + kr)
        rows = jnp.arange(r, dtype=jnp.int32)[:, None]

        def take(name, fill):   # flat gathers: take_along_axis's index pairs cost more on CPUs
            e = getattr(cand_e, name).reshape(-1)[rows * ke + jnp.minimum(slot, ke - 1)]
            o = getattr(cand_r, name).reshape(-1)[rows * kr + jnp.clip(slot - ke, 0, kr - 1)]
            return jnp.where(event, e, jnp.where(robot, o, fill))
        sx, sy, obj = take("x", FAR), take("y", FAR), take("index", m)
    return _kept_masks(config, pose, c, s, events_colour, sx, sy, obj, event, robot), \
        dropped.astype(jnp.int32)


def _kept_masks(config: Config, pose: jax.Array, c: jax.Array, s: jax.Array,
                events_colour: jax.Array, sx: jax.Array, sy: jax.Array, obj: jax.Array,
                event: jax.Array, robot: jax.Array) -> tuple[jax.Array, jax.Array]:
    """The exact camera's (lo, hi) masks (R, C) among each robot's kept objects (R, L):
    positions sx, sy (m), obj the event's index where `event`, robot marks kept robots
    (neither: an empty slot)."""
    m = events_colour.shape[0]
    radius = jnp.where(event, np.float32(config.event_radius), np.float32(config.robot_radius))
    top = jnp.where(event, np.float32(config.event_height), np.float32(config.robot_height))
    label = jnp.where(event, _pad(jnp.asarray(events_colour, jnp.int32), -1)[
        jnp.where(event, obj, m)] + 1, 0)
    circles = _camera.circles_seen_from(config, pose[:, 0:1], pose[:, 1:2], c, s, sx, sy, radius)
    own = (sx - pose[:, 0:1]) ** 2 + (sy - pose[:, 1:2]) ** 2
    is_self = robot & (own < config.robot_radius**2)
    excluded = (circles[5] & event) | is_self | ~(event | robot) \
        | (circles[4] > config.camera_range)
    seen, key = _camera.object_keys(config, circles, top, label, excluded)        # (R, L)
    first, last = _camera.span_pixels(config, circles, radius)
    key, start, stop = materialise(key, jnp.where(seen, first, 0), jnp.where(seen, last + 1, 0))
    nearer = key[..., None, :] < key[..., :, None]          # (R, Lk, Lj): j nearer than k
    colour = label[:, None, :] == jnp.arange(1, config.n_colours + 1)[:, None]   # (R, C, L)
    out = []
    for offset in (0, 32):   # the mask's low and high words; ORs: exact in any order
        word = span_word(start, stop, offset)
        hidden = chain_or(jnp.where(nearer, word[..., None, :], ZERO), axis=-1)
        visible = word & ~hidden
        out.append(chain_or(jnp.where(colour, visible[..., None, :], ZERO), axis=-1))
    return out[0], out[1]


# ---------------------------------------------------------------- act and physics

def contact_pairs(cand: jax.Array) -> tuple[Callable[[jax.Array], jax.Array], jax.Array,
                                             jax.Array]:
    """The candidate pairs cand (R, K) as `physics.planar.contact_passes` takes them:
    (partner, pair, order): the same pushes over those pairs only (fixed-point sums,
    exact in any order), so the same bits as all pairs."""
    n = cand.shape[0]
    me = jnp.arange(n)[:, None]
    pair = (cand != me) & (cand < n)
    order = jnp.sign(me - cand).astype(jnp.float32)
    return (lambda v: _pad(v, FAR)[cand]), pair, order


# ---------------------------------------------------------------- events

def contacts(config: Config, positions: jax.Array, events_xy: jax.Array,
             cand: jax.Array) -> tuple[jax.Array, jax.Array]:
    """Robot-event contact over each event's candidate robots cand (M, K):
    (contact (M, K), d2 (M, K))."""
    dx = _pad(positions[:, 0], FAR)[cand] - events_xy[:, None, 0]
    dy = _pad(positions[:, 1], FAR)[cand] - events_xy[:, None, 1]
    d2 = dx * dx + dy * dy
    return (d2 < config.contact_distance**2) & (cand < positions.shape[0]), d2


def worker(contact: jax.Array, d2: jax.Array, cand: jax.Array) -> jax.Array:
    """(M,) the nearest robot in contact, the lowest index among equals, as
    `events.process`'s arg-min over all robots (0 where none is in contact). Candidates in
    any order: the minimum distance, then the smallest index at it."""
    key = jnp.where(contact, d2, jnp.inf)
    best = chain_min(key, axis=1)
    at = contact & (key == best[:, None])
    who = chain_min(jnp.where(at, cand, jnp.iinfo(jnp.int32).max), axis=1)
    return jnp.where(chain_any(contact, axis=1), who, 0)


def finishing(lay: Layout, done: jax.Array) -> jax.Array:
    """(S,) int32 the first `respawn_keep` events with done (M,) set, in increasing
    index (M where there are fewer): only these few are drawn and tested for the
    respawn's clearance (those beyond them: `respawn_overflow`). One sort of M keys (a
    single library call on CPUs, few ops: `first_bits`'s words and rounds cost 1 s of
    compile here)."""
    m = done.shape[0]
    keys = jnp.where(done, jnp.arange(m, dtype=jnp.int32), m)
    return jax.lax.sort(keys)[: lay.respawn_keep]


def respawn_overflow(lay: Layout, completed: jax.Array) -> jax.Array:
    """() int32 the events finished in a step (`completed`) beyond `finishing`'s slots,
    which stayed in place."""
    return jnp.maximum(completed - lay.respawn_keep, 0).astype(jnp.int32)


def clear_of_robots(config: Config, lay: Layout, table: Table, positions: jax.Array,
                    x: jax.Array, y: jax.Array) -> jax.Array:
    """Respawn candidates (M, K) clear of every robot's contact disc, over the robots
    in the grid cells around each candidate (robots at `positions`, the table built at
    the step's start: they moved far less than a cell since; empty slots hold FAR)."""
    x, y = materialise(x, y)     # CPUs: else each (candidate, robot) entry redoes them
    pts = jnp.stack([x, y], axis=-1).reshape(-1, 2)                              # (M K, 2)
    grid = lay.robots
    win = window(grid, table, _close_corner(grid, pts))

    def near_values(v):
        return read(sorted_values(table, v, FAR, grid.capacity), win, FAR).reshape(x.shape + (-1,))
    d2 = (x[..., None] - near_values(positions[:, 0])) ** 2 + \
        (y[..., None] - near_values(positions[:, 1])) ** 2                      # (M, K, J)
    return chain_all(d2 >= config.contact_distance**2, axis=-1)


def credit(n_robots: int, n_colours: int, who: jax.Array, colour: jax.Array,
           done: jax.Array) -> jax.Array:
    """(R, C) events credited to each robot per colour (integer scatter-add: exact)."""
    return jnp.zeros((n_robots, n_colours), jnp.int32).at[who, colour].add(
        done.astype(jnp.int32), mode="drop")


__all__ = ["Grid", "Layout", "Neighbours", "Table", "Window", "layout", "signature", "platform_signature", "build", "overflow",
           "row_counts", "window", "read", "sorted_values", "index", "candidates", "find",
           "near", "near_reach", "ir_readings", "hear", "camera_masks", "contact_pairs", "contacts", "worker",
           "clear_of_robots", "finishing", "respawn_overflow", "credit", "comm_overflow", "ir_reach", "close", "make_grid"]
