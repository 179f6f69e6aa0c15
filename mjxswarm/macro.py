"""Macroscopic model of the swarm: a Markov chain over the fractions of robots in each
FSM state, with rates derived from the Config's geometry and the Params.

The documented equivalent of a `Config(backend="macro")`: `evaluate(config, params)` takes
the same `Config` and `Params` as `sim.simulate` and returns the same metric names
(`tasks`, `tasks_per_min`, `distance_m`, `distance_per_task`, `one_minus_d_per_n`,
`frac_s1`, `frac_s2`, `frac_s3`), as expectations over runs instead of one row per run.
It is jittable, differentiable and vmappable over Params (a batch (S,) of Params gives
arrays (S,)); `trajectory` gives the state fractions over time. Equations, derivations,
assumptions and validation: docs/macroscopic.md.

Compartments (fractions of the R robots, summing to 1):
    d   S1, waiting out `search_delay` steps before any choice
    a   S1, fresh search at a new place: one turn on the spot sees every event around
    b   S1, "stuck": a full turn found nothing to respond to; leaves when an event
        respawns in range, when a sigmoid response fires on a far event, or when
        adaptation lowers the threshold enough
    g   S2, travelling to the chosen event
    c   S3, processing an event that will be credited
    u   S3, processing an event another robot is processing too (lost race, no credit)
Each compartment carries the mean thresholds of its robots (preferred colour and the
others, for specialisation), so that adaptation is a mean-field ODE that moves with the
robots between states.
"""
from __future__ import annotations

import dataclasses
import functools
import math
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from .config import Config, Params

# Metric names shared with the simulation (metrics.METRICS' first eight).
METRICS = ("tasks", "tasks_per_min", "distance_m", "distance_per_task", "one_minus_d_per_n",
           "frac_s1", "frac_s2", "frac_s3")
COMPARTMENTS = ("d", "a", "b", "g", "c", "u")


@dataclasses.dataclass(frozen=True)
class Options:
    """Static numerics of the macroscopic model (hashable, like Config).

    step_s: integration step of the chain (s); positions: Gauss-Legendre nodes per axis
    over a quadrant of the spawn square for the average over robot positions (walls);
    loss_rate: hazard (1/s) of losing the target in S2 for reasons the geometry below does
    not model (the IR avoidance at walls and robots turning the robot away, occlusion by
    moving robots). It is the model's one fitted constant (docs/macroscopic.md: fitted on
    2 of the 42 validation settings, validated on the other 40)."""

    step_s: float = 1.0
    positions: int = 3
    loss_rate: float = 0.0

    def __post_init__(self) -> None:
        for name in ("step_s", "loss_rate"):
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v)
                    and v >= (0 if name == "loss_rate" else 1e-6)):
                raise ValueError(f"Options.{name}={v!r} is out of range: allowed a finite "
                                 f"number {'>= 0' if name == 'loss_rate' else '> 0'}")
        if not (isinstance(self.positions, int) and not isinstance(self.positions, bool)
                and 1 <= self.positions <= 8):
            raise ValueError(f"Options.positions={self.positions!r} is out of range: "
                             "allowed an integer 1..8")


class Geometry(NamedTuple):
    """Static (numpy) geometry from a Config, for K pixel-width intervals and P robot
    positions. Width w (px) of an event at centre distance D from the robot:
    w(D) = 2 f r / sqrt((D - offset)^2 - r^2), f = (W/2) / tan(fov/2)."""
    w_lo: np.ndarray        # (K,) interval [k, k+1] px of the event's pinhole width
    d_mid: np.ndarray       # (K,) robot-centre distance at the interval's middle (m)
    area: np.ndarray        # (P, K) spawn area (m^2) around position p whose events have width in interval k
    pos_weight: np.ndarray  # (P,) weights of the positions (sum 1)
    spawn_area: float       # m^2
    arena_area: float       # m^2 (robot centres)


def _width_to_distance(config: Config, w):
    f = (config.camera_width / 2) / math.tan(config.camera_fov / 2)
    r = config.event_radius
    return config.camera_offset + np.sqrt((2 * f * r / np.maximum(w, 1e-9)) ** 2 + r * r)


