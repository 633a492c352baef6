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
from .batch_ransac import random_valid_subset
from .bricppf import BRICPPFParams, Observation, contact_and_free_terms, contact_free_weight
from .icp import icp


def truth_and_answer_scores(key: jax.Array, db, obs: Observation, params: BRICPPFParams, obj_true: jax.Array,
                            T_true: jax.Array, obj_answer: jax.Array, T_answer: jax.Array):
    """Log weights () of the ICP-polished truth and of the answer, on the same evaluation contacts,
    and the answer's contact term alone (log eq. 6, the fit quality the open-set decision reads:
    :func:`fit_residual`).

    obj_true, T_true: the true object and T_world_obj; obj_answer, T_answer: the step's answer
    (obj −1: no answer, scored −inf). ``obs``: the step's observation (contacts and PC_free).
    One run at one step; vmap over runs. Returns (true, answer, answer_contact).
    """
    pc, mc = random_valid_subset(key, obs.contacts, obs.contact_mask, params.eval_contacts)
    T_icp, _ = icp(db.field, db.fine_points, obj_true, T_true, pc, mc, db.fine_normals,
                   max_iter=params.icp_iter, max_translation=params.icp_max_translation,
                   max_rotation=params.icp_max_rotation)
    T_icp = jnp.where(jnp.all(jnp.isfinite(T_icp)), T_icp, T_true)
    # both scores from one copy of the weight in the program (vmapped over the pair): the whole-run
    # program's compile time follows its size
    answered = obj_answer >= 0
    c, f = jax.vmap(lambda o, T: contact_and_free_terms(db, params, o, T, pc, mc, obs))(
        jnp.stack([obj_true, jnp.maximum(obj_answer, 0)]), jnp.stack([T_icp, T_answer]))
    s_true, s_answer = c + f
    ok = answered & jnp.isfinite(s_answer)
    return (jnp.where(jnp.isfinite(s_true), s_true, -jnp.inf), jnp.where(ok, s_answer, -jnp.inf),
            jnp.where(ok & jnp.isfinite(c[1]), c[1], -jnp.inf))


def fit_residual(answer_contact, d_outlier):
    """The answer's fit residual (m) from its log eq. 6: the RMS distance of the evaluation
    contacts to the answer's surface, each capped at d_outlier as eq. 5 caps it,
    d_outlier · sqrt(−log p_cont); +inf without an answer. Unlike the log weight it does not
    depend on d_outlier's value (below the cap), so one threshold in millimetres reads the same
    under every estimator setting."""
    c = jnp.asarray(answer_contact)
    safe = jnp.where(jnp.isfinite(c), -c, 0.0)
    return jnp.where(jnp.isfinite(c), d_outlier * jnp.sqrt(jnp.maximum(safe, 0.0)), jnp.inf)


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
    pc, mc = random_valid_subset(key, obs.contacts, obs.contact_mask, params.eval_contacts)
    ok = jnp.isfinite(h.log_w)
    near = near_truth(db, h.obj, h.T_world_obj, obj_true, T_true, tol) & ok
    H = h.log_w.shape[0]
    _, cand = jax.lax.top_k(h.log_w, min(top, H))
    w_cand = jax.vmap(lambda o, T: contact_free_weight(db, params, o, T, pc, mc, obs))(h.obj[cand], h.T_world_obj[cand])
    full = jnp.full(H, -jnp.inf).at[cand].set(jnp.where(ok[cand] & jnp.isfinite(w_cand), w_cand, -jnp.inf))

    def rank(w):
        r = jnp.sum(w[None, :] > w[:, None], axis=1)                     # hypotheses ranked above each
        return jnp.where(near.any(), jnp.min(jnp.where(near, r, H)), -1)

    return near.sum(), rank(h.log_w), rank(full)
