"""Why a step's answer is wrong: a search failure or a model failure.

At every step of a run the true hypothesis (the true object at its true pose, polished by ICP
from there exactly as a particle is, lines 4-5 of Algorithm 1) and the step's answer are scored
under the filter's model, the log of eq. 6 × eq. 10 (:func:`~.bricppf.contact_free_weight`), on
one shared random subset of the cumulative contact cloud (``eval_contacts`` points, as a
particle) and the step's PC_free. A wrong answer is then

* a **search** failure when the truth scores higher: the model prefers the truth, but the
  estimator never proposed it or lost it in resampling;
* a **model** failure when the answer scores at least as high: the data really fit the wrong
  object (or pose) as well, so no search would have found the truth under this model.

The scores are deterministic given the key; the key is not one of the estimator's, so diagnosing
a run changes none of its random streams. Batch RANSAC alone is diagnosed under the same model
(it ranks its hypotheses by eq. 6 alone).
"""

from __future__ import annotations

import jax
import jax.numpy as jnp

from ..geometry.distance_field import field_distance
from ..geometry.se3 import inverse, transform
from ..geometry.vec import sq_distances
from .batch_ransac import RansacParams, feature_sq_distances, propose_triplets
from .bricppf import BRICPPFParams, Observation, contact_free_weight, evaluation_contacts, polish
from .likelihood import wrist_corrected


def truth_and_answer_scores(key: jax.Array, db, obs: Observation, params: BRICPPFParams, obj_true: jax.Array,
                            T_true: jax.Array, obj_answer: jax.Array, T_answer: jax.Array):
    """Log weights () of the ICP-polished truth and of the answer, on the same evaluation contacts,
    and the answer's fit (:func:`answer_fit`), which the open-set decision reads.

    obj_true, T_true: the true object and T_world_obj; obj_answer, T_answer: the step's answer
    (obj −1: no answer, scored −inf, fit +inf). ``obs``: the step's observation (contacts and
    PC_free). One run at one step; vmap over runs. Returns (true, answer, fit (4,)).
    """
    # the grasp ids wherever the cloud keeps them: the fit's wrist-corrected RMS reads them (the
    # weights and ICP only where params.wrist_correction / wrist_icp are on)
    pc, mc, gc = evaluation_contacts(key, obs, params, grasp_ids=True)
    T_icp, _ = polish(db, params, obj_true, T_true, pc, mc, gc)
    T_icp = jnp.where(jnp.all(jnp.isfinite(T_icp)), T_icp, T_true)
    # both scores from one copy of the weight in the program (vmapped over the pair): the whole-run
    # program's compile time follows its size
    answered = obj_answer >= 0
    s_true, s_answer = jax.vmap(lambda o, T: contact_free_weight(db, params, o, T, pc, mc, obs, gc))(
        jnp.stack([obj_true, jnp.maximum(obj_answer, 0)]), jnp.stack([T_icp, T_answer]))
    ok = answered & jnp.isfinite(s_answer)
    fit = answer_fit(db, jnp.maximum(obj_answer, 0), T_answer, pc, mc, params.d_outlier, gc,
                     params.point_sigma, params.wrist_sigma)
    return (jnp.where(jnp.isfinite(s_true), s_true, -jnp.inf), jnp.where(ok, s_answer, -jnp.inf),
            jnp.where(ok & jnp.all(jnp.isfinite(fit[:3])), fit, jnp.inf))


#: the statistics of :func:`answer_fit`, in its order
FIT_STATISTICS = ("rms", "p90", "max", "rms_wrist")