@functools.lru_cache(maxsize=64)
def geometry(config: Config, positions: int = 3) -> Geometry:
    """Per-position areas of the annuli of equal pixel width, clipped to the spawn square
    (numerically: 720 angles and 8 radii per annulus). Robots are assumed uniform over
    the spawn square: they search where they processed their last event."""
    k = np.arange(config.camera_width, dtype=np.float64)
    half = config.arena_size / 2 - config.spawn_margin
    # distance edges: width k+1 (near) .. k (far; k = 0 is infinitely far)
    near = _width_to_distance(config, k + 1)
    far = np.where(k == 0, 10 * config.arena_size, _width_to_distance(config, np.maximum(k, 1e-9)))
    g, gw = np.polynomial.legendre.leggauss(positions)
    nodes = (g + 1) / 2 * half                      # quadrant [0, half]
    weights = gw / 2
    px, py = np.meshgrid(nodes, nodes, indexing="ij")
    pw = np.outer(weights, weights).ravel()
    pos = np.stack([px.ravel(), py.ravel()], axis=-1)            # (P, 2)
    ang = (np.arange(720) + 0.5) * (2 * np.pi / 720)
    u = np.stack([np.cos(ang), np.sin(ang)], axis=-1)            # (A, 2)
    t = (np.arange(8) + 0.5) / 8
    area = np.zeros((len(pos), len(k)))
    for j in range(len(k)):
        radii = near[j] + (far[j] - near[j]) * t                 # (8,)
        pts = pos[:, None, None, :] + radii[None, :, None, None] * u[None, None, :, :]
        inside = np.all(np.abs(pts) <= half, axis=-1).mean(axis=-1)   # (P, 8) arc share
        area[:, j] = (inside * 2 * np.pi * radii).mean(axis=-1) * (far[j] - near[j])
    d_mid = _width_to_distance(config, k + 0.5)
    return Geometry(k, d_mid, area, pw, (2 * half) ** 2, config.arena_size ** 2)


def _rim_speed(config: Config, steps_per_s):
    return steps_per_s * (2 * math.pi / 1000.0) * config.wheel_radius


def response(config: Config, params: Params, count, threshold):
    """P(respond) to a stimulus of `count` px (eq. 2 on sigma' = count (1 + beta), the
    simulation's `policy.response_probability` rule; `_pass_response` applies the same
    rule to u = theta / (1 + beta)): sigmoid(n (ln s - ln theta)), or
    [s > theta] for n = inf; 0 for s = 0 unless zero_threshold_responds and theta <= 0."""
    s = count * (1.0 + params.beta)
    det = jnp.isinf(params.steepness)
    n = jnp.where(det, 1.0, params.steepness)
    p = jax.nn.sigmoid(n * (jnp.log(jnp.maximum(s, 1e-30)) - jnp.log(jnp.maximum(threshold, 1e-30))))
    p = jnp.where(det, (s > threshold).astype(p.dtype), p)
    p = jnp.where(s > 0, p, 0.0)
    if config.zero_threshold_responds:
        p = jnp.where(threshold <= 0, 1.0, p)
    return p


class Search(NamedTuple):
    p_find: jax.Array      # P(a fresh search responds within one turn)
    t_find: jax.Array      # E[time to respond; responded in the turn] (s), unconditional part
    cover: jax.Array       # posterior (stuck) mean of sum_k area_k q_k (m^2): respawn catchment
    hazard_sig: jax.Array  # stuck robots' residual response hazard (1/s), sigmoid rules
    dist: jax.Array        # mean distance of the chosen event (m)
    dist2: jax.Array       # mean squared distance (m^2)
    share_pref: jax.Array  # share of choices of the preferred colour
    fragile: jax.Array     # share of choices narrower than twice the lost threshold
    lam: jax.Array         # (P,) expected responding events per turn


# Effective thresholds u = theta / (1 + beta) (a sigmoid of ln s - ln theta depends on
# theta / (1 + beta) only) are tabulated on a per-setting grid of G nodes u0 + j du: unit
# steps from below the lowest threshold for the deterministic rule (count > u depends on
# floor(u) only, so integer nodes are exact), even steps over the range the thresholds
# can reach for the sigmoid (one node, the exact theta, where no rule moves them).
G_NODES = 33
FRAGILE = 4.0


class Tables(NamedTuple):
    """Per-setting tables over the effective threshold grid u_j = u0 + j du (G nodes)."""
    u0: jax.Array
    du: jax.Array
    cov: jax.Array      # (G, P) sum_k area_pk q_k(u): expected responding area (m^2)
    tilt: jax.Array     # (G, P) sum_k area_pk g_k e^-g_k, g = -ln(1 - q)
    moments: jax.Array  # (G, 4) position-averaged sum_k area_k q_k d_k^j, j = 0, 1, 2; and over fragile widths


BEARINGS = 3


def _magnification(config: Config):
    """Pinhole magnification 1 / cos^2(b) at the middles of BEARINGS equal bins of
    bearing over half the field of view."""
    b = (np.arange(BEARINGS) + 0.5) / BEARINGS * config.camera_fov / 2
    return 1.0 / np.cos(b) ** 2


