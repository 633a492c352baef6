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

from .batch_ransac import random_valid_subset
from .bricppf import BRICPPFParams, Observation, contact_free_weight
from .icp import icp


def truth_and_answer_scores(key: jax.Array, db, obs: Observation, params: BRICPPFParams, obj_true: jax.Array,
                            T_true: jax.Array, obj_answer: jax.Array, T_answer: jax.Array):
    """Log weights () of the ICP-polished truth and of the answer, on the same evaluation contacts.

    obj_true, T_true: the true object and T_world_obj; obj_answer, T_answer: the step's answer
    (obj −1: no answer, scored −inf). ``obs``: the step's observation (contacts and PC_free).
    One run at one step; vmap over runs.
    """
    pc, mc = random_valid_subset(key, obs.contacts, obs.contact_mask, params.eval_contacts)
    T_icp, _ = icp(db.field, db.fine_points, obj_true, T_true, pc, mc, db.fine_normals,
                   max_iter=params.icp_iter, max_translation=params.icp_max_translation,
                   max_rotation=params.icp_max_rotation)
    T_icp = jnp.where(jnp.all(jnp.isfinite(T_icp)), T_icp, T_true)
    s_true = contact_free_weight(db, params, obj_true, T_icp, pc, mc, obs)
    answered = obj_answer >= 0
    s_answer = contact_free_weight(db, params, jnp.maximum(obj_answer, 0), T_answer, pc, mc, obs)
    s_answer = jnp.where(answered & jnp.isfinite(s_answer), s_answer, -jnp.inf)
    return jnp.where(jnp.isfinite(s_true), s_true, -jnp.inf), s_answer