def answer_fit(db, obj: jax.Array, T_world_obj: jax.Array, contacts: jax.Array, mask: jax.Array,
               d_outlier, grasp: jax.Array | None = None, point_sigma=0.0013, wrist_sigma=0.005) -> jax.Array:
    """How well an answer fits the contacts (M, 3) world with mask (M,): (4,) distances (m) of the
    contacts to the answer's surface at its pose (its distance field, each capped at d_outlier as
    eq. 5 caps it): their RMS (d_outlier · sqrt(−log eq. 6)), 90th percentile and maximum, and
    the RMS once each grasp's patch is moved by its MAP wrist offset (``grasp`` (M,): the
    contacts' grasp ids; :func:`~.likelihood.wrist_corrected` with ``point_sigma`` and
    ``wrist_sigma``, twice, so the nearest points follow the first shift); +inf with no valid
    contact, and the last +inf without grasp ids. A known object's contacts lie on its surface up
    to the sensor's noise once the pose is found; an object that is not in the database leaves
    contacts that its stand-in does not reach, often only some of them (a face beyond the
    stand-in's extent), which the upper statistics see and the RMS dilutes. Where every grasp
    carries its own wrist error (underwater: 5 mm per axis), a right answer's patches are each
    off by their grasp's error and no one pose fits them all; the corrected RMS takes out what a
    shift per patch can, and a stand-in keeps the misfit no shift removes."""
    def stats(p_world):
        p_obj = transform(inverse(T_world_obj), p_world)
        d = jnp.minimum(jax.vmap(lambda q: field_distance(db.field, q, obj))(p_obj), d_outlier)
        return d, jnp.sqrt(jnp.sum(jnp.where(mask, d * d, 0.0)) / jnp.maximum(n, 1))

    n = jnp.sum(mask)
    d, rms = stats(contacts)
    s = jnp.sort(jnp.where(mask, d, jnp.inf))
    p90 = s[jnp.clip(jnp.ceil(0.9 * n).astype(jnp.int32) - 1, 0, d.shape[0] - 1)]
    top = jnp.max(jnp.where(mask, d, -jnp.inf))
    if grasp is None:
        rms_wrist = jnp.asarray(jnp.inf, d.dtype)
    else:
        moved = contacts
        for _ in range(2):       # static: two MAP shifts, the second from the first's correspondences
            moved, _ = wrist_corrected(db.field, db.fine_points, db.fine_normals, obj, T_world_obj, moved, mask,
                                       grasp, point_sigma, wrist_sigma)
        rms_wrist = stats(moved)[1]
    return jnp.where(n > 0, jnp.stack([rms, p90, top, rms_wrist]), jnp.inf)