def _pass_response(config, params, geo, u, n_view):
    """(G, K) log-miss g and response q = 1 - e^-g of an event whose width lies in interval
    k during one pass through the field of view (n_view images), for effective thresholds
    u (G,), with occlusion by robots."""
    counts = jnp.arange(config.camera_width + 1, dtype=jnp.float32)
    det = jnp.isinf(params.steepness)
    n = jnp.where(det, 1.0, params.steepness)
    lu = jnp.log(jnp.maximum(u, 1e-30))[:, None]
    lc = jnp.asarray(np.log(np.maximum(np.arange(config.camera_width + 1), 1e-30)), jnp.float32)
    f_int = jax.nn.sigmoid(n * (lc[None, :] - lu))
    f_int = jnp.where(det, (counts[None, :] > u[:, None]).astype(jnp.float32), f_int)
    f_int = jnp.where(counts[None, :] > 0, f_int, 0.0)
    if config.zero_threshold_responds:
        f_int = jnp.where(u[:, None] <= 0, 1.0, f_int)
    # count = floor(w) + Bernoulli(frac(w)) (pixel grid offset uniform), so the response to
    # a width w is f_int interpolated linearly at w; off-axis the pinhole magnifies the
    # width by 1 / cos^2(bearing): the pass is split into BEARINGS equal bearing bins
    k = config.camera_width
    gsum = 0.0
    for m in _magnification(config):
        x = np.minimum((np.arange(k) + 0.5) * m, k - 1e-3)
        i0 = np.floor(x).astype(np.int32)
        fr = jnp.asarray(x - i0, jnp.float32)
        f_eff = f_int[:, i0] * (1 - fr) + f_int[:, i0 + 1] * fr
        gsum = gsum - jnp.log1p(-jnp.clip(f_eff, 0.0, 1.0 - 1e-7))
    gq = n_view / BEARINGS * gsum
    # robots (grey) hide events: each other robot subtends 2 r_b / D; looked over beyond the
    # distance where a row ray passes over a robot's top
    rho_r = (config.n_robots - 1) / geo.arena_area
    climb = 1.0 / ((config.camera_width / 2) / math.tan(config.camera_fov / 2))
    over = (config.robot_height - config.camera_z) / max(climb, 1e-9)
    depth = np.minimum(np.maximum(geo.d_mid - config.camera_offset, 0.0), over)
    visible = np.exp(-rho_r * 2 * config.robot_radius * depth).astype(np.float32)
    # events wider than the perform threshold are where the robot already is (S3)
    keep = ((jnp.asarray(geo.w_lo, jnp.float32) + 1.0) <= params.perform_threshold + 1.0)
    q = -jnp.expm1(-gq)
    vis = jnp.where(keep, jnp.asarray(visible), 0.0)[None, :]
    # a hidden event draws nothing (quenched over the turns: the robot does not move)
    return gq, q, vis


def threshold_range(config: Config, params: Params):
    """(low, high) thresholds the robots' mean thresholds can reach in a run."""
    adapting = params.delta_theta > 0
    spec = (params.spec_down > 0) | (params.spec_up > 0)
    floor = jnp.minimum(params.theta, params.lost_threshold)
    low = jnp.where(adapting | spec, floor, params.theta)
    high = jnp.where(spec, jnp.maximum(params.theta, float(config.camera_width)),
                     jnp.where(adapting, jnp.maximum(params.theta, params.lost_threshold)
                               + 4.0 * jnp.maximum(params.theta_up, 1.0), params.theta))
    return low, high


def tables(config: Config, params: Params, geo: Geometry, n_view) -> Tables:
    low, high = threshold_range(config, params)
    lo_u, hi_u = low / (1 + params.beta), high / (1 + params.beta)
    det = jnp.isinf(params.steepness)
    u0 = jnp.where(det, jnp.maximum(jnp.floor(lo_u) - 1.0, 0.0), jnp.maximum(lo_u - 1.0, 0.0))
    du = jnp.where(det, 1.0, jnp.maximum((hi_u - u0) / (G_NODES - 1), 1e-3))
    u = u0 + jnp.arange(G_NODES, dtype=jnp.float32) * du
    gq, q_raw, vis = _pass_response(config, params, geo, u, n_view)     # (G, K)
    q = q_raw * vis
    area = jnp.asarray(geo.area, jnp.float32)                           # (P, K)
    cov = q @ area.T
    tilt = (vis * gq * (1.0 - q_raw)) @ area.T
    w_area = jnp.asarray(geo.pos_weight @ geo.area, jnp.float32)       # (K,)
    d = jnp.asarray(geo.d_mid, jnp.float32)
    # "fragile" choices: widths under FRAGILE times the lost threshold (docs/macroscopic.md)
    fragile = ((jnp.asarray(geo.w_lo, jnp.float32) + 0.5) < FRAGILE * params.lost_threshold)
    basis = jnp.stack([w_area, w_area * d, w_area * d * d, w_area * fragile], axis=-1)  # (K, 4)
    return Tables(u0, du, cov, tilt, q @ basis)


