"""Metrics of the experiments (§6.1.3): recognition rate, pose error, confidence intervals, confusion.

* :func:`pose_error` — the paper's pose error: the mean distance between the object's database
  (fine) cloud points at the true and at the estimated pose, defined only when the recognised
  object is the true one, and capped at 4 cm. JAX, one run; ``jax.vmap`` it over runs and steps.
* :func:`pose_error_symmetric` — ADD-S: the mean distance from each point at the true pose to
  the *nearest* point at the estimated pose, so that a pose off by a symmetry of the object costs
  nothing. JAX, brute-force nearest neighbours (Nf² distances per call, or n_query · Nf).
* :func:`symmetric_objects` — which objects a nontrivial rotation maps onto themselves (NumPy,
  cKDTree), so that a hit can use ADD for the others and ADD-S for these.
* :func:`pose_hit` — the estimator acceptance's hit of one estimate (NumPy): the right object
  with ADD below a threshold, or ADD-S for an object with a rotational symmetry.
* :func:`rate_ci` — a recognition rate with its 95 % Wilson score interval (NumPy).
* :func:`mean_ci` — a mean with its 95 % Student-t interval over the valid entries (NumPy).
* :func:`part_recognition_metrics` — Fig. 19's measures of one step of a recognition-by-parts
  run: a correct part among the region's top five (placed or not), and the share of a true part
  the region covers. JAX, one run. :func:`explored_at_first_match` — over a parts experiment's
  records, the share of a true part explored when one was first matched (NumPy).
* :func:`confusion_matrix` — counts of (true object, recognised object), with a last column for
  "no answer" (object −1) (NumPy).
* :func:`auroc`, :func:`threshold_at_rate` — how well a score separates objects not in the
  database from known ones, and a threshold chosen on known objects alone (NumPy; issue 25).

Errors are in metres. Nothing returns NaN: an undefined error comes with ``valid = False`` and the
value 0, and an empty set gives a rate or mean of 0 with ``n = 0``.
"""

from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from .estimation.part_fitting import check_part_placement, overlap_fraction
from .geometry.vec import dot, sq_distances, xyz

#: The paper's cap on the pose error (§6.1.3).
POSE_ERROR_CAP = 0.04

#: Query points of the experiments' ADD-S (:func:`pose_error_symmetric`'s ``n_query``).
ADDS_QUERY_POINTS = 1024


def _clouds(db, obj_true, T_true, T_est):
    P = db.fine_points[obj_true]                                       # (Nf, 3) object frame
    m = db.fine_mask[obj_true]
    a = P @ T_true[:3, :3].T + T_true[:3, 3]
    b = P @ T_est[:3, :3].T + T_est[:3, 3]
    return a, b, m


def pose_error(db, obj_true: jax.Array, T_true: jax.Array, obj_est: jax.Array, T_est: jax.Array,
               cap: float = POSE_ERROR_CAP) -> tuple[jax.Array, jax.Array]:
    """The pose error of §6.1.3 of one estimate.

    Args:
      obj_true, obj_est: () int object ids (obj_est −1: no answer); T_true, T_est: (4, 4)
        T_world_obj.

    Returns ``(error (), valid ())``: min(mean_i ‖T_true p_i − T_est p_i‖, cap) over the true
    object's fine points, and whether it is defined (the recognised object is the true one).
    """
    a, b, m = _clouds(db, obj_true, T_true, T_est)
    diff = xyz(a - b)
    d = jnp.sqrt(dot(diff, diff) + 1e-30)
    e = jnp.sum(jnp.where(m, d, 0.0)) / jnp.maximum(jnp.sum(m), 1)
    valid = obj_est == obj_true
    return jnp.where(valid, jnp.minimum(e, cap), 0.0), valid