def near_truth(db, h_obj: jax.Array, h_T: jax.Array, obj_true: jax.Array, T_true: jax.Array,
               tol: float = 0.005, n_points: int = 64) -> jax.Array:
    """Which hypotheses (H,) are the truth up to ``tol`` (m): the true object, placed so that its
    surface lies on the true surface: the mean distance of ``n_points`` of its fine points
    (evenly spread over its cloud's order), put at the hypothesis's pose, to the true object's
    surface at the true pose (its distance field), an ADD-S-like error, so a symmetric object's
    equivalent poses count as the truth."""
    mask = db.fine_mask[obj_true]
    order = jnp.argsort(~mask)                                     # valid points first (stable)
    idx = order[(jnp.arange(n_points) * jnp.sum(mask)) // n_points]  # spread over the whole cloud
    p_obj = db.fine_points[obj_true][idx]
    w = mask[idx].astype(jnp.float32)

    def err(T_h):
        p_true = transform(inverse(T_true) @ T_h, p_obj)
        d = jax.vmap(lambda q: field_distance(db.field, q, obj_true))(p_true)
        return jnp.sum(w * d) / jnp.maximum(w.sum(), 1.0)

    return (h_obj == obj_true) & (jax.vmap(err)(h_T) < tol)


def proposal_ranks(key: jax.Array, db, obs: Observation, params: BRICPPFParams, h, obj_true: jax.Array,
                   T_true: jax.Array, tol: float = 0.005, top: int = 256):
    """Where the truth stands among one step's Batch RANSAC hypotheses ``h`` (lines 11-14): the
    number of hypotheses near it (:func:`near_truth`), and the best rank (0: first) of one of them
    by the weight the filter draws them with (eq. 6, ``h.log_w``) and by the particle weight
    (eq. 6 × eq. 10, :func:`~.bricppf.contact_free_weight` on the step's PC_free) among the
    ``top`` (static) best by eq. 6 (the others rank after them); ranks are −1 when no hypothesis
    is near the truth. A search failure with no near hypothesis is one of
    proposal (Batch RANSAC never registered the truth); one with a near hypothesis ranked low by
    eq. 6 but high by eq. 6 × eq. 10 is one of drawing (free space would have picked it)."""
    pc, mc, gc = evaluation_contacts(key, obs, params)
    ok = jnp.isfinite(h.log_w)
    near = near_truth(db, h.obj, h.T_world_obj, obj_true, T_true, tol) & ok
    H = h.log_w.shape[0]
    _, cand = jax.lax.top_k(h.log_w, min(top, H))
    w_cand = jax.vmap(lambda o, T: contact_free_weight(db, params, o, T, pc, mc, obs, gc))(h.obj[cand], h.T_world_obj[cand])
    full = jnp.full(H, -jnp.inf).at[cand].set(jnp.where(ok[cand] & jnp.isfinite(w_cand), w_cand, -jnp.inf))

    def rank(w):
        r = jnp.sum(w[None, :] > w[:, None], axis=1)                     # hypotheses ranked above each
        return jnp.where(near.any(), jnp.min(jnp.where(near, r, H)), -1)

    return near.sum(), rank(h.log_w), rank(full)


def triplet_recall(key: jax.Array, db, points: jax.Array, mask: jax.Array, params: RansacParams,
                   obj_true: jax.Array, T_true: jax.Array, tol: float = 0.005, grasp: jax.Array | None = None):
    """Whether Batch RANSAC's feature pruning (stage 3) keeps the truth, for the very triplets a
    step with ``key`` drew (:func:`~.batch_ransac.propose_triplets`). A triplet point's *true
    rows* are the index rows of the true object whose coarse point lies within ``tol`` of the
    point carried into the object frame by the true pose T_true (its correspondence; a symmetric
    object's other equivalent rows are not counted).

    Returns, per triplet: found (N,) (the triplet exists); n_true (N, 3), true rows in the whole
    index; kept (N, 3), true rows among the W pruned; rank (N, 3), the feature-distance rank
    (0: nearest) of the best true row among the rows an estimator may answer (−1: no true row).
    Registration (stage 4) can find the truth only for a triplet whose three points all keep a
    true row, and then draws one of the ``kept[0]`` rows as its first of R draws with chance
    kept[0] / W each. ``grasp``: the cloud's grasp ids, for ``params.triplets_within_grasp``."""
    t = propose_triplets(key, db, points, mask, params, grasp)
    p_obj = transform(inverse(T_true), t.points[t.idx].reshape(-1, 3))                      # (3N, 3)
    q = db.coarse_points[db.feat_obj, db.feat_point]                                          # (F, 3)
    is_true = (db.feat_obj == obj_true)[None, :] & (sq_distances(p_obj, q) < tol * tol)       # (3N, F)
    f = t.features.features[t.idx].reshape(-1, db.feat_matrix.shape[1])                       # (3N, 33)
    d2 = jax.vmap(lambda g: feature_sq_distances(db.feat_matrix, g))(f)                      # (3N, F)
    d2 = jnp.where(db.known[db.feat_obj][None, :], d2, jnp.inf)
    best_true = jnp.min(jnp.where(is_true, d2, jnp.inf), axis=1)
    rank = jnp.where(jnp.isfinite(best_true), jnp.sum(d2 < best_true[:, None], axis=1), -1)
    N = t.idx.shape[0]
    kept = (jnp.take_along_axis(is_true, t.rows.reshape(3 * N, -1), axis=1) & t.rows_ok.reshape(3 * N, -1)).sum(1)
    return t.ok, is_true.sum(1).reshape(N, 3), kept.reshape(N, 3), rank.reshape(N, 3)