def _lookup(params, tab: Tables, theta):
    """Table rows at the threshold theta: exact integer node for the deterministic rule,
    linear interpolation for the sigmoid; clamped to the grid."""
    u = theta / (1.0 + params.beta)
    det = jnp.isinf(params.steepness)
    # floor with a tolerance: mean thresholds mixed from equal values may come back an ulp
    # below them (5 -> 4.9999995 would jump a whole pixel)
    pos = jnp.clip((jnp.where(det, jnp.floor(u + 1e-3), u) - tab.u0) / tab.du, 0.0, G_NODES - 1.0)
    i0 = jnp.clip(jnp.floor(pos), 0, G_NODES - 2).astype(jnp.int32)
    t = pos - i0
    return tuple(a[i0] * (1 - t) + a[i0 + 1] * t for a in (tab.cov, tab.tilt, tab.moments))


def search(config: Config, params: Params, geo: Geometry, tab: Tables, theta_pref, theta_other,
           density_scale, t_scan) -> Search:
    """A searching robot's chances over one turn on the spot among Poisson events (M over
    the spawn square, colours uniform), averaged over robot positions (walls clip)."""
    c = config.n_colours
    rho_c = config.n_events / geo.spawn_area / c * density_scale
    cov_p, tilt_p, mom_p = _lookup(params, tab, theta_pref)
    cov_o, tilt_o, mom_o = _lookup(params, tab, theta_other)
    lam = rho_c * (cov_p + (c - 1) * cov_o)                      # (P,)
    w = jnp.asarray(geo.pos_weight, jnp.float32)
    miss = jnp.exp(-lam)
    p_find = jnp.sum(w * (1 - miss))
    # first responding event to enter the view: E[min wait; K >= 1] for K ~ Poisson(lam)
    # events at uniform bearings, a share fov/2pi of them already in view
    q0 = 1.0 - config.camera_fov / (2 * math.pi)
    lam_s = jnp.maximum(lam, 1e-6)
    t_unc = t_scan / q0 * (miss / lam_s) * (jnp.expm1(lam_s * q0) - lam_s * q0)
    t_find = jnp.sum(w * t_unc)
    # stuck robots: positions reweighted by P(no response in the first turn)
    ws = w * miss / jnp.maximum(jnp.sum(w * miss), 1e-30)
    cover = jnp.sum(ws * (cov_p + (c - 1) * cov_o)) / c
    hazard_sig = rho_c * jnp.sum(ws * (tilt_p + (c - 1) * tilt_o)) / t_scan
    mom = mom_p + (c - 1) * mom_o
    tot = jnp.maximum(mom[0], 1e-12)
    share = mom_p[0] / tot
    return Search(p_find, t_find, cover, hazard_sig, mom[1] / tot, mom[2] / tot, share,
                  mom[3] / tot, lam)


def _stimulus_at(config: Config, dist):
    """Pinhole width (px) of an event at robot-centre distance dist (m)."""
    f = (config.camera_width / 2) / math.tan(config.camera_fov / 2)
    r = config.event_radius
    dc = jnp.maximum(dist - config.camera_offset, r * 1.0001)
    return 2 * f * r / jnp.sqrt(dc * dc - r * r)


def _distance_at(config: Config, width):
    f = (config.camera_width / 2) / math.tan(config.camera_fov / 2)
    r = config.event_radius
    return config.camera_offset + jnp.sqrt((2 * f * r / jnp.maximum(width, 1e-6)) ** 2 + r * r)


class Chain(NamedTuple):
    x: jax.Array        # (6,) fractions d, a, b, g, c, u
    tp: jax.Array       # (6,) mean threshold of the preferred colour
    to: jax.Array       # (6,) mean threshold of the other colours
    dist: jax.Array     # mean trip length of robots in S2 (m)
    pick: jax.Array     # mean distance of a fresh choice at the last step (m)


class Kinematics(NamedTuple):
    t_scan: jax.Array    # time to turn once past the field of view (s)
    n_view: jax.Array    # images per pass of an event through the field of view
    v2: jax.Array        # S2 forward speed (m/s)
    v3: jax.Array        # S3 forward speed (m/s)
    d_arrive: jax.Array  # robot-centre distance of the S2 -> S3 switch (m)
    tau3: jax.Array      # S3 duration (s)
    t_pre: jax.Array     # from arrival to the event's credit (s)


