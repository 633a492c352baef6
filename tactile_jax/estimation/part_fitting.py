"""Recognition by parts (§5.3): part match evaluation, part fitting (Algorithms 2-3, eq. 11-12).

Inputs are the part matches of every region: for region r, BRICPPF against the part database
(:mod:`tactile_jax.objects.parts`) gives t weighted matches p_i^r = (part, T_world_part, W). A part
belongs to one object and sits at ``T_obj_part`` on it, so a match implies the object pose
``T_world_obj = T_world_part · T_obj_part⁻¹``.

Part fitting (Algorithm 2) draws N one-region hypotheses, then R rounds of Q tries, each drawing a
hypothesis from the growing set S and extending it by AddRegion (Algorithm 3: up to K draws of a
region not yet in it and of a match by the CDF of its weights; the first match of the same object
that passes CheckPartPlacement is added). Every hypothesis carries its weight (eq. 11). All sizes
are fixed: S holds N + R·Q hypotheses, the loops are ``lax.scan``, and AddRegion's K draws are
evaluated at once with the first success taken (the ``break`` of line 12).

Eq. 12 as printed, Π δ_dof / thresh_dof, is zero for a perfect fit and grows with the error, so a
worse placement would weigh more in eq. 11. We use the closeness Π (1 − δ_dof / thresh_dof)
instead: 1 for a perfect fit, 0 at the rejection threshold of CheckPartPlacement. The region a
hypothesis starts from defines its pose and gets 1.

The count bias (additions to the paper, both off by default). Eq. 11's value does not grow with
an object's part count: W is normalised within a region, and a hypothesis sums one chosen match
per region. Algorithm 2's *draws* do: lines 5 and 11 of Algorithms 2-3 draw a region's match by
the CDF of its weights, so where eq. 7's weights are nearly flat an object with 20 parts that fit
a region is drawn five times as often as one with 4, gets five times the hypotheses, and the
maximum over them is higher by count alone (measured in the tests: the same evidence for a 4-part
and a 20-part object). ``balance`` = β draws a match by W · π^β instead, with π
(:func:`match_prior`) the prior of a part under a uniform prior over objects, then over an
object's part classes (congruent parts are one class), then over a class's members: each object
is then drawn by its evidence, not by its number of parts. The draws only propose; eq. 11 still
weighs by W. Separately, ``distinct_weight`` = γ scales a match's W in eq. 11 by e_p^γ, e_p the
part's distinctiveness (:func:`~tactile_jax.analysis.distinctiveness`: 1 / the number of
objects with a part its surface fits), so a region matched to a part that many objects share
carries less evidence than a region on a unique one.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from ..config import param_tree
from ..geometry.se3 import inverse, so3_log
from ..geometry.vec import sq_distances


@param_tree
@dataclass(frozen=True)
class PartFittingParams:
    """Algorithm 2-3 settings (paper §6.2.3: N = 100, t = 50, R = 100, Q = 50, K = 100).

    thresh_pos, thresh_rot: thresh_dof of CheckPartPlacement and eq. 12, per translation axis (m)
      and per rotation axis (rad) in the expected part frame (the paper gives no values).
    overlap_frac, overlap_dist: part match evaluation, a region is satisfactorily matched when at
      least ``overlap_frac`` (0.3, §5.3) of the part's points have a region point within
      ``overlap_dist``; quality_index: and the best match's eq. 7 log weight (a mean over the
      region's points, eq. 6/8) is above it. The paper gives no value; −(5 mm / 20 cm)² is the
      weight of a fit whose points lie 5 mm from the part on average (root mean square).
    match_temperature: the match weights W ∝ exp(eq. 7 / τ) (an addition; τ = 1 is eq. 7 as
      it is). Eq. 7 is a mean with d_outlier = 20 cm, −d_rms² / d_outlier², so its weights barely
      differ (fits 1 mm and 5 mm off: by 0.06 %), Algorithm 2's CDF draws are nearly uniform over
      the t matches, and objects with many parts win by count. τ = 2σ² / d_outlier² makes W a
      Gaussian exp(−d_rms² / 2σ²) of the RMS residual, e.g. 2e-4 for σ = 2 mm.
    balance: β, Algorithm 2-3's match draws ∝ W · π^β (:func:`match_prior`; module docstring).
      0 (the paper): ∝ W; 1: every object is drawn by its evidence alone, whatever its part count.
    distinct_weight: γ, eq. 11 weighs a match by W · e_p^γ (e_p the part's distinctiveness,
      :class:`~tactile_jax.objects.PartDatabase`); 0: the paper.
    """

    n_init: int = 100
    t_matches: int = 50
    n_rounds: int = 100
    q_tries: int = 50
    k_tries: int = 100
    thresh_pos: float = 0.02
    thresh_rot: float = float(np.radians(15.0))
    overlap_frac: float = 0.3
    overlap_dist: float = 0.005
    quality_index: float = -0.000625                # −(5 mm / 20 cm)², as conf/estimator/parts.yaml writes it
    match_temperature: float = 1.0
    balance: float = 0.0
    distinct_weight: float = 0.0

    def __post_init__(self):
        if not self.match_temperature > 0:
            raise ValueError(f"match_temperature: must be > 0, got {self.match_temperature}")
        for name in ("balance", "distinct_weight"):
            v = getattr(self, name)
            if isinstance(v, (int, float)) and not 0.0 <= v <= 1.0:       # traced: the caller's sweep
                raise ValueError(f"fitting.{name}: must be in [0, 1] (0: the paper), got {v}")

    @property
    def capacity(self) -> int:
        return self.n_init + self.n_rounds * self.q_tries


class PartMatches(NamedTuple):
    """Weighted part matches of G regions (world frame).

    part: (G, t) int32 part index (-1: no match); T_world_part: (G, t, 4, 4);
    weight: (G, t) importance weights (normalised within each region; 0 where no match);
    n_points: (G,) contact points of each region (pts_r); valid: (G,) the region exists;
    log_draw: (G, t) the log weights Algorithms 2-3 draw a region's match by (−inf: never), or
    None: log weight (the paper). See :func:`balanced_matches`.
    """

    part: jax.Array
    T_world_part: jax.Array
    weight: jax.Array
    n_points: jax.Array
    valid: jax.Array
    log_draw: jax.Array = None


class PartHypotheses(NamedTuple):
    """The state S of Algorithm 2, capacity ``N + R·Q``.

    obj: (S,) int32 object (-1: empty slot); T_world_obj: (S, 4, 4);
    member: (S, G) bool regions in the hypothesis; match: (S, G) int32 index of the chosen match
    of each member region; error: (S, G) eq. 12 closeness of each member; weight: (S,) eq. 11.
    """

    obj: jax.Array
    T_world_obj: jax.Array
    member: jax.Array
    match: jax.Array
    error: jax.Array
    weight: jax.Array


def top_matches(part: jax.Array, T_world_part: jax.Array, score: jax.Array, t: int,
                temperature: float = 1.0):
    """The t highest-scoring particles of one region's BRICPPF state as weighted matches.

    part, score: (n_p,); T_world_part: (n_p, 4, 4). Weights ∝ exp(score / temperature),
    normalised over the kept ones (dead particles, score −inf, get 0 and part −1).
    """
    if isinstance(temperature, (int, float)) and not temperature > 0:   # traced: checked by PartFittingParams
        raise ValueError(f"fitting.match_temperature: must be > 0, got {temperature}")
    t = min(t, score.shape[0])
    s, i = jax.lax.top_k(jnp.where(jnp.isfinite(score), score, -1e30), t)
    ok = s > -1e29
    ls = jnp.where(ok, s / temperature, -jnp.inf)
    lse = jax.nn.logsumexp(ls)
    w = jnp.where(ok & jnp.isfinite(lse), jnp.exp(ls - jnp.where(jnp.isfinite(lse), lse, 0.0)), 0.0)
    return jnp.where(ok, part[i], -1), T_world_part[i], w


def best_of_each_part(part: jax.Array, T_world_part: jax.Array, score: jax.Array, n_parts: int):
    """For every part p < ``n_parts`` (static), its highest-scoring live entry (finite score,
    part ≥ 0; ties go to the lower index): its pose (P, 4, 4), its score (P,) (−inf for a part
    with no entry) and whether it has one (P,). part, score: (n,); T_world_part: (n, 4, 4)."""
    live = jnp.isfinite(score) & (part >= 0)
    of_part = (part[None, :] == jnp.arange(n_parts)[:, None]) & live[None, :]            # (P, n)
    s = jnp.where(of_part, score[None, :], -jnp.inf)
    j = jnp.argmax(s, axis=1)
    return T_world_part[j], jnp.max(s, axis=1), jnp.any(of_part, axis=1)


def top_distinct_parts(part: jax.Array, T_world_part: jax.Array, score: jax.Array, k: int, n_parts: int):
    """The k best *distinct* parts among one region's particles, ranked by each part's best
    particle (:func:`best_of_each_part`): part ids (k,) (−1 where fewer than k distinct live
    parts exist) and the pose of that best particle (k, 4, 4).

    After resampling a region's particles cluster on a few parts, so the top particles are mostly
    copies of one part; the paper's "correct part ranked in the top five" (§6.2.2, Fig. 19)
    ranks parts. part, score: (n_p,); T_world_part: (n_p, 4, 4); n_parts: the part database's
    size P (static).
    """
    T_best, s_best, _ = best_of_each_part(part, T_world_part, score, n_parts)
    k = min(k, part.shape[0])                                    # at most one part per entry
    if k > n_parts:                                              # fewer parts than asked: −1 after them
        s_best = jnp.concatenate([s_best, jnp.full(k - n_parts, -jnp.inf, s_best.dtype)])
    top_s, j = jax.lax.top_k(s_best, k)
    ok = jnp.isfinite(top_s)
    j_part = jnp.minimum(j, n_parts - 1)
    return jnp.where(ok, j, -1).astype(jnp.int32), T_best[j_part]


def placement_delta(T_world_obj: jax.Array, T_obj_part: jax.Array, T_world_part: jax.Array) -> jax.Array:
    """(6,) |δ_dof|: the matched part pose against the expected one, T_world_obj · T_obj_part,
    as translation (3) and rotation vector (3) in the expected part frame."""
    D = inverse(T_world_obj @ T_obj_part) @ T_world_part
    return jnp.abs(jnp.concatenate([D[:3, 3], so3_log(D[:3, :3])]))


def _thresholds(p: PartFittingParams) -> jax.Array:
    return jnp.array([p.thresh_pos] * 3 + [p.thresh_rot] * 3, jnp.float32)


def check_part_placement(T_world_obj, T_obj_part, T_world_part, params: PartFittingParams):
    """CheckPartPlacement: every dof within its threshold. Returns (ok, eq. 12 closeness)."""
    r = placement_delta(T_world_obj, T_obj_part, T_world_part) / _thresholds(params)
    ok = jnp.all(r < 1.0)
    return ok, jnp.where(ok, jnp.prod(jnp.clip(1.0 - r, 0.0, 1.0)), 0.0)


def calculate_weight(member: jax.Array, match: jax.Array, error: jax.Array, m: PartMatches) -> jax.Array:
    """Eq. 11: Σ_r W_{p^r} · pts_r / max_r pts_r · Error_r over the member regions."""
    pts = m.n_points.astype(jnp.float32)
    ratio = pts / jnp.maximum(jnp.max(jnp.where(m.valid, pts, 0.0)), 1.0)
    W = jnp.take_along_axis(m.weight, match[:, None], axis=1)[:, 0]
    return jnp.sum(jnp.where(member, W * ratio * error, 0.0))


def _log_weight(w):
    return jnp.where(w > 0, jnp.log(jnp.where(w > 0, w, 1.0)), -jnp.inf)


def _sample_match(key, m: PartMatches, r):
    """A match of region r drawn by the CDF of its weights (index; -1 if it has none), or by
    ``m.log_draw`` where it is given."""
    w = m.weight[r]
    logits = _log_weight(w) if m.log_draw is None else m.log_draw[r]
    i = jax.random.categorical(key, logits)
    return jnp.where((jnp.sum(w) > 0) & jnp.any(jnp.isfinite(logits)), i, -1)


def match_prior(part_object: jax.Array, part_class: jax.Array) -> jax.Array:
    """(P,) π of each part: a uniform prior over objects, then over an object's part classes,
    then over a class's members, 1 / (n_classes(obj) · |class|) up to a factor common to all
    parts (the number of objects). ``part_class``: (P,) the index of each part's class
    representative (a part of the same object; ``arange(P)``: every part its own class, so
    π = 1 / n_parts(obj)). Only the ratios matter: draws by W · π^β are normalised per region."""
    P = part_object.shape[0]
    rep = part_class == jnp.arange(P)
    n_classes = jnp.sum((part_object[:, None] == part_object[None, :]) & rep[None, :], axis=1)
    size = jnp.sum(part_class[:, None] == part_class[None, :], axis=1)
    return 1.0 / jnp.maximum(n_classes * size, 1).astype(jnp.float32)


def balanced_matches(m: PartMatches, log_prior: jax.Array, evidence: jax.Array,
                     params: PartFittingParams) -> PartMatches:
    """The matches with the count-bias corrections of the module docstring: W · e_p^γ as eq. 11's
    weight, and log W + β · log π as the draws' log weights. ``log_prior``: (P,) log π
    (:func:`match_prior`); ``evidence``: (P,) e_p in (0, 1]. With β = γ = 0 both are the
    paper's exactly (W · 1, log W + 0)."""
    pp = jnp.maximum(m.part, 0)
    ok = (m.part >= 0) & (m.weight > 0)
    w = jnp.where(ok, m.weight * evidence[pp] ** params.distinct_weight, 0.0)
    log_draw = jnp.where(ok, _log_weight(m.weight) + params.balance * log_prior[pp], -jnp.inf)
    return m._replace(weight=w, log_draw=log_draw)