def pose_error_symmetric(db, obj_true: jax.Array, T_true: jax.Array, obj_est: jax.Array,
                         T_est: jax.Array, cap: float = POSE_ERROR_CAP,
                         n_query: int | None = None) -> tuple[jax.Array, jax.Array]:
    """ADD-S of one estimate: like :func:`pose_error`, with nearest-point distances.

    ``n_query``: average over at most this many of the true cloud's points, evenly strided
    through its (spatially ordered) fine points, each still matched against *every* point of the
    estimated cloud (static; None: all points, exact). The brute force costs Nf² distances per
    call; the paper45 database has up to 20,786 fine points, so exact ADD-S of one run-step is
    0.43 G distances, 0.16 s on two CPU cores (the pitcher; 2.3 s with the distances summed over
    a trailing axis of 3). The experiments use 1,024 query points (:data:`ADDS_QUERY_POINTS`,
    20× cheaper: 9 ms); an object with fewer fine points
    than ``n_query`` is exact, and for a larger one this is a systematic sample of the mean
    (measured on the 45 objects a few mm off: within 2.7-4.0 % of the exact value, at most 2.1
    standard errors of a random sample of as many points; tests/test_metrics.py).
    """
    a, b, m = _clouds(db, obj_true, T_true, T_est)
    qm = m
    if n_query is not None and n_query < a.shape[0]:
        n = jnp.sum(m)                                  # the mask is a prefix (valid points first)
        k = jnp.arange(n_query)
        idx = jnp.where(n <= n_query, k, (k * n) // n_query)
        a, qm = a[idx], k < n

    # the masked points moved 1,000 km away rather than a select over every distance; with
    # geometry.sq_distances the brute force ran 15× faster on the CPU (the same distances up to
    # float rounding, 5e-10 m)
    b = jnp.where(m[:, None], b, 1e6)

    def nearest(p):
        return jnp.sqrt(jnp.min(sq_distances(p[None], b)[0]) + 1e-30)

    d = jax.lax.map(nearest, a, batch_size=256)
    e = jnp.sum(jnp.where(qm, d, 0.0)) / jnp.maximum(jnp.sum(qm), 1)
    valid = obj_est == obj_true
    return jnp.where(valid, jnp.minimum(e, cap), 0.0), valid


def symmetry_of_points(points: np.ndarray, tol: float = 0.0015, min_shift: float = 0.005):
    """The largest-shift rotation that maps a point cloud onto itself, if any (NumPy, cKDTree).

    Candidates: rotations about the cloud's centroid, about its three principal axes and the
    frame's x, y, z axes (the principal axes are arbitrary where the inertia is isotropic, as for
    a cube), by 2π k / n for n in 2, 3, 4, 5, 6, 8, 12. A candidate is a symmetry when the
    rotated cloud's mean nearest-point distance to the original (ADD-S) is below ``tol`` while
    points move by ``min_shift`` or more on average (ADD): the poses it relates are
    indistinguishable, but ADD would call them ``min_shift`` apart. The default ``tol`` suits the
    databases' 2.5 mm fine clouds: over the 45 built-in objects, true symmetries give 0.2-1.2 mm
    (a scan samples the two sides differently), the closest non-symmetry 1.7 mm (the pipe elbow).

    Returns ``(symmetric, R)``: whether one was found, and that (3, 3) rotation (identity if not).
    """
    from scipy.spatial import cKDTree
    from scipy.spatial.transform import Rotation
    p = np.asarray(points, np.float64)
    c = p.mean(0)
    q = p - c
    _, vecs = np.linalg.eigh(np.cov(q.T))
    axes = list(vecs.T) + list(np.eye(3))
    angles = sorted({round(2 * np.pi * k / n, 9) for n in (2, 3, 4, 5, 6, 8, 12) for k in range(1, n)})
    tree = cKDTree(q)
    best, R_best = 0.0, np.eye(3)
    for a in axes:
        for th in angles:
            R = Rotation.from_rotvec(th * a / np.linalg.norm(a)).as_matrix()
            r = q @ R.T
            shift = np.linalg.norm(r - q, axis=1).mean()
            if shift < min_shift or shift <= best:
                continue
            if tree.query(r, distance_upper_bound=10 * tol)[0].clip(max=10 * tol).mean() < tol:
                best, R_best = shift, R
    return best > 0, R_best


def symmetric_objects(db, tol: float = 0.0015, min_shift: float = 0.005) -> np.ndarray:
    """(O,) bool: which objects of ``db`` have a rotational symmetry (:func:`symmetry_of_points`
    on each fine cloud). The estimator acceptance counts a hit on these with ADD-S, on the rest
    with ADD."""
    fine, mask = np.asarray(db.fine_points), np.asarray(db.fine_mask)
    return np.array([symmetry_of_points(fine[o][mask[o]], tol, min_shift)[0] for o in range(len(fine))])


class PoseHit(NamedTuple):
    """hit: the acceptance's verdict; add, adds: ADD and ADD-S (m, inf when the object is wrong)."""

    hit: bool
    add: float
    adds: float


def pose_hit(db, obj_true: int, T_true: np.ndarray, obj_est: int, T_est: np.ndarray, symmetric: bool,
             thresh: float = 0.005) -> PoseHit:
    """Whether one estimate is a hit: ``obj_est == obj_true`` and ADD < ``thresh``, or ADD-S <
    ``thresh`` when the object is ``symmetric`` (see :func:`symmetric_objects`). NumPy (cKDTree),
    over the true object's fine points; T_true, T_est: (4, 4) T_world_obj."""
    from scipy.spatial import cKDTree
    if obj_est != obj_true:
        return PoseHit(False, float("inf"), float("inf"))
    P = np.asarray(db.fine_points[obj_true])[np.asarray(db.fine_mask[obj_true])].astype(np.float64)
    a = P @ np.asarray(T_true)[:3, :3].T + np.asarray(T_true)[:3, 3]
    b = P @ np.asarray(T_est)[:3, :3].T + np.asarray(T_est)[:3, 3]
    add = float(np.linalg.norm(a - b, axis=1).mean())
    adds = float(cKDTree(b).query(a)[0].mean())
    return PoseHit((adds if symmetric else add) < thresh, add, adds)


class Interval(NamedTuple):
    """value, lo, hi (arrays of the reduced shape) and n, the number of entries behind each."""

    value: np.ndarray
    lo: np.ndarray
    hi: np.ndarray
    n: np.ndarray


def rate_ci(hits, axis: int = 0, z: float = 1.959963984540054) -> Interval:
    """The rate of True along ``axis`` with the Wilson score interval (95 % by default).

    hits: bool array, for example (runs, steps) of "recognised at this step".
    """
    h = np.asarray(hits, bool)
    n = np.asarray(h.shape[axis])
    k = h.sum(axis)
    nn = np.maximum(n, 1)
    p = k / nn
    den = 1 + z * z / nn
    mid = (p + z * z / (2 * nn)) / den
    half = z * np.sqrt(p * (1 - p) / nn + z * z / (4 * nn * nn)) / den
    empty = n == 0
    return Interval(np.where(empty, 0.0, p), np.where(empty, 0.0, np.clip(mid - half, 0, 1)),
                    np.where(empty, 0.0, np.clip(mid + half, 0, 1)), np.broadcast_to(n, k.shape))


def mean_ci(x, valid=None, axis: int = 0, level: float = 0.95, bounds: tuple[float, float] | None = None) -> Interval:
    """The mean of the valid entries of ``x`` along ``axis`` with a Student-t interval.

    Where fewer than two entries are valid the interval collapses to the mean (0 with none).
    ``bounds``: the range the quantity can take (a fraction: (0, 1); a capped error: (0, cap));
    the interval is clipped to it, since a t-interval of a few bounded values can leave it.
    """
    from scipy import stats
    x = np.asarray(x, np.float64)
    v = np.ones_like(x, bool) if valid is None else np.asarray(valid, bool)
    n = v.sum(axis)
    s1 = np.where(v, x, 0.0).sum(axis)
    mean = s1 / np.maximum(n, 1)
    dev = np.where(v, x - np.expand_dims(mean, axis), 0.0)
    var = (dev ** 2).sum(axis) / np.maximum(n - 1, 1)
    t = stats.t.ppf(0.5 + level / 2, np.maximum(n - 1, 1))
    half = np.where(n >= 2, t * np.sqrt(var / np.maximum(n, 1)), 0.0)
    lo, hi = mean - half, mean + half
    if bounds is not None:
        lo, hi = np.clip(lo, *bounds), np.clip(hi, *bounds)
    return Interval(mean, lo, hi, n)


def confusion_matrix(obj_true, obj_est, n_objects: int) -> np.ndarray:
    """(n_objects, n_objects + 1) counts: row the true object, column the recognised one; the last
    column counts "no answer" (−1). Ids outside [−1, n_objects) raise a ValueError."""
    t = np.asarray(obj_true).ravel()
    e = np.asarray(obj_est).ravel()
    if t.shape != e.shape:
        raise ValueError(f"confusion_matrix: obj_true {t.shape} and obj_est {e.shape} differ in size")
    if t.size and (t.min() < 0 or t.max() >= n_objects):
        raise ValueError(f"confusion_matrix: true ids must lie in [0, {n_objects}), got {t.min()}..{t.max()}")
    if e.size and (e.min() < -1 or e.max() >= n_objects):
        raise ValueError(f"confusion_matrix: recognised ids must lie in [-1, {n_objects}), got {e.min()}..{e.max()}")
    c = np.zeros((n_objects, n_objects + 1), np.int64)
    np.add.at(c, (t, np.where(e < 0, n_objects, e)), 1)
    return c


def auroc(score_negative, score_positive) -> float:
    """The area under the ROC curve of a score meant to be higher for positives (NumPy): the
    probability that a random positive scores above a random negative, ties counted half (the
    Mann-Whitney U over n_neg · n_pos). ``inf`` is a valid score (an answer-less step's fit
    residual); NaN is refused. 0.5 is chance; an empty side raises ValueError."""
    neg = np.asarray(score_negative, float).ravel()
    pos = np.asarray(score_positive, float).ravel()
    if not neg.size or not pos.size:
        raise ValueError(f"auroc: need scores of both sides, got {neg.size} negative and {pos.size} positive")
    if np.isnan(neg).any() or np.isnan(pos).any():
        raise ValueError("auroc: a score is NaN")
    neg = np.sort(neg)
    below = np.searchsorted(neg, pos, side="left")          # negatives strictly under each positive
    ties = np.searchsorted(neg, pos, side="right") - below
    return float((below.sum() + 0.5 * ties.sum()) / (neg.size * pos.size))


def threshold_at_rate(score_negative, max_rate: float) -> float:
    """The smallest threshold τ with at most ``max_rate`` of the negatives scoring above it (a
    decision "positive if score > τ" chosen on negatives alone, NumPy): the negatives' order
    statistic at rank ⌈(1 − max_rate)·n⌉. Infinite negatives (answer-less steps) are counted: they
    are always above τ, and if they alone exceed max_rate τ is +inf."""
    neg = np.sort(np.asarray(score_negative, float).ravel())
    if not neg.size:
        raise ValueError("threshold_at_rate: no negative score to choose a threshold on")
    if not 0.0 <= max_rate < 1.0:
        raise ValueError(f"threshold_at_rate: max_rate must lie in [0, 1), got {max_rate}")
    k = int(np.ceil((1.0 - max_rate) * neg.size)) - 1         # at most floor(max_rate · n) above
    return float(neg[max(k, 0)])


def explored_at_first_match(part_top5, explored):
    """Issue 24's measure of whether exploration finishes a part: for each run (rows of the
    (runs, steps) arrays of a parts experiment's records), the share of a true part explored
    (``explored``, Fig. 19 right) at the first step whose largest region has a correct part in its
    top five (``part_top5``, Fig. 19 left), and that step (1-based).

    Returns (share (runs,) float, step (runs,) int); a run that never matched has step 0 and
    share 0 (this module returns no NaN: ``step > 0`` is the validity mask).
    """
    top5 = np.asarray(part_top5, bool)
    ex = np.asarray(explored, float)
    if top5.ndim != 2 or ex.shape != top5.shape:
        raise ValueError(f"explored_at_first_match: part_top5 {top5.shape} and explored {ex.shape} must "
                         "both be (runs, steps)")
    matched = top5.any(1)
    first = np.argmax(top5, axis=1)
    share = np.where(matched, ex[np.arange(len(ex)), first], 0.0)
    return share, np.where(matched, first + 1, 0)


def part_recognition_metrics(obj: jax.Array, T_world_obj: jax.Array, top_parts: jax.Array,
                             top_T_world_part: jax.Array, region_valid: jax.Array, region_mask: jax.Array,
                             cloud_points: jax.Array, part_object: jax.Array, T_obj_part: jax.Array,
                             part_coarse_points: jax.Array, part_coarse_mask: jax.Array, fitting):
    """Fig. 19's measures of one region at one step (§6.2.2), for the true object ``obj`` at
    ``T_world_obj``.

    top_parts, top_T_world_part: the region's (k,) best part matches (index or −1) and their
    poses; region_valid: the region has enough points; region_mask: (C,) its contact points among
    ``cloud_points``. part_object, T_obj_part, part_coarse_points/mask: the part database;
    fitting: the part-fitting parameters (CheckPartPlacement's thresholds, the overlap distance).

    Returns (top5, top5_placed, explored): a part of the true object is among the matches (the
    paper's measure, pose unchecked); the same with that part also placed within
    CheckPartPlacement's thresholds of its true pose (ours, stricter); the largest share of a true
    part's coarse points that the region's contacts cover, at the true pose.
    """
    def correct(p_, T_):
        ok, _ = check_part_placement(T_world_obj, T_obj_part[jnp.maximum(p_, 0)], T_, fitting)
        right = (p_ >= 0) & (part_object[jnp.maximum(p_, 0)] == obj)
        return right, right & ok

    right, placed = jax.vmap(correct)(top_parts, top_T_world_part)
    top5 = jnp.any(right) & region_valid
    top5_placed = jnp.any(placed) & region_valid

    def cover(pidx):
        T_wp = T_world_obj @ T_obj_part[pidx]
        return overlap_fraction(part_coarse_points[pidx], part_coarse_mask[pidx], T_wp, cloud_points,
                                region_mask, fitting.overlap_dist)

    cov = jax.vmap(cover)(jnp.arange(part_object.shape[0]))
    explored = jnp.max(jnp.where(part_object == obj, cov, 0.0))
    return top5, top5_placed, explored