def kinematics(config: Config, params: Params) -> Kinematics:
    """Planar backend: S1 spins on the spot, S2 cruises, S3 creeps forward."""
    dt = config.dt
    omega = jnp.maximum(2 * _rim_speed(config, params.spin_speed) / config.axle, 1e-6)
    t_scan = jnp.minimum((2 * math.pi - config.camera_fov) / omega, 1e6)
    n_view = jnp.maximum(config.camera_fov / (omega * dt * config.camera_period), 1.0)
    v2 = jnp.maximum(_rim_speed(config, params.cruise_speed), 1e-6)
    v3 = _rim_speed(config, params.process_speed)
    d_arrive = _distance_at(config, params.perform_threshold + 0.5)
    tau3 = params.process_steps * dt
    # reach contact at the S3 speed, then 1 / work_per_step steps of work
    t_pre = jnp.minimum(jnp.maximum(d_arrive - config.contact_distance, 0.0) / jnp.maximum(v3, 1e-6)
                        + dt / params.work_per_step, tau3)
    return Kinematics(t_scan, n_view, v2, v3, d_arrive, tau3, t_pre)


def _floor(params, theta, moves):
    return jnp.where(moves, jnp.maximum(theta, params.lost_threshold), theta)


def _step(config: Config, opt: Options, geo: Geometry, params: Params, kin: Kinematics,
          tab: Tables, chain: Chain):
    """One step of h seconds: returns the new chain and (credits, distance, x) per robot."""
    h = opt.step_s
    dt = config.dt
    r_n = config.n_robots
    x, tp, to = chain.x, chain.tp, chain.to
    xd, xa, xb, xg, xc, xu = x[0], x[1], x[2], x[3], x[4], x[5]
    t_scan, v2, v3, d_arrive, tau3, t_pre = kin.t_scan, kin.v2, kin.v3, kin.d_arrive, kin.tau3, kin.t_pre
    f_pre = t_pre / tau3
    adapting = params.delta_theta > 0
    spec = (params.spec_down > 0) | (params.spec_up > 0)
    moves = adapting | spec
    # communication: suppression of same-colour choices by S2 neighbours (eq. 1)
    public = params.alpha > 0
    # search in the fresh (a) and stuck (b) compartments, each at its own mean thresholds
    # the colour-suppression multiplier needs the mean chosen stimulus: from a first pass
    sigma_bar = _stimulus_at(config, chain.pick)
    theta_bar = 0.5 * (tp[1] + to[1])

    def radius(excess):   # neighbour distance within which s(r) >= excess (1/r^2, capped)
        s_need = jnp.clip(excess, 1e-6, None)
        r = 1.0 / jnp.sqrt(s_need * params.saturation)
        return jnp.where(excess <= 1.0, jnp.minimum(r, params.comm_range), 0.0)

    excess_pick = ((1 + params.beta) * sigma_bar - theta_bar) / jnp.maximum(params.alpha * sigma_bar, 1e-9)
    excess_lost = ((1 + params.beta) * sigma_bar - params.lost_threshold) / jnp.maximum(
        params.alpha * sigma_bar, 1e-9)
    r_pick = jnp.where(public, radius(excess_pick), 0.0)
    r_lost = jnp.where(public, radius(excess_lost), 0.0)
    neigh_s2 = (r_n - 1) * xg
    near_pick = jnp.minimum(1.0, neigh_s2 * math.pi * r_pick ** 2 / geo.arena_area)
    density = 1.0 - near_pick / config.n_colours
    s_a = search(config, params, geo, tab, tp[1], to[1], density, t_scan)
    s_b = search(config, params, geo, tab, tp[2], to[2], density, t_scan)
    step_px = 1.0
    s_b1 = search(config, params, geo, tab, tp[2] - step_px, to[2] - step_px, density, t_scan)
    # --- rates (1/s) ---
    delay = params.search_delay * dt
    has_delay = delay > 0
    tau_a = jnp.maximum(s_a.t_find + (1 - s_a.p_find) * t_scan, 1e-3)
    r_a = 1.0 / tau_a
    # processing flux of the swarm (events/s) feeds respawns into stuck robots' range
    proc = r_n * xc / tau3
    hazard_resp = proc * s_b.cover / geo.spawn_area
    # adaptation lowers a stuck robot's thresholds by delta_theta per control step,
    # widening its range: newly covered events respond (1 px of threshold per step_px)
    lam_b = jnp.sum(jnp.asarray(geo.pos_weight) * jnp.exp(-s_b.lam) * (s_b1.lam - s_b.lam)) / \
        jnp.maximum(jnp.sum(jnp.asarray(geo.pos_weight) * jnp.exp(-s_b.lam)), 1e-30)
    at_floor = jnp.maximum(tp[2], to[2]) <= params.lost_threshold + 1e-6
    hazard_adapt = jnp.where(adapting & ~at_floor, jnp.maximum(lam_b, 0.0) / step_px
                             * params.delta_theta / dt, 0.0)
    k_b = hazard_resp + s_b.hazard_sig + hazard_adapt
    # S2: arrival after the trip, races for claimed events, communication abandonments
    trip = jnp.maximum(chain.dist - d_arrive, 1e-3)
    mu = v2 / trip
    claimed = (r_n - 1) * (xg + xc * f_pre)
    p_claim = jnp.minimum(1.0, claimed / config.n_events)
    s2_share = xg / jnp.maximum(xg + xc * f_pre, 1e-9)
    a_pick = jnp.sqrt(2 * s_a.dist2)
    p_comm = jnp.where(public, -jnp.expm1(-(r_lost / jnp.maximum(a_pick, 1e-6)) ** 2), 0.0)
    picks = xa * r_a * s_a.p_find + xb * k_b
    races = picks * p_claim * (1 - s2_share * p_comm)
    lam_race = races / jnp.maximum(xg, 1e-9)
    # a loser of an S2-S2 race arrives while the winner still processes when the two trip
    # lengths differ by less than v2 * t_pre (difference of two uniform-disk distances)
    sd = jnp.sqrt(jnp.maximum(s_a.dist2 - s_a.dist ** 2, 1e-9) * 2)
    close = jax.scipy.special.erf(v2 * t_pre / (sd * math.sqrt(2)))
    share_s2_races = s2_share * (1 - p_comm) / jnp.maximum(s2_share * (1 - p_comm) + (1 - s2_share), 1e-9)
    p_w3 = share_s2_races * close
    # the event gone, another of the colour in the view keeps the robot going
    w_lost = params.lost_threshold / (1 + params.beta)
    far_ok = (jnp.asarray(geo.w_lo, jnp.float32) + 0.5) >= w_lost
    sector = config.camera_fov / (2 * math.pi) * jnp.sum(
        jnp.asarray(geo.pos_weight) @ jnp.asarray(geo.area, jnp.float32) * far_ok)
    p_redirect = -jnp.expm1(-config.n_events / geo.spawn_area / config.n_colours * sector)
    lam_comm = jnp.where(public, 0.5 / config.n_colours * jnp.minimum(
        1.0, neigh_s2 * math.pi * r_lost ** 2 / geo.arena_area) * mu, 0.0)
    # fitted: the avoidance "flicker" of fragile choices, broken by a search delay
    lam_flicker = jnp.where(has_delay, 0.0, opt.loss_rate * s_a.fragile)
    lam_lost = lam_race * (1 - p_w3) * (1 - p_redirect) + lam_comm + lam_flicker
    lam_u = lam_race * p_w3
    # --- transition probabilities per step ---
    # S3 and S2 exits from the masses at the step's start (exit probability h * rate,
    # mean dwell 1 / rate for rates <= 1 / h); the short S1 stages d and a pass mass
    # through within the step with exit probability h / (h + tau): mean dwell tau exactly
    def leave(rate):
        return jnp.minimum(rate * h, 1.0)
    g_tot = mu + lam_lost + lam_u
    out_g = xg * leave(g_tot)
    out_c = xc * leave(1.0 / tau3)
    out_u = xu * leave(1.0 / tau3)
    out_b = xb * leave(k_b)
    g_arr = out_g * mu / jnp.maximum(g_tot, 1e-9)
    g_lost = out_g * lam_lost / jnp.maximum(g_tot, 1e-9)
    g_u = out_g - g_arr - g_lost
    to_s1 = out_c + out_u + g_lost                      # robots (re)entering S1
    into_d = jnp.where(has_delay, to_s1, 0.0)
    pass_d = h / (h + delay)
    out_d = (xd + into_d) * jnp.where(has_delay, pass_d, 0.0)
    into_a = jnp.where(has_delay, out_d, to_s1)
    out_a = (xa + into_a) * (h / (h + tau_a))
    a_go = out_a * s_a.p_find
    a_stuck = out_a - a_go
    # --- threshold moves carried by the flows ---
    steps = h / dt
    # search adaptation while in S1 without a choice (d, a, b)
    def search_drop(th):
        return _floor(params, jnp.where(adapting, th - params.delta_theta * steps, th), adapting)
    up = jnp.where(adapting, params.theta_up, 0.0)
    # specialisation at a task of the preferred colour: pref -a, others +b; of another
    # colour: it becomes preferred when lower (mean-field re-sort of the three thresholds)
    share = s_a.share_pref

    def after_task(tp_, to_):
        p_pref_new = tp_ - params.spec_down
        o_pref_new = to_ + params.spec_up
        low = jnp.minimum(to_ - params.spec_down, tp_ + params.spec_up)
        total = tp_ + 2 * to_ - params.spec_down + 2 * params.spec_up if config.n_colours == 3 else \
            tp_ + (config.n_colours - 1) * to_ - params.spec_down + params.spec_up * (config.n_colours - 1)
        p_oth_new = low
        o_oth_new = (total - low) / max(config.n_colours - 1, 1)
        tpn = share * p_pref_new + (1 - share) * p_oth_new
        ton = share * o_pref_new + (1 - share) * o_oth_new
        return (_floor(params, jnp.where(spec, tpn, tp_), moves & config.spec_floor),
                _floor(params, jnp.where(spec, ton, to_), moves & config.spec_floor))

    tg_p, tg_o = tp[3], to[3]
    tc_p, tc_o = after_task(tg_p, tg_o)                  # specialisation at arrival/credit
    if config.adapt_on == "credit":
        tc_p, tc_o = _floor(params, tc_p + up, moves), _floor(params, tc_o + up, moves)
        tu_p, tu_o = tg_p, tg_o
        exit_c_p, exit_c_o = tp[4], to[4]
        exit_u_p, exit_u_o = tp[5], to[5]
    else:   # reference: +theta_up at every S3 -> S1, specialisation at every S2 -> S3
        tu_p, tu_o = after_task(tg_p, tg_o)
        exit_c_p, exit_c_o = _floor(params, tp[4] + up, moves), _floor(params, to[4] + up, moves)
        exit_u_p, exit_u_o = _floor(params, tp[5] + up, moves), _floor(params, to[5] + up, moves)
    # --- new masses ---
    nd = xd + into_d - out_d
    na = xa + into_a - out_a
    nb = xb - out_b + a_stuck
    ng = xg - out_g + a_go + out_b
    nc = xc - out_c + g_arr
    nu = xu - out_u + g_u

    def mix(parts, prev):   # mass-weighted mean; the previous value where no mass is
        mass = sum(m for m, _ in parts)
        val = sum(m * v for m, v in parts) / jnp.maximum(mass, 1e-12)
        return jnp.where(mass > 1e-9, val, prev)

    def thresholds_of(tp, to, pick):   # pick(tp or to) -> the new (6,) entries
        s1_in = mix([(out_c, pick(exit_c_p, exit_c_o)), (out_u, pick(exit_u_p, exit_u_o)),
                     (g_lost, pick(tp[3], to[3]))], pick(tp[1], to[1]))
        th = pick(tp, to)
        th_d = mix([(xd, search_drop(th[0])), (into_d, s1_in)], th[0])
        th_a = mix([(xa, search_drop(th[1])), (jnp.where(has_delay, out_d, to_s1),
                                               jnp.where(has_delay, th_d, s1_in))], th[1])
        th_b = mix([(xb - out_b, search_drop(th[2])), (a_stuck, th_a)], th[2])
        th_g = mix([(xg - out_g, th[3]), (a_go, th_a), (out_b, th[2])], th[3])
        th_c = mix([(xc - out_c, th[4]), (g_arr, pick(tc_p, tc_o))], th[4])
        th_u = mix([(xu - out_u, th[5]), (g_u, pick(tu_p, tu_o))], th[5])
        return jnp.stack([th_d, th_a, th_b, th_g, th_c, th_u])

    ntp = thresholds_of(tp, to, lambda p_, o_: p_)
    nto = thresholds_of(tp, to, lambda p_, o_: o_)
    # trip length carried into S2: fresh picks at the search's mean distance; stuck robots
    # found by adaptation pick at the widened range's edge (the mean distance at b's
    # lowered thresholds), by respawn or sigmoid at b's mean distance
    ndist = mix([(xg - out_g, chain.dist), (a_go, s_a.dist), (out_b, s_b1.dist)], chain.dist)
    new = Chain(jnp.stack([nd, na, nb, ng, nc, nu]), ntp, nto, ndist, s_a.dist)
    credit = g_arr                                        # credited arrivals per robot
    moved = h * (xg * v2 + (xc + xu) * v3)
    return new, (credit, moved, x)