def _sample_region(key, allowed):
    i = jax.random.categorical(key, jnp.where(allowed, 0.0, -jnp.inf))
    return jnp.where(jnp.any(allowed), i, -1)


def add_region(key, obj, T_world_obj, member, match, error, m: PartMatches, part_object, T_obj_part,
               params: PartFittingParams):
    """Algorithm 3 for one hypothesis: K draws at once, the first success is added (or none)."""
    G = m.valid.shape[0]

    def attempt(k):
        k_r, k_m = jax.random.split(k)
        r = _sample_region(k_r, m.valid & ~member)
        i = _sample_match(k_m, m, jnp.maximum(r, 0))
        part = jnp.where((r >= 0) & (i >= 0), m.part[jnp.maximum(r, 0), jnp.maximum(i, 0)], -1)
        same = (part >= 0) & (part_object[jnp.maximum(part, 0)] == obj)
        ok, err = check_part_placement(T_world_obj, T_obj_part[jnp.maximum(part, 0)],
                                       m.T_world_part[jnp.maximum(r, 0), jnp.maximum(i, 0)], params)
        return same & ok, r, i, err

    ok, r, i, err = jax.vmap(attempt)(jax.random.split(key, params.k_tries))
    first = jnp.argmax(ok)
    success = ok[first]
    rr = jnp.maximum(r[first], 0)
    upd = success & (jnp.arange(G) == rr)
    member2 = member | upd
    match2 = jnp.where(upd, i[first], match)
    error2 = jnp.where(upd, err[first], error)
    return member2, match2, error2, success


