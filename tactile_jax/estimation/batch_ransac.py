"""Batch RANSAC database matching (§4.3.2) for one cumulative contact cloud; vmap over runs.

1. *Cloud features*: PCA normals (7 mm) and FPFH (10 mm) of every cloud point, by brute-force
   neighbourhoods in JAX. Tactile clouds carry no sensing direction, so normals are turned away
   from the cloud's centroid. A point is *interior* (not on a patch boundary) when its feature
   neighbourhood holds at least ``min_neighbors`` points and their centroid lies within
   ``boundary_offset · feature_radius`` of it.
2. *Triplet sampling*: three interior points, each at least ``min_spacing`` from the others (capped
   at 0.3 × the cloud's extent so a first small patch still yields triplets, but at least
   ``min_spacing / 4``), and not collinear.
3. *Feature pruning*: the W nearest rows of the cumulative feature index (exact ``top_k``), or,
   with ``prune_per_object`` (BRICPPF's default, an addition to the paper), the W // O nearest
   rows of each of the O objects, or, with ``object_shortlist`` M as well (large databases), the
   W // M nearest rows of each of the M objects nearest to the triplet (or, with
   ``shortlist_scope="cloud"``, to all of the cloud's triplets).
4. *Triplet registration*, R times per triplet: one candidate from each pruned set, from the same
   object, with inter-point distances within ``dist_tol`` of the cloud triplet's; the first is drawn
   uniformly, the others uniformly among the consistent ones. The pose is a closed-form Kabsch.
   With ``geometric_registrations`` (BRICPPF's default, an addition to the paper) only one
   point's candidate comes from its pruned set; the other two are drawn from all of that
   object's coarse points by the same distance test (:func:`register_geometric`).
5. *Match evaluation*: eq. 5-6 (:func:`~tactile_jax.estimation.likelihood.log_contact_likelihood`)
   on up to ``eval_points`` random valid cloud points; the best of the N·R hypotheses is the match.
   The ``refine_top`` best are first polished by ICP and re-scored (an addition to the paper: a
   triplet of 4.5 mm coarse points fixes the pose only to a few millimetres).

Hypotheses are ``(obj, T_world_obj)``; masked ones carry ``log_w = −inf``.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import NamedTuple

import jax
import jax.numpy as jnp

from ..config import check_number, param_tree
from ..geometry.clouds import masked_cloud, per_point
from ..geometry.fpfh import fpfh
from ..geometry.neighbors import radius_neighbors
from ..geometry.normals import estimate_normals, orient_normals
from .icp import icp
from .likelihood import log_contact_likelihood
from ..geometry.se3 import kabsch


@param_tree
@dataclass(frozen=True)
class RansacParams:
    """Parameters of Batch RANSAC (the paper's names where it has them): a pytree, the counts
    static and the distances traced under jit.

    n_triplets: N; n_registrations: R; w_prune: W (3000); d_outlier: eq. 5 (20 cm).
    min_spacing: least distance between triplet points; dist_tol: tolerance on the database
    triplet's inter-point distances. normal_radius, feature_radius: as the database (7, 10 mm).
    min_neighbors, boundary_offset: the interior test of triplet points (at least 4 neighbours
    within the feature radius, their centroid within 0.6 × that radius). A stricter test (6, 0.35)
    left a large object's sparse first patches (a pitcher grasp gives about 15 points) without a
    single triplet for 5-9 grasps; this one gives hypotheses from the second or third grasp.
    eval_points: cloud points each hypothesis is scored on. screen_points, screen_keep: a
    two-stage evaluation: every hypothesis is first scored on ``screen_points`` of them and only
    the ``screen_keep`` best are re-scored on all ``eval_points`` (eq. 6 is a mean over points,
    so both stages estimate the same weight; 0 scores every hypothesis on all points).
    cloud_points: the cloud is reduced to this many random valid points (all of them when fewer)
    before features are computed, so the cost follows the points, not the buffer's capacity.
    triplet_batch: triplets registered at once; 0 (the default) registers all N at once, the
    fastest (a loop over triplet chunks costs more than twice the time on CPU). Memory is about
    triplet_batch × R × W × 10 bytes per run: lower it (or the runs per chunk) when thousands of
    runs share a GPU.
    refine_top: best hypotheses polished by ICP (point-to-plane, ``refine_iter`` iterations) and
    re-scored; 0 turns it off (the paper's plain Batch RANSAC).
    prune_per_object: stage 3 keeps the W // O nearest rows *of each* of the O objects instead of
    the W nearest of the whole index (static; off: the paper's exact top-W). On a patch without
    distinctive features (a flat face, a sphere's constant curvature) the global top-W is a
    draw among thousands of equally near rows, so the objects with the most such rows fill it;
    a quota per object keeps every object's best-matching rows in play
    (:func:`prune_per_object`).
    object_shortlist: with ``prune_per_object``, M > 0 keeps the quota for only the M objects
    nearest to each triplet (the sum over its three points of each point's nearest feature
    distance in the object) and gives each of them W // M rows (static; 0, the default: every
    object, W // O rows each). For large databases (an addition to the paper, issue 25): at
    O = 1,000 the plain quota is 3 rows per object, so a triplet's candidates almost never hold
    three consistent rows of the true object; a shortlist of M = 45 keeps the 66 rows per object
    that the 45-object database has (:func:`prune_shortlist`). M ≥ O is the plain quota.
    shortlist_scope: where that shortlist is chosen (static): ``"triplet"`` (the default), for
    each triplet by its three points, or ``"cloud"``, once per cloud and step, the M objects
    that best explain all 3·N points of its N triplets (:func:`cloud_shortlist`), so that a
    triplet on a featureless patch still takes its rows from the objects the rest of the cloud
    points to. At 200 objects the triplet's shortlist lost the true object on such patches
    (``experiments/results/scale.md``), which is what the cloud's aims to avoid. Measured at 999
    objects on the CPU (M = 45, 18 runs) it did worse, 0.06 against 0.78 top-1 at step 10 without
    a shortlist. A sum of nearest distances over a cloud's points ranks objects by their row
    count (the answers were the largest variants), so it stays off by default.
    blocked_selection: with ``prune_per_object``, rank each object's rows in the database's
    object-aligned blocks of real rows instead of over its padded slots (static; the same rows,
    :func:`prune_blocked`; off: one ``top_k`` per object). None, the default, picks the faster
    for the backend (:func:`use_blocked_selection`): on wherever the default backend is not a
    CPU (on an H200 it selects in 0.29 instead of 1.22 ms per run-step, 64 runs, paper45, every
    selection equal), off on a CPU, where one ``top_k`` per object is the faster (146 against
    194 ms per run-step at 2 runs) and compiles the smaller program.
    argmin_quota: with ``prune_per_object``, a per-object quota of at most this many rows
    (static) is selected by as many passes of ``argmin`` over the rows instead of by a
    ``top_k`` (:func:`smallest_k`: the same rows, in the same order, ties to the lower row);
    0 always sorts. At 1,000 objects the quota is 3 rows of each object: a GPU's ``top_k``
    sorts every block of 512 rows whole to keep 3 of them, while three passes of a fused
    reduction only read the distances three times. On one H100 (999 objects, 2026-12-25,
    ``experiments/results/scale.md``) stage 3 takes 2.19 instead of 5.45 ms per run-step and
    the whole run 440 instead of 190 run-steps/s; on a 2-core CPU, whose ``top_k`` is a partial
    sort, the passes are a little slower (149 against 127 ms on a quarter of that database).
    geometric_registrations: of each triplet's R registrations, this many (static; −1: all R;
    0, the default here, is the paper's registration) fix only one triplet point to a pruned row
    and draw the other two from the whole of that row's object by distance alone
    (:func:`register_geometric`; an addition to the paper, BRICPPF's default is −1). On a smooth
    body the true row of a triplet point survives the pruning for 9-31 % of the points (the
    pitcher at paper scale) and hardly ever for all three of a triplet, which is what the paper's
    registration needs. Measured at paper scale on an H100 (2026-12-22,
    ``experiments/results/paper_scale.md``): Fig. 18 at step 3 0.88 → 0.93, Fig. 17 at step 5
    0.87 → 1.00, underwater Figs. 15-16 unchanged within their intervals.
    triplets_within_grasp: draw a triplet's second and third points from the first one's grasp
    where it has such points (static; off: the paper's, from the whole cloud; an addition to the
    paper). Every grasp carries its own wrist error (5 mm and 1° per axis underwater), so the
    distances between two grasps' points, which registration matches within ``dist_tol``, are
    off by the difference of two errors, while those within one grasp are not. It needs the
    cloud's grasp ids (:class:`~tactile_jax.sensing.fusion.ContactCloud`; a run turns
    ``fusion.grasp_ids`` on for it), and a grasp with points ``min_spacing`` apart: six pads.
    Measured on ``underwater6`` (60 runs on a CPU, 2026-12-22,
    ``experiments/results/underwater6_wrist/``): 0.85 at step 5 against 0.82 without it and
    0.98 without the wrist error, within the intervals, so it stays off; the wrist error costs
    the fit of one rigid object to the shifted patches, not the triplets' distances.
    features_within_grasp: a contact's normal and FPFH from its own grasp's points only
    (static; off: the paper's, from the whole fused cloud; an addition to the paper). Where two
    grasps' patches overlap, their points lie apart by the difference of two wrist errors (about
    7 mm per axis underwater, as much as the 7 and 10 mm radii), so neighbourhoods that mix them
    give normals and features of a surface that is not there. Needs the grasp ids, as
    ``triplets_within_grasp``. On the same 60 ``underwater6`` runs: 0.78 at step 5 against
    0.82, within the interval, so it stays off: the features are not what the wrist error
    costs the search.
    focus_share: the share of registrations (traced, in [0, 1]; 0, the default, is the paper's
    uniform search) whose first row is drawn only among the pruned rows of the objects a
    ``focus`` mask names, which BRICPPF sets to the objects its live particles hold (an addition
    to the paper, for large databases). With the per-object quota a registration's first row is
    of the true object with probability 1/O whatever W is, so at O = 1,000 a step's 3,000
    registrations propose it about three times; once the filter holds it, a focused share
    proposes it about O / (held objects) times as often. Where the mask names no candidate row
    the registration draws from all of them. It needs ``prune_per_object`` (its candidates).
    Measured at 0.5 on the 2-core CPU's 999-object protocol (18 runs,
    ``experiments/results/scale.md``): 0.61 against 0.78 at step 10, within
    the intervals; until the filter holds the true object, a focused draw is one the uniform
    search no longer makes. So it stays 0.
    """

    n_triplets: int = 15
    n_registrations: int = 200
    w_prune: int = 3000
    d_outlier: float = 0.2
    min_spacing: float = 0.02
    dist_tol: float = 0.006
    normal_radius: float = 0.007
    feature_radius: float = 0.010
    k_neighbors: int = 32
    min_neighbors: int = 4
    boundary_offset: float = 0.6
    eval_points: int = 512
    screen_points: int = 64
    screen_keep: int = 256
    cloud_points: int = 1024
    triplet_batch: int = 0
    refine_top: int = 16
    refine_iter: int = 15
    prune_per_object: bool = False
    object_shortlist: int = 0
    shortlist_scope: str = "triplet"
    blocked_selection: bool | None = None
    argmin_quota: int = 4
    geometric_registrations: int = 0
    triplets_within_grasp: bool = False
    features_within_grasp: bool = False
    focus_share: float = 0.0

    @property
    def candidate_entries(self) -> int:
        """The entries the candidate ranking handles per run in one fused kernel:
        ``(triplet_batch or n_triplets) × n_registrations × 3 × w_prune``."""
        return (self.triplet_batch or self.n_triplets) * self.n_registrations * 3 * self.w_prune

    @property
    def max_runs_per_call(self) -> int:
        """The most runs one vmapped call may hold: past 2³¹ :attr:`candidate_entries` in a call
        the ranking's 32-bit indexing can overflow (an illegal-address error on an H100 at 100
        runs of the paper's settings). 79 runs at the paper's N, R and W; a smaller
        ``triplet_batch`` raises it (397 runs at 3)."""
        return max(1, (2**31 - 1) // self.candidate_entries)

    def __post_init__(self):
        for name in ("n_triplets", "n_registrations", "w_prune", "eval_points", "screen_points",
                     "cloud_points"):
            if getattr(self, name) < 1:
                raise ValueError(f"ransac.{name}: must be ≥ 1, got {getattr(self, name)}")
        if (self.screen_keep < 0 or self.refine_top < 0 or self.triplet_batch < 0 or self.object_shortlist < 0
                or self.argmin_quota < 0):
            raise ValueError("ransac.screen_keep, ransac.refine_top, ransac.triplet_batch, "
                             "ransac.object_shortlist and ransac.argmin_quota must be ≥ 0")
        if not -1 <= self.geometric_registrations <= self.n_registrations:
            raise ValueError(f"ransac.geometric_registrations: must be between 0 and n_registrations "
                             f"({self.n_registrations}), or −1 for all of them; got {self.geometric_registrations}")
        if self.shortlist_scope not in ("triplet", "cloud"):
            raise ValueError(f"ransac.shortlist_scope: expected 'triplet' (each triplet its own objects) or "
                             f"'cloud' (one shortlist per cloud), got {self.shortlist_scope!r}")
        if self.object_shortlist > 0 and not self.prune_per_object:
            raise ValueError("ransac.object_shortlist: shortlists the objects of the per-object prune; set "
                             "ransac.prune_per_object=true as well (or object_shortlist=0)")
        check_number("ransac.d_outlier", self.d_outlier, lo=0, lo_open=True,
                     why="eq. 5 divides by it: 0 makes every distance an outlier")
        for name in ("dist_tol", "normal_radius", "feature_radius"):
            check_number(f"ransac.{name}", getattr(self, name), lo=0, lo_open=True)
        check_number("ransac.min_spacing", self.min_spacing, lo=0)
        check_number("ransac.focus_share", self.focus_share, lo=0, hi=1,
                     why="the share of registrations drawn among the objects the filter holds")
        if isinstance(self.focus_share, (int, float)) and self.focus_share > 0 and not self.prune_per_object:
            raise ValueError("ransac.focus_share: starts registrations from the per-object prune's rows of the "
                             "objects the filter holds; set ransac.prune_per_object=true as well (or focus_share=0)")


#: The paper's cases a-d of Fig. 13: (N, R).
PAPER_CASES = {"a": (15, 200), "b": (50, 200), "c": (50, 500), "d": (100, 1000)}


class CloudFeatures(NamedTuple):
    """normals: (M, 3); features: (M, 33); interior: (M,) bool."""

    normals: jax.Array
    features: jax.Array
    interior: jax.Array


class Hypotheses(NamedTuple):
    """obj: (H,) int32; T_world_obj: (H, 4, 4); log_w: (H,) eq. 6 in log space (−inf: invalid)."""

    obj: jax.Array
    T_world_obj: jax.Array
    log_w: jax.Array


def cloud_features(points: jax.Array, mask: jax.Array, params: RansacParams = RansacParams(),
                   grasp: jax.Array | None = None) -> CloudFeatures:
    """Normals, FPFH and the interior flag of a tactile cloud (M, 3) with mask (M,); with
    ``grasp`` (M,), each point's neighbourhoods hold its own grasp's points only
    (``params.features_within_grasp``)."""
    k = params.k_neighbors
    n_idx, n_ok = radius_neighbors(points, mask, params.normal_radius, k, group=grasp)
    normals, _ = estimate_normals(points, n_idx, n_ok)
    w = mask.astype(points.dtype)
    centroid = jnp.sum(points * w[:, None], 0) / jnp.maximum(jnp.sum(w), 1.0)
    normals = orient_normals(normals, points - centroid)
    f_idx, f_ok = radius_neighbors(points, mask, params.feature_radius, k, group=grasp)
    feats = fpfh(points, normals, f_idx, f_ok)
    cnt = jnp.sum(f_ok, 1)
    mean = jnp.sum(points[f_idx] * f_ok[..., None], 1) / jnp.maximum(cnt, 1)[:, None]
    off = jnp.linalg.norm(mean - points, axis=-1)
    interior = mask & (cnt >= params.min_neighbors) & (off < params.boundary_offset * params.feature_radius)
    return CloudFeatures(normals, jnp.where(mask[:, None], feats, 0.0), interior)


def sample_triplet(key: jax.Array, points: jax.Array, ok: jax.Array, min_spacing: jax.Array,
                   grasp: jax.Array | None = None):
    """Indices (3,) of three ``ok`` points pairwise ≥ ``min_spacing`` apart, the third at least
    ``min_spacing / 4`` off the line through the first two, and whether they were found.

    With ``grasp`` (each point's grasp id) the second and third points come from the first's
    grasp wherever that grasp has such a point (else from any): the points of one grasp share
    its wrist error, so their distances, which registration matches, are free of it."""
    k1, k2, k3 = jax.random.split(key, 3)
    pick = lambda k, m: jax.random.categorical(k, jnp.where(m, 0.0, -jnp.inf))
    i1 = pick(k1, ok)
    same = None if grasp is None else grasp == grasp[i1]
    own = lambda m: m if same is None else jnp.where((m & same).any(), m & same, m)
    far1 = ok & (jnp.linalg.norm(points - points[i1], axis=-1) >= min_spacing)
    ok2 = own(far1)
    i2 = pick(k2, ok2)
    # the third point also keeps a quarter of the spacing off the line through the first two:
    # a (nearly) collinear triplet leaves the rotation about that line undetermined
    u = points[i2] - points[i1]
    u = u / jnp.maximum(jnp.linalg.norm(u), 1e-12)
    r = points - points[i1]
    off_line = jnp.linalg.norm(r - (r @ u)[:, None] * u, axis=-1)
    ok3 = own(far1 & (jnp.linalg.norm(points - points[i2], axis=-1) >= min_spacing)
              & (off_line >= 0.25 * min_spacing))
    i3 = pick(k3, ok3)
    return jnp.stack([i1, i2, i3]), ok.any() & ok2.any() & ok3.any()


def feature_sq_distances(features: jax.Array, f: jax.Array) -> jax.Array:
    """Squared Euclidean distances of the rows of ``features`` (..., 33) to f (33,), less the
    constant |f|²: the order stage 3 ranks rows by. (...,)"""
    return jnp.sum(features * features, -1) - 2.0 * features @ f


def prune(feat_matrix: jax.Array, f: jax.Array, w: int, row_ok: jax.Array | None = None) -> jax.Array:
    """Rows (W,) of the W nearest features to f (33,) in the index (F, 33) (exact, Euclidean),
    among the rows where ``row_ok`` (F,) holds (all rows if None)."""
    d2 = feature_sq_distances(feat_matrix, f)
    if row_ok is not None:
        d2 = jnp.where(row_ok, d2, jnp.inf)
    return jax.lax.top_k(-d2, w)[1]


def per_object_quota(w: int, n_objects: int, n_coarse: int) -> int:
    """k of :func:`prune_per_object`: the rows it keeps per object, max(1, W // O), at most the
    Nc coarse slots an object has (static)."""
    return max(1, min(w // n_objects, n_coarse))


def first_rows(db) -> jax.Array:
    """(O,) the row of each object's first feature in ``feat_matrix``: rows are object by object,
    each object's valid coarse points first (assemble_arrays)."""
    count = jnp.sum(db.coarse_mask, 1)
    return jnp.cumsum(count) - count


def _ordered_key(d: jax.Array) -> jax.Array:
    """int32 keys of float32 ``d`` in the floats' order (−0 taken as +0; no NaN): the bits of a
    non-negative float, and the bits with the magnitude's flipped for a negative one."""
    bits = jax.lax.bitcast_convert_type(jnp.where(d == 0, jnp.zeros_like(d), d).astype(jnp.float32), jnp.int32)
    return bits ^ ((bits >> 31) & jnp.int32(0x7FFFFFFF))


def smallest_k(d: jax.Array, k: int, argmin_quota: int = 0) -> tuple[jax.Array, jax.Array]:
    """The k smallest entries of ``d`` (..., n) along its last axis, ascending, and their indices
    (..., k): ``-top_k(-d, k)[0], top_k(-d, k)[1]`` (ties to the lower index, as ``top_k``'s).

    Where k ≤ ``argmin_quota`` (static) by k passes of ``argmin`` over (key, index) pairs, each
    pass keeping only the pairs after the last one taken, instead of a sort. Each pass is one
    fused read of ``d``, where a GPU's ``top_k`` sorts each row whole whatever k is (stage 3 at
    1,000 objects keeps 3 of every block of 512 rows). A Python loop over k ≤ a few passes,
    not over data."""
    if k > argmin_quota:
        neg, i = jax.lax.top_k(-d, k)
        return -neg, i
    key = _ordered_key(d)
    idx = jax.lax.broadcasted_iota(jnp.int32, d.shape, d.ndim - 1)
    last_key = jnp.full(d.shape[:-1] + (1,), jnp.iinfo(jnp.int32).min, jnp.int32)
    last_i = jnp.full(d.shape[:-1] + (1,), -1, jnp.int32)
    taken = []
    for _ in range(k):
        after = (key > last_key) | ((key == last_key) & (idx > last_i))
        # INT32 max is a NaN's key, above +inf's: a pass never takes a pair already taken
        i = jnp.argmin(jnp.where(after, key, jnp.iinfo(jnp.int32).max), -1, keepdims=True).astype(jnp.int32)
        last_key, last_i = jnp.take_along_axis(key, i, -1), i
        taken.append(i)
    i = jnp.concatenate(taken, -1)
    return jnp.take_along_axis(d, i, -1), i


def use_blocked_selection(blocked: bool | None) -> bool:
    """Whether stage 3 ranks in blocks (``ransac.blocked_selection``): the flag where it is set;
    where it is None, on unless the default backend is a CPU (the faster on each, issue 25).
    The two give the same rows, so the choice changes time, not answers."""
    return jax.default_backend() != "cpu" if blocked is None else bool(blocked)


def selects_in_blocks(db, k: int, blocked: bool | None) -> bool:
    """Whether :func:`prune_per_object` ranks a quota of k rows per object in blocks
    (:func:`prune_blocked`): where ``blocked`` asks for it (:func:`use_blocked_selection`) and k
    fits one block."""
    return use_blocked_selection(blocked) and k <= db.feat_blocks.shape[1]


def prune_per_object(db, f: jax.Array, w: int, blocked: bool | None = False,
                     argmin_quota: int = 0) -> tuple[jax.Array, jax.Array]:
    """Rows (O·k,) of the k = :func:`per_object_quota` nearest features to f (33,) of each of the
    O objects, nearest first, and which of them are real (O·k,): a slot is not where its object
    has fewer than k coarse points or is marked unknown (its row is then the object's first).

    One ``top_k`` over each object's Nc padded slots (the database's (O, Nc, 33) features), or,
    with ``blocked`` (static; ``ransac.blocked_selection``; None: :func:`use_blocked_selection`),
    :func:`prune_blocked`: the same rows over the rows that exist, in shorter sorts. Either
    selects by ``argmin`` passes where k ≤ ``argmin_quota`` (static; :func:`smallest_k`)."""
    O, Nc = db.coarse_mask.shape
    k = per_object_quota(w, O, Nc)
    if selects_in_blocks(db, k, blocked):
        return prune_blocked(db, f, k, argmin_quota)
    d2 = feature_sq_distances(db.features, f)                                      # (O, Nc)
    ok = db.coarse_mask & db.known[:, None]
    _, idx = smallest_k(jnp.where(ok, d2, jnp.inf), k, argmin_quota)               # (O, k)
    real = jnp.take_along_axis(ok, idx, 1)
    first = first_rows(db)[:, None]
    return jnp.where(real, first + idx, first).reshape(-1).astype(jnp.int32), real.reshape(-1)


def prune_blocked(db, f: jax.Array, k: int, argmin_quota: int = 0) -> tuple[jax.Array, jax.Array]:
    """:func:`prune_per_object` (k rows per object, k at most the block length; static) in two
    rounds over the database's object-aligned blocks (``db.feat_blocks``,
    :func:`~tactile_jax.objects.database.feature_blocks`): the k nearest of each block of real
    rows, then the k nearest of each object among its blocks' candidates (an object's k nearest
    lie among its blocks' k nearest). One ``top_k`` per object ranks O · Nc entries (45 × 6,747
    for paper45, 3.3 times the 93,134 rows, since the largest object sets Nc); the blocks rank
    the rows that exist, in sorts of 512 and of Bmax · k entries. Ties go to the lower row in
    both rounds, as ``top_k``'s do, so the rows are those of one ``top_k`` per object up to rows
    whose float32 distances tie to rounding (the two products round differently). On a GPU,
    where ``top_k`` sorts each row whole, it is 4.1 times the faster (H200, 64 runs: 0.294
    against 1.216 ms per run-step, every selection equal, ``experiments/bench_profile.py
    --selection-only``); on a 2-core CPU it is the slower (194 against 146 ms per run-step at
    2 runs; XLA's CPU ``top_k`` is a partial sort). Hence on by default everywhere but on a
    CPU (:func:`use_blocked_selection`). Both rounds select by ``argmin`` passes where
    k ≤ ``argmin_quota`` (static; :func:`smallest_k`, the same rows)."""
    O = db.coarse_mask.shape[0]
    blocks, per_object = db.feat_blocks, db.object_blocks                          # (B, L), (O, Bmax)
    row = jnp.maximum(blocks, 0)
    ok = (blocks >= 0) & db.known[db.feat_obj[row]]
    # the gather does not depend on f: under vmap over features and runs it runs once
    d, i = smallest_k(jnp.where(ok, feature_sq_distances(db.feat_matrix[row], f), jnp.inf), k, argmin_quota)
    cand = jnp.take_along_axis(row, i, 1)                                          # (B, k)
    b = jnp.maximum(per_object, 0)
    d = jnp.where((per_object >= 0)[..., None], d[b], jnp.inf).reshape(O, -1)      # (O, Bmax·k)
    d, j = smallest_k(d, k, argmin_quota)                                          # (O, k)
    real = d < jnp.inf
    rows = jnp.where(real, jnp.take_along_axis(cand[b].reshape(O, -1), j, 1), first_rows(db)[:, None])
    return rows.reshape(-1).astype(jnp.int32), real.reshape(-1)


def nearest_in_objects(db, f: jax.Array) -> jax.Array:
    """(O,) the nearest squared feature distance of f (33,) among each object's rows; +inf for an
    object marked unknown or with no coarse point (never a candidate)."""
    ok = db.coarse_mask & db.known[:, None]                                       # (O, Nc)
    return jnp.min(jnp.where(ok, feature_sq_distances(db.features, f), jnp.inf), 1)


def prune_objects(db, f3: jax.Array, w: int, objs: jax.Array) -> tuple[jax.Array, jax.Array]:
    """Rows (3, M·k) and which are real (3, M·k) for one triplet's features f3 (3, 33): the
    k = :func:`per_object_quota` (W, M) nearest rows of each of the M objects ``objs`` (M,), for
    each point. Slots of an object marked unknown, or past its coarse points, are not real."""
    Nc = db.coarse_mask.shape[1]
    k = per_object_quota(w, objs.shape[0], Nc)
    ok_m = (db.coarse_mask & db.known[:, None])[objs]                             # (M, Nc)
    d2 = jax.vmap(lambda f: jnp.where(ok_m, feature_sq_distances(db.features[objs], f), jnp.inf))(f3)
    neg, idx = jax.lax.top_k(-d2, k)                                              # (3, M, k)
    offset = first_rows(db)[objs]
    return (offset[None, :, None] + idx).reshape(3, -1).astype(jnp.int32), jnp.isfinite(neg).reshape(3, -1)


def prune_shortlist(db, f3: jax.Array, w: int, m: int) -> tuple[jax.Array, jax.Array]:
    """Rows (3, M·k) and which are real (3, M·k) for one triplet's features f3 (3, 33): the
    M = min(m, O) objects whose nearest features lie nearest to the triplet (score: the sum
    over its three points of the point's nearest squared feature distance in the object; a
    triplet needs all three in one object), then :func:`prune_objects` of those. Objects marked
    unknown, or with no coarse point, score +inf and are never candidates (their slots are not
    real)."""
    M = min(m, db.coarse_mask.shape[0])
    # the score needs only each object's nearest row (a min over all O · Nc rows); the top-k
    # (a sort) runs on the M shortlisted objects only
    near = jax.vmap(lambda f: nearest_in_objects(db, f))(f3)                      # (3, O)
    _, objs = jax.lax.top_k(-jnp.sum(near, 0), M)                                 # (M,)
    return prune_objects(db, f3, w, objs)


def cloud_shortlist(db, f: jax.Array, tri_ok: jax.Array, m: int) -> jax.Array:
    """The M = min(m, O) objects (M,) that best explain all of a cloud's triplet points at once
    (``shortlist_scope="cloud"``): features f (N, 3, 33) of the N triplets, of which those where
    ``tri_ok`` (N,) holds count. Score: the sum over those 3·N points of each point's nearest
    squared feature distance in the object. The object on the table holds every patch the hand
    touched, so its score is near the least, whereas a triplet's three points alone are often
    matched as well by many objects (:func:`prune_shortlist`). Objects marked unknown, or with
    no coarse point, are never shortlisted ahead of a known one."""
    M = min(m, db.coarse_mask.shape[0])
    # one triplet at a time: the (3, O, Nc) distances of all N at once would not fit per run
    near = jax.lax.map(lambda f3: jax.vmap(lambda f_: nearest_in_objects(db, f_))(f3), f)   # (N, 3, O)
    never = jnp.isinf(near[0, 0])                   # unknown or empty objects: +inf for every f
    score = jnp.sum(jnp.where(tri_ok[:, None, None], near, 0.0), (0, 1))
    _, objs = jax.lax.top_k(-jnp.where(never, jnp.inf, score), M)
    return objs


def prune_triplets(db, f: jax.Array, tri_ok: jax.Array, params: RansacParams) -> tuple[jax.Array, jax.Array]:
    """Stage 3 for a cloud's N triplets, features f (N, 3, 33) of which those where ``tri_ok``
    (N,) holds were found: the pruned rows (N, 3, W') of each triplet point and which of them
    are candidates (N, 3, W'; W' is W, or the quota's k slots per object kept), as ``params``
    choose (the module docstring's stage 3: the exact top-W, the per-object quota, or a
    shortlist of objects per triplet or per cloud). Objects marked unknown (db.known, the
    open-set protocol) are never candidates."""
    W, O = min(params.w_prune, db.feat_matrix.shape[0]), db.coarse_mask.shape[0]
    if params.prune_per_object and 0 < params.object_shortlist < O:
        if params.shortlist_scope == "cloud":
            objs = cloud_shortlist(db, f, tri_ok, params.object_shortlist)
            return jax.lax.map(lambda f3: prune_objects(db, f3, W, objs), f)
        # one triplet at a time: the (3, O, Nc) distances of all N at once would hold N times
        # the memory, which a 1,000-object index cannot spare per run
        return jax.lax.map(lambda f3: prune_shortlist(db, f3, W, params.object_shortlist), f)
    if params.prune_per_object:
        return jax.vmap(jax.vmap(lambda f_: prune_per_object(db, f_, W, params.blocked_selection,
                                                             params.argmin_quota)))(f)
    row_ok = db.known[db.feat_obj]
    rows = jax.vmap(jax.vmap(lambda f_: prune(db.feat_matrix, f_, W, row_ok)))(f)   # (N, 3, W)
    return rows, jnp.ones(rows.shape, bool)


def _mix32(x: jax.Array) -> jax.Array:
    """The murmur3 32-bit finaliser: a bijective integer hash with full avalanche."""
    x = x ^ (x >> 16)
    x = x * jnp.uint32(0x85EBCA6B)
    x = x ^ (x >> 13)
    x = x * jnp.uint32(0xC2B2AE35)
    return x ^ (x >> 16)


def hashed_choice(seed: jax.Array, mask: jax.Array) -> jax.Array:
    """Index of a uniformly chosen True entry of ``mask`` (W,) from one uint32 ``seed``; 0 if none.

    Each entry gets the hash of (seed, index) as a random rank and the largest ranked True entry
    wins: one fused elementwise-and-reduce pass with no (W,) intermediate, where
    ``jax.random.categorical`` would draw W Gumbels and a cumulative-sum search would materialise
    W counts. The registrations make 2·N·R such draws per cloud, each over W = 3000 candidates.
    """
    i = jnp.arange(mask.shape[0], dtype=jnp.uint32)
    rank = _mix32(i * jnp.uint32(0x9E3779B1) + _mix32(seed))
    return jnp.argmax(jnp.where(mask, rank, jnp.uint32(0)))


def held_rows(rows_ok: jax.Array | None, row_obj: jax.Array, focus: jax.Array) -> tuple[jax.Array, jax.Array]:
    """Which of a triplet's candidate rows (``rows_ok`` (3, W), their objects ``row_obj`` (3, W))
    are of an object the mask ``focus`` (O,) holds, (3, W), and whether each point has one, (3,):
    computed once per triplet, not per registration. A focus draws among the per-object prune's
    candidates: without them (``rows_ok`` None) it is refused."""
    if rows_ok is None:
        raise ValueError("a focus needs the candidates rows_ok of the per-object prune (ransac.prune_per_object)")
    held = rows_ok & focus[row_obj]
    return held, held.any(axis=1)


def start_row(u: jax.Array, key: jax.Array, ok: jax.Array, held: jax.Array, held_any: jax.Array,
              focus_share) -> jax.Array:
    """Index of one registration's first row among W candidates ``ok`` (W,), from the uint32
    ``u``: with probability ``focus_share`` (drawn from ``key``) among the ``held`` ones (W,)
    where there are any (``held_any``), else among all (:class:`RansacParams`). One ranking of
    the W entries, as without a focus (the candidate ranking's size, which bounds the runs per
    call, is unchanged), and without the focused draw the very row the unfocused search draws."""
    take = (jax.random.uniform(key) < focus_share) & held_any
    return hashed_choice(u, jnp.where(take, held, ok))


def register_triplet(key: jax.Array, db, rows: jax.Array, p_world: jax.Array, n: int, dist_tol: float,
                     rows_ok: jax.Array | None = None, n_geometric: int = 0,
                     focus: jax.Array | None = None, focus_share=0.0):
    """R = ``n`` registrations of one cloud triplet p_world (3, 3) against pruned rows (3, W),
    of which only those where ``rows_ok`` (3, W) holds are candidates (all if None).

    The last ``n_geometric`` of them (static; −1: all n) are *geometric* (an addition to the paper,
    :class:`RansacParams`): registration i fixes triplet point j = i mod 3 to one of its pruned
    rows, and draws the other two points' partners from every coarse point of that row's object,
    by the inter-point distances alone.

    ``focus`` (O,) bool and ``focus_share``: a share of the registrations draws its first row
    among the candidates of the objects ``focus`` holds (:func:`start_row`; it needs
    ``rows_ok``, the per-object prune's candidates); None: none.

    Returns obj (n,), T_world_obj (n, 4, 4) and validity (n,).
    """
    n_geometric = n if n_geometric < 0 else n_geometric
    if n_geometric > n:
        raise ValueError(f"register_triplet: n_geometric={n_geometric} of only n={n} registrations")
    if n_geometric:
        k_f, k_g = jax.random.split(key)
        f = (register_triplet(k_f, db, rows, p_world, n - n_geometric, dist_tol, rows_ok, 0, focus, focus_share)
             if n > n_geometric else None)
        g = register_geometric(k_g, db, rows, p_world, n_geometric, dist_tol, rows_ok, focus, focus_share)
        return g if f is None else jax.tree.map(lambda a, b: jnp.concatenate([a, b]), f, g)
    obj = db.feat_obj[rows]                                              # (3, W)
    q = db.coarse_points[obj, db.feat_point[rows]]                       # (3, W, 3) object frame
    d12 = jnp.linalg.norm(p_world[0] - p_world[1])
    d13 = jnp.linalg.norm(p_world[0] - p_world[2])
    d23 = jnp.linalg.norm(p_world[1] - p_world[2])
    W = rows.shape[1]
    if focus is not None:
        held, held_any = held_rows(rows_ok, obj, focus)

    def one(k):
        u = jax.random.bits(k, (3,), jnp.uint32)
        if rows_ok is None:
            a, a_ok = (u[0] % W).astype(jnp.int32), True
        else:
            a = (hashed_choice(u[0], rows_ok[0]) if focus is None else
                 start_row(u[0], jax.random.fold_in(k, 1), rows_ok[0], held[0], held_any[0], focus_share))
            a_ok = rows_ok[0, a]
        o, qa = obj[0, a], q[0, a]
        ok_b = (obj[1] == o) & (jnp.abs(jnp.linalg.norm(q[1] - qa, axis=-1) - d12) < dist_tol)
        ok_b = ok_b if rows_ok is None else ok_b & rows_ok[1]
        b = hashed_choice(u[1], ok_b)
        qb = q[1, b]
        ok_c = ((obj[2] == o) & (jnp.abs(jnp.linalg.norm(q[2] - qa, axis=-1) - d13) < dist_tol)
                & (jnp.abs(jnp.linalg.norm(q[2] - qb, axis=-1) - d23) < dist_tol))
        ok_c = ok_c if rows_ok is None else ok_c & rows_ok[2]
        c = hashed_choice(u[2], ok_c)
        T = kabsch(jnp.stack([qa, qb, q[2, c]]), p_world)
        return o, T, a_ok & ok_b.any() & ok_c.any()

    return jax.vmap(one)(jax.random.split(key, n))


def register_geometric(key: jax.Array, db, rows: jax.Array, p_world: jax.Array, n: int, dist_tol: float,
                       rows_ok: jax.Array | None = None, focus: jax.Array | None = None, focus_share=0.0):
    """``n`` geometric registrations of one cloud triplet p_world (3, 3): registration i fixes
    point j = i mod 3 to a uniformly drawn candidate of its pruned rows (3, W) (where ``rows_ok``
    holds), then draws the partner of point j+1 uniformly among the object's coarse points at the
    cloud's distance from it (within ``dist_tol``), and that of point j+2 among those at both
    distances. Only one of the three points leans on its feature, so a triplet on a featureless
    surface, whose true rows survive the pruning for only some of its points, still yields the
    true object near its pose. The cost is the object's coarse points (up to Nc) per draw
    instead of W. ``focus``, ``focus_share``: as :func:`register_triplet`. Returns obj (n,),
    T_world_obj (n, 4, 4) and validity (n,)."""
    W = rows.shape[1]
    if focus is not None:
        held, held_any = held_rows(rows_ok, db.feat_obj[rows], focus)

    def one(k, i):
        j = i % 3
        perm = (j + jnp.arange(3)) % 3
        p = p_world[perm]                                                   # point j first
        d01, d02, d12 = (jnp.linalg.norm(p[0] - p[1]), jnp.linalg.norm(p[0] - p[2]),
                         jnp.linalg.norm(p[1] - p[2]))
        u = jax.random.bits(k, (3,), jnp.uint32)
        r_ok = jnp.ones((W,), bool) if rows_ok is None else rows_ok[j]
        a = (hashed_choice(u[0], r_ok) if focus is None else
             start_row(u[0], jax.random.fold_in(k, 1), r_ok, held[j], held_any[j], focus_share))
        row = rows[j, a]
        o = db.feat_obj[row]
        Q, M = db.coarse_points[o], db.coarse_mask[o]                       # (Nc, 3) object frame
        qa = Q[db.feat_point[row]]
        da = jnp.linalg.norm(Q - qa, axis=-1)
        ok_b = M & (jnp.abs(da - d01) < dist_tol)
        b = hashed_choice(u[1], ok_b)
        qb = Q[b]
        ok_c = M & (jnp.abs(da - d02) < dist_tol) & (jnp.abs(jnp.linalg.norm(Q - qb, axis=-1) - d12) < dist_tol)
        c = hashed_choice(u[2], ok_c)
        T = kabsch(jnp.stack([qa, qb, Q[c]]), p)
        return o, T, r_ok[a] & ok_b.any() & ok_c.any()

    return jax.vmap(one)(jax.random.split(key, n), jnp.arange(n))


def random_valid_subset(key: jax.Array, points: jax.Array, mask: jax.Array, n: int):
    """Up to ``n`` (static) random valid points of a masked cloud: (min(n, M), 3) and their mask
    (valid points first, so padding is only used when fewer than n are valid)."""
    order = random_valid_order(key, mask, n)
    return points[order], mask[order]


def random_valid_order(key: jax.Array, mask: jax.Array, n: int) -> jax.Array:
    """The indices (min(n, M),) :func:`random_valid_subset` takes, to gather other per-point arrays."""
    n = min(n, mask.shape[0])
    return jnp.argsort(jnp.where(mask, jax.random.uniform(key, mask.shape), 2.0))[:n]


class Triplets(NamedTuple):
    """Stages 1-3 of Batch RANSAC for one cloud: the reduced cloud (P, 3) and its mask (P,), its
    features, the N triplets' point indices (N, 3), whether each was found (N,), the W pruned
    index rows of each triplet point (N, 3, W), and which of them are candidates (N, 3, W; all
    but a per-object prune's empty slots, :func:`prune_per_object`)."""

    points: jax.Array
    mask: jax.Array
    features: CloudFeatures
    idx: jax.Array
    ok: jax.Array
    rows: jax.Array
    rows_ok: jax.Array


def propose_triplets(key: jax.Array, db, points: jax.Array, mask: jax.Array,
                     params: RansacParams = RansacParams(), grasp: jax.Array | None = None) -> Triplets:
    """Stages 1-3 (cloud features, triplet sampling, feature pruning) with the sub-keys
    :func:`batch_ransac` draws from ``key``, so a diagnosis sees the very triplets a step used.
    ``grasp`` (M,): each point's grasp, read with ``params.triplets_within_grasp`` and
    ``params.features_within_grasp``."""
    k_sub, k_tri, _, _ = jax.random.split(key, 4)
    for name in ("triplets_within_grasp", "features_within_grasp"):
        if getattr(params, name) and grasp is None:
            raise ValueError(f"ransac.{name}: the cloud carries no grasp ids; build it with "
                             "empty_cloud(C, grasp_ids=True) (fusion.grasp_ids=true) and pass them")
    grasp = per_point(grasp, mask.shape[0], mask.shape[0], -1, "propose_triplets: grasp")
    order = random_valid_order(k_sub, mask, params.cloud_points)
    points, mask = points[order], mask[order]
    grasp = None if grasp is None else grasp[order]
    feats = cloud_features(points, mask, params, grasp if params.features_within_grasp else None)
    grasp = grasp if params.triplets_within_grasp else None
    big = 1e6
    lo = jnp.min(jnp.where(mask[:, None], points, big), 0)
    hi = jnp.max(jnp.where(mask[:, None], points, -big), 0)
    extent = jnp.max(jnp.where(mask.any(), hi - lo, 0.0))
    # a first small patch still yields triplets, but never closer than a quarter of min_spacing
    spacing = jnp.maximum(jnp.minimum(params.min_spacing, 0.3 * extent), 0.25 * params.min_spacing)
    N = params.n_triplets
    idx, tri_ok = jax.vmap(lambda k: sample_triplet(k, points, feats.interior, spacing, grasp))(
        jax.random.split(k_tri, N))                                      # (N, 3), (N,)
    f = feats.features[idx]                                              # (N, 3, 33)
    rows, rows_ok = prune_triplets(db, f, tri_ok, params)
    return Triplets(points, mask, feats, idx, tri_ok, rows, rows_ok)


def batch_ransac(key: jax.Array, db, points: jax.Array, mask: jax.Array,
                 params: RansacParams = RansacParams(), grasp: jax.Array | None = None,
                 focus: jax.Array | None = None) -> Hypotheses:
    """All N·R weighted hypotheses of Batch RANSAC for one cloud (M, 3) world with mask (M,)
    (and, for ``params.triplets_within_grasp`` or ``features_within_grasp``, each point's grasp (M,);
    ``focus`` (O,) bool: the objects ``params.focus_share`` of the registrations start from).

    Args:
      key: PRNG key (split into triplet, registration and evaluation sub-keys).
      db: the :class:`~tactile_jax.ObjectDatabase`.
    """
    n_given = jnp.shape(points)[0]
    points, mask = masked_cloud(points, mask, "batch_ransac: points")
    grasp = per_point(grasp, n_given, points.shape[0], -1, "batch_ransac: grasp")
    _, _, k_reg, k_eval = jax.random.split(key, 4)
    points, mask, feats, idx, tri_ok, rows, rows_ok = propose_triplets(key, db, points, mask, params, grasp)
    N, R = params.n_triplets, params.n_registrations
    # one triplet's R registrations hold R × W candidate masks: chunk the triplets if asked to
    reg = lambda a: register_triplet(a[0], db, a[1], points[a[2]], R, params.dist_tol,
                                     a[3] if params.prune_per_object else None, params.geometric_registrations,
                                     focus if params.prune_per_object else None, params.focus_share)
    args = (jax.random.split(k_reg, N), rows, idx, rows_ok)
    if 0 < params.triplet_batch < N:
        obj, T, ok = jax.lax.map(reg, args, batch_size=params.triplet_batch)
    else:
        obj, T, ok = jax.vmap(reg)(args)
    ok = ok & tri_ok[:, None]
    obj, T, ok = obj.reshape(-1), T.reshape(-1, 4, 4), ok.reshape(-1)
    # fewer than W known rows: the rest of the W are unknown objects' rows, never hypotheses
    ok = ok & db.known[obj]
    # an invalid sample (no triplet, no consistent partner) may hold a degenerate pose: mask it
    ok = ok & jnp.all(jnp.isfinite(T), axis=(1, 2))
    T = jnp.where(ok[:, None, None], T, jnp.eye(4, dtype=T.dtype))

    # evaluate on a random subset of the valid points (fixed size)
    pe, me = random_valid_subset(k_eval, points, mask, params.eval_points)
    score = jax.vmap(lambda o, T_: log_contact_likelihood(db.field, o, T_, pe, me, params.d_outlier))
    H = obj.shape[0]
    if 0 < params.screen_keep < H and params.screen_points < params.eval_points:
        # the evaluation points are in random order: their head is a random subset too
        n_s = params.screen_points
        screen = jax.vmap(lambda o, T_: log_contact_likelihood(db.field, o, T_, pe[:n_s], me[:n_s],
                                                               params.d_outlier))
        log_w = jnp.where(ok, screen(obj, T), -jnp.inf)
        _, sel = jax.lax.top_k(log_w, params.screen_keep)
        log_w = log_w.at[sel].set(jnp.where(ok[sel], score(obj[sel], T[sel]), -jnp.inf))
    else:
        log_w = jnp.where(ok, score(obj, T), -jnp.inf)
    if min(params.refine_top, H) > 0:
        # triplet poses come from 4.5 mm coarse points: polish the best few with ICP, re-score
        _, top = jax.lax.top_k(log_w, min(params.refine_top, H))
        T_ref, _ = jax.vmap(lambda o, T_: icp(db.field, db.fine_points, o, T_, pe, me, db.fine_normals,
                                              max_iter=params.refine_iter))(obj[top], T[top])
        w_ref = jnp.where(jnp.isfinite(log_w[top]), score(obj[top], T_ref), -jnp.inf)
        good = jnp.isfinite(w_ref) & jnp.all(jnp.isfinite(T_ref), axis=(1, 2))
        T = T.at[top].set(jnp.where(good[:, None, None], T_ref, T[top]))
        log_w = log_w.at[top].set(jnp.where(good, w_ref, log_w[top]))
    return Hypotheses(obj.astype(jnp.int32), T, log_w)


def best(h: Hypotheses):
    """The maximum-weight hypothesis: (obj (), T_world_obj (4, 4), log_w ()); obj = −1 with the
    identity pose and log_w = −inf when no hypothesis is valid (too few interior points yet)."""
    i = jnp.argmax(h.log_w)
    ok = jnp.isfinite(h.log_w[i])
    return (jnp.where(ok, h.obj[i], -1), jnp.where(ok, h.T_world_obj[i], jnp.eye(4, dtype=h.T_world_obj.dtype)),
            h.log_w[i])