def _initial(config: Config, params: Params) -> Chain:
    theta = jnp.asarray(params.theta, jnp.float32)
    has_delay = params.search_delay > 0
    x = jnp.stack([jnp.where(has_delay, 1.0, 0.0), jnp.where(has_delay, 0.0, 1.0),
                   0.0, 0.0, 0.0, 0.0]).astype(jnp.float32)
    th = jnp.full((6,), theta, jnp.float32)
    return Chain(x, th, th, jnp.asarray(0.3, jnp.float32), jnp.asarray(0.3, jnp.float32))


def _run(config: Config, opt: Options, params: Params):
    geo = geometry(config, opt.positions)
    horizon = config.n_steps * config.dt
    n = max(1, int(round(horizon / opt.step_s)))
    opt_h = dataclasses.replace(opt, step_s=horizon / n)

    kin = kinematics(config, params)
    tab = tables(config, params, geo, kin.n_view)

    def body(chain, _):
        return _step(config, opt_h, geo, params, kin, tab, chain)

    _, (credit, moved, xs) = jax.lax.scan(body, _initial(config, params), None, length=n)
    return credit, moved, xs, horizon


def _metrics(config: Config, credit, moved, xs, horizon):
    r = config.n_robots
    tasks = r * jnp.sum(credit)
    dist = r * jnp.sum(moved)
    frac = jnp.mean(xs, axis=0)
    return {
        "tasks": tasks,
        "tasks_per_min": tasks / (horizon / 60.0),
        "distance_m": dist,
        "distance_per_task": dist / jnp.maximum(tasks, 1.0),
        "one_minus_d_per_n": 1.0 - dist / jnp.maximum(tasks, 1.0),
        "frac_s1": frac[0] + frac[1] + frac[2],
        "frac_s2": frac[3],
        "frac_s3": frac[4] + frac[5],
    }