def part_fitting(key: jax.Array, m: PartMatches, part_object: jax.Array, T_obj_part: jax.Array,
                 params: PartFittingParams = PartFittingParams()) -> PartHypotheses:
    """Algorithm 2: the hypothesis set S over the regions' part matches (see the module docstring).

    part_object: (P,) object of each part; T_obj_part: (P, 4, 4).
    """
    G = m.valid.shape[0]
    S = params.capacity
    k_init, k_rounds = jax.random.split(key)

    # lines 3-9: N one-region hypotheses
    def one(k):
        k_r, k_m = jax.random.split(k)
        r = _sample_region(k_r, m.valid)
        i = _sample_match(k_m, m, jnp.maximum(r, 0))
        ok = (r >= 0) & (i >= 0)
        rr, ii = jnp.maximum(r, 0), jnp.maximum(i, 0)
        part = m.part[rr, ii]
        ok = ok & (part >= 0)
        pp = jnp.maximum(part, 0)
        T = m.T_world_part[rr, ii] @ inverse(T_obj_part[pp])
        member = ok & (jnp.arange(G) == rr)
        match = jnp.where(member, ii, 0)
        error = jnp.where(member, 1.0, 0.0)
        return (jnp.where(ok, part_object[pp], -1), T, member, match, error,
                calculate_weight(member, match, error, m))

    o, T, mem, mat, err, w = jax.vmap(one)(jax.random.split(k_init, params.n_init))
    pad = S - params.n_init
    hyp = PartHypotheses(jnp.concatenate([o, jnp.full(pad, -1, jnp.int32)]),
                         jnp.concatenate([T, jnp.tile(jnp.eye(4), (pad, 1, 1))]),
                         jnp.concatenate([mem, jnp.zeros((pad, G), bool)]),
                         jnp.concatenate([mat, jnp.zeros((pad, G), jnp.int32)]),
                         jnp.concatenate([err, jnp.zeros((pad, G))]),
                         jnp.concatenate([w, jnp.zeros(pad)]))

    # lines 10-14: R rounds of Q tries; each draws s from S (filled slots) and adds AddRegion(s)
    def body(h, xs):
        k, slot = xs
        k_s, k_a = jax.random.split(k)
        filled = jnp.arange(S) < slot
        j = jax.random.categorical(k_s, jnp.where(filled & (h.obj >= 0), 0.0, -jnp.inf))
        any_ok = jnp.any(filled & (h.obj >= 0))
        member, match, error, _ = add_region(k_a, h.obj[j], h.T_world_obj[j], h.member[j], h.match[j],
                                             h.error[j], m, part_object, T_obj_part, params)
        new = (jnp.where(any_ok, h.obj[j], -1), h.T_world_obj[j], member & any_ok, match, error,
               jnp.where(any_ok, calculate_weight(member, match, error, m), 0.0))
        h = PartHypotheses(*(a.at[slot].set(v) for a, v in zip(h, new)))
        return h, None

    n_add = params.n_rounds * params.q_tries
    keys = jax.random.split(k_rounds, n_add)
    slots = params.n_init + jnp.arange(n_add)
    hyp, _ = jax.lax.scan(body, hyp, (keys, slots))
    return hyp