def _check(config, params, options):
    if not isinstance(config, Config):
        raise TypeError(f"config must be mjxswarm.Config, got {type(config).__name__}")
    if not isinstance(params, Params):
        raise TypeError(f"params must be mjxswarm.Params, got {type(params).__name__}")
    if not isinstance(options, Options):
        raise TypeError(f"options must be macro.Options, got {type(options).__name__}")
    # what the model does not represent at all is refused rather than silently ignored
    side = np.asarray(params.spawn_side_share)
    if np.any(side != 0.5):
        raise ValueError(f"spawn_side_share={side.ravel()[np.argmax(side.ravel() != 0.5)]!r} is "
                         "out of range for the macroscopic model: allowed 0.5 (uniform events; "
                         "docs/macroscopic.md)")
    if config.n_colours < 1 or config.n_events < 1:
        raise ValueError("n_events and n_colours must be >= 1")


# The fitted loss hazard (docs/macroscopic.md, benchmarks/macro_validate.py --fit).
FITTED = Options(loss_rate=0.169)


def predict(config: Config, params: Params, options: Options = FITTED) -> dict:
    """Traceable core of `evaluate` for one unbatched setting: dict of scalar jnp arrays.
    Call it inside your own jit/vmap/grad (config and options are static)."""
    return _metrics(config, *_run(config, options, params))