def best_hypothesis(h: PartHypotheses):
    """The maximum-weight hypothesis: (obj, T_world_obj, weight, member regions); obj −1 if none."""
    i = jnp.argmax(jnp.where(h.obj >= 0, h.weight, -1.0))
    ok = h.obj[i] >= 0
    return jnp.where(ok, h.obj[i], -1), h.T_world_obj[i], h.weight[i], h.member[i] & ok


def overlap_fraction(part_points: jax.Array, part_mask: jax.Array, T_world_part: jax.Array,
                     region: jax.Array, region_mask: jax.Array, dist: float) -> jax.Array:
    """n_overlap / N of §5.3: the share of the part's points (moved by T_world_part) that have a
    region point within ``dist``. part_points (N, 3) in the part frame, region (M, 3) world."""
    p = part_points @ T_world_part[:3, :3].T + T_world_part[:3, 3]
    d2 = sq_distances(p, region)
    near = jnp.any((d2 < dist * dist) & region_mask[None], axis=1) & part_mask
    return jnp.sum(near) / jnp.maximum(jnp.sum(part_mask), 1)


def region_recognised(overlap: jax.Array, log_w: jax.Array, params: PartFittingParams) -> jax.Array:
    """Part match evaluation (§5.3): both criteria hold, so exploration may leave the region.
    log_w: the best match's eq. 7 log weight, already a mean over the region's points."""
    return (overlap >= params.overlap_frac) & (log_w >= params.quality_index)