@functools.lru_cache(maxsize=32)
def _compiled(config: Config, options: Options, batched: bool):
    f = functools.partial(predict, config, options=options)
    return jax.jit(jax.vmap(f) if batched else f)


def evaluate(config: Config, params: Params, options: Options = FITTED) -> dict:
    """Expected metrics of one setting (scalars) or a batch (S,) of settings (arrays (S,)),
    under the same names as `sim.simulate`'s columns: tasks, tasks_per_min, distance_m,
    distance_per_task, one_minus_d_per_n, frac_s1, frac_s2, frac_s3. One compiled call per
    (Config, Options, batched or not); jit, vmap and grad also work on `predict`."""
    _check(config, params, options)
    out = _compiled(config, options, params.batch_size is not None)(params)
    return {k: np.asarray(v) for k, v in out.items()}


@functools.lru_cache(maxsize=32)
def _compiled_trajectory(config: Config, options: Options):
    def f(params):
        credit, moved, xs, horizon = _run(config, options, params)
        return xs, credit
    return jax.jit(f)


def trajectory(config: Config, params: Params, options: Options = FITTED) -> dict:
    """State fractions over time for one setting: {"t": (T,) s, "s1", "s2", "s3": (T,),
    plus each compartment of COMPARTMENTS, and "tasks": (T,) cumulative expected tasks}."""
    _check(config, params, options)
    if params.batch_size is not None:
        raise ValueError("trajectory takes one setting; index a batch, e.g. params[0]")
    xs, credit = _compiled_trajectory(config, options)(params)
    xs, credit = np.asarray(xs), np.asarray(credit)
    n = xs.shape[0]
    h = config.n_steps * config.dt / n
    out = {"t": np.arange(n) * h, "s1": xs[:, :3].sum(1), "s2": xs[:, 3], "s3": xs[:, 4:].sum(1),
           "tasks": config.n_robots * np.cumsum(credit)}
    out.update({name: xs[:, i] for i, name in enumerate(COMPARTMENTS)})
    return out


def objective(config: Config, metric: str = "tasks_per_min", options: Options = FITTED):
    """A function Params -> (S,) numpy scores (higher is better) for PSO or sweeps."""
    if metric not in METRICS:
        raise ValueError(f"metric={metric!r} is not a macro metric: allowed {METRICS}")

    def f(params: Params):
        return evaluate(config, params, options)[metric]
    return f
