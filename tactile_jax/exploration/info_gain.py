"""Next-best touch: choose a grasp by the information it is expected to give (beyond the paper).

The paper explores by random grasps or by the widest unexplored cone (§4.1.3), neither of which
reads what the filter believes; its §8 names faster recognition as the open problem. Here the
simulator and the likelihood are batched JAX functions, so every candidate grasp can be tried
against every hypothesis of the filter in one call:

1. the M most probable *distinct* hypotheses (object, pose) of the filter's particles
   (:func:`distinct_hypotheses`: copies of one particle, as resampling makes them, are merged and
   their weights summed, so M slots are M different beliefs);
2. for each of K candidate grasps and each hypothesis i, the observation y_i the grasp would give
   if hypothesis i were true, simulated against the *model* of that hypothesis (the database's
   object at the hypothesis's pose; never the object on the table);
3. each predicted observation scored under every hypothesis j: log p(y_i | h_j), the contacts'
   eq. 5 errors and the untouched sensels' eq. 9 errors against hypothesis j's distance field
   (:func:`predicted_log_likelihood`);
4. the expected information gain of the candidate (:func:`expected_information_gain`)

       EIG = H(w) − Σ_i w_i H(w | y_i),   (w | y_i)_j ∝ w_j p(y_i | h_j),

   the expected fall of the entropy of the hypothesis weights, the expectation taken over which
   hypothesis is true (each predicts one noise-free observation). The best candidate is
   executed on the true object.

Beyond the gain, a candidate may be credited with the contacts it is expected to add
(``contact_bonus`` nats per contact, times Σ_i w_i |contacts of y_i|; 0 by default, the pure
gain). The reason is measured: on Fig. 17's protocol with the geometric registrations, what an
early grasp is worth is mostly the new surface it gives Batch RANSAC's search, and the pure
gain's grasps, which touch where the (mostly wrong) hypotheses disagree, added fewer contacts
than random grasps (199 against 242 by step 6) and reached 0.9 two steps later
(experiments/results/active/README.md).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import NamedTuple

import jax
import jax.numpy as jnp

from ..config import param_tree, static_field
from ..estimation.likelihood import contact_error, free_error
from ..geometry.distance_field import field_distance
from ..geometry.se3 import inverse, transform
from ..geometry.vec import sq_distances
from ..objects.scanner import check_positive_fields
from ..sensing.measure import measure
from .surface_grasp import GraspPlan, cone_pad_grasp, plan_pad_grasp, random_pad_grasp, random_surface_targets


def _entropy(log_p: jax.Array) -> jax.Array:
    """Entropy (nats) of a normalised log distribution; −inf entries are empty (0 · log 0 = 0)."""
    p = jnp.exp(log_p)
    finite = jnp.isfinite(log_p)
    return -jnp.sum(jnp.where(finite, p * jnp.where(finite, log_p, 0.0), 0.0))


def _normalise(log_w: jax.Array) -> jax.Array:
    """log_w − logsumexp(log_w), with an all −inf vector left as it is (no NaN)."""
    z = jax.nn.logsumexp(log_w)
    return jnp.where(jnp.isfinite(z), log_w - jnp.where(jnp.isfinite(z), z, 0.0), log_w)


def expected_information_gain(log_w: jax.Array, log_lik: jax.Array) -> jax.Array:
    """EIG (nats) of one candidate: H(w) − Σ_i w_i H(w | y_i).

    Args:
      log_w: (M,) log weights of the hypotheses (normalised here; −inf marks an empty slot).
      log_lik: (M, M) log p(y_i | h_j), row i the observation predicted by hypothesis i, column j
        the hypothesis it is scored under. Entries of empty slots are ignored.

    Returns () ≤ H(w): H(w) when each prediction rules the other hypotheses out, 0 when every
    hypothesis predicts what the others do, and 0 with one hypothesis or none. It is not bounded
    below by 0: the y_i are point predictions, one per hypothesis, and p(· | h_j) is not a
    distribution over them, so a grasp whose predictions each fit a wrong hypothesis better than
    the right one is expected to leave the weights flatter than they were (random (3, 3) cases
    give down to −0.03 nats). Such a grasp ranks below one that tells nothing, as it should.
    """
    log_w = _normalise(log_w)
    live = jnp.isfinite(log_w)
    ll = jnp.where(live[None, :] & live[:, None], log_lik, -jnp.inf)
    post = jax.vmap(lambda row: _normalise(log_w + row))(ll)          # (M, M): row i is w | y_i
    h_post = jax.vmap(_entropy)(post)
    w = jnp.where(live, jnp.exp(log_w), 0.0)
    return _entropy(log_w) - jnp.sum(w * jnp.where(live, h_post, 0.0))


def distinct_hypotheses(obj: jax.Array, T_world_obj: jax.Array, log_w: jax.Array, m: int,
                        tol_pos: float = 0.003, tol_rot: float = 0.1):
    """The ``m`` (static) most probable distinct hypotheses of a particle set.

    Particles are taken by falling weight; one within ``tol_pos`` (m) and ``tol_rot`` (rad) of a
    kept hypothesis of the same object is merged into it (its weight added), the others fill the
    next free slot. Resampling copies a particle many times: without merging, M slots would often
    hold one belief M times, and a grasp could not be told apart from another by them.

    Args:
      obj: (P,) int32 object of each particle (−1 for a dead one); T_world_obj: (P, 4, 4);
        log_w: (P,) log weights (−inf for a dead particle).

    Returns (obj (m,) with −1 in empty slots, T_world_obj (m, 4, 4), log_w (m,) normalised over
    the slots, −inf in empty ones). Fixed shapes; a lax.scan over the particles.
    """
    live = (obj >= 0) & jnp.isfinite(log_w)
    key = jnp.where(live, log_w, -jnp.inf)
    order = jnp.argsort(-key)
    cos_tol = jnp.cos(tol_rot)

    def body(carry, i):
        s_obj, s_T, s_lw = carry
        o, T, lw, ok = obj[i], T_world_obj[i], key[i], live[i]
        dpos = jnp.linalg.norm(s_T[:, :3, 3] - T[:3, 3], axis=-1)
        # cos of the relative rotation's angle: (tr(R_a^T R_b) − 1) / 2
        cos_ang = (jnp.einsum("mij,ij->m", s_T[:, :3, :3], T[:3, :3]) - 1.0) / 2.0
        same = (s_obj == o) & (s_obj >= 0) & (dpos < tol_pos) & (cos_ang > cos_tol)
        free = s_obj < 0
        into = jnp.where(same.any(), jnp.argmax(same), jnp.argmax(free))
        take = ok & (same.any() | free.any())
        new_slot = take & ~same.any()
        s_lw = s_lw.at[into].set(jnp.where(take, jnp.logaddexp(s_lw[into], lw), s_lw[into]))
        s_obj = s_obj.at[into].set(jnp.where(new_slot, o, s_obj[into]))
        s_T = s_T.at[into].set(jnp.where(new_slot, T, s_T[into]))
        return (s_obj, s_T, s_lw), None

    init = (jnp.full((m,), -1, jnp.int32), jnp.broadcast_to(jnp.eye(4, dtype=T_world_obj.dtype), (m, 4, 4)),
            jnp.full((m,), -jnp.inf, log_w.dtype))
    (s_obj, s_T, s_lw), _ = jax.lax.scan(body, init, order)
    return s_obj, s_T, _normalise(s_lw)


def predicted_log_likelihood(field, obj: jax.Array, T_world_obj: jax.Array, points: jax.Array,
                             contact: jax.Array, free: jax.Array, d_contact, d_free) -> jax.Array:
    """log p(y | h) of one predicted observation y under one hypothesis h = (obj, T_world_obj).

    y is one grasp's sensels (world points, (S, 3)): ``contact`` (S,) those that report contact,
    at their contact points; ``free`` (S,) the sensels of active pads that report no contact at
    all, at their foam's surface, where the hypothesis's object is not. Against h's distance field ``field``
    (the database's, a stack indexed by ``obj``):

        log p = −Σ_contact e_cont(d; d_contact) − Σ_free e_free(d; d_free)        (eq. 5, eq. 9)

    summed, not averaged as eq. 6 averages the cumulative cloud: each sensel of the one new grasp
    is evidence of its own. The thresholds are the sensor's (:class:`InfoGainParams`): ``d_free``
    is smaller than eq. 9's d_thresh, since a finger that closed beside the surface ends
    millimetres from it without touching it.
    """
    p_obj = transform(inverse(T_world_obj), points)
    d = jax.vmap(lambda p: field_distance(field, p, obj))(p_obj)
    e_c, e_f = contact_error(d, d_contact), free_error(d, d_free)
    return -jnp.sum(jnp.where(contact, e_c, 0.0)) - jnp.sum(jnp.where(free, e_f, 0.0))


@param_tree
@dataclass(frozen=True)
class InfoGainParams:
    """Next-best touch (``exploration.info_gain``). Static: n_candidates (K candidate grasps a
    step, half from random surface targets and half from the widest cone, each planned on one of
    the hypotheses' models in turn), n_hypotheses (M distinct hypotheses they are tried
    against), plan_targets (surface targets a candidate's planner tries for a clear hand),
    score_batch (candidates simulated at once: memory grows with score_batch · M).
    Traced: d_contact (m, eq. 5's threshold for a predicted contact), d_free (m, eq. 9's for a
    predicted untouched sensel), scale (the predicted log-likelihood's weight: how sharply one
    grasp is believed to update the weights), tol_pos (m) and tol_rot (rad), within which two
    particles are one hypothesis.

    contact_bonus (nats per contact, ≥ 0) credits a candidate with the contacts its predicted
    observations hold, weighted by their hypotheses (module docstring); 0: the pure gain.

    anchored (static, 0 to the random half of n_candidates; 0 by default): that many of the
    random candidates aim at the hypothesis's surface where it lies ``anchor_distance`` (m,
    traced) from the robot's contact cloud (:func:`anchored_targets`) instead of anywhere on it.
    A hypothesis was fitted to the cloud, so near it its surface is where the object on the
    table is; far from it, a wrong hypothesis's surface is empty air or inside the object, and a
    grasp aimed there touches little (experiments/results/active/README.md: candidates planned
    on the hypotheses touched 6-13 contacts on the true object where random grasps on it
    touched 20-34). Measured on the CPU's active protocol (12 runs, all 8 random candidates
    anchored): the grasps added *fewer* new contacts than the pure gain's (203 at 2 cm, 190 at
    5 cm, against 225 by step 6), touched surface giving no new voxel, and the rates stayed
    within the intervals; so it stays 0.

    d_contact is the sensor's scale (5 mm: the EEF error and the contact model's), not the
    filter's d_outlier (20 cm, which keeps the weights of a whole cumulative cloud smooth): with
    d_outlier a grasp that puts 20 contacts 4 cm off a hypothesis's surface would cost it 0.8
    nats, and no grasp would be told from another."""

    n_candidates: int = static_field(16)
    n_hypotheses: int = static_field(8)
    plan_targets: int = static_field(16)
    score_batch: int = static_field(4)
    d_contact: float = 0.005
    d_free: float = 0.005
    scale: float = 1.0
    tol_pos: float = 0.003
    tol_rot: float = 0.1
    contact_bonus: float = 0.0
    anchored: int = static_field(0)
    anchor_distance: float = 0.02

    def __post_init__(self):
        # counts ≥ 1, thresholds and scale > 0
        check_positive_fields(self, skip=("d_free", "contact_bonus", "anchored", "anchor_distance"))
        k_rand = self.n_candidates - self.n_candidates // 2
        if not (isinstance(self.anchored, int) and not isinstance(self.anchored, bool) and 0 <= self.anchored <= k_rand):
            raise ValueError(f"anchored: expected a count of the random candidates, 0 to {k_rand} "
                             f"(n_candidates {self.n_candidates} less its cone half), got {self.anchored!r}")
        if not (isinstance(self.anchor_distance, (int, float)) and self.anchor_distance >= 0):
            raise ValueError(f"anchor_distance: expected a distance ≥ 0 (m) from the contact cloud, "
                             f"got {self.anchor_distance!r}")
        if not (isinstance(self.d_free, (int, float)) and self.d_free >= 0):
            raise ValueError(f"d_free: expected a number ≥ 0 (0: untouched pads say nothing), got {self.d_free!r}")
        if not (isinstance(self.contact_bonus, (int, float)) and self.contact_bonus >= 0):
            raise ValueError(f"contact_bonus: expected a number ≥ 0 (nats per expected contact; 0: the "
                             f"pure information gain), got {self.contact_bonus!r}")


class InfoGainChoice(NamedTuple):
    """What one next-best-touch choice saw: the candidates' plans (K leading), their expected
    gains (K,) (−inf for one whose hand is not clear on the model it was planned on), the index
    chosen, and the hypotheses (obj (M,), T_world_obj (M, 4, 4), log_w (M,))."""

    plans: GraspPlan
    gain: jax.Array
    best: jax.Array
    hyp_obj: jax.Array
    hyp_T: jax.Array
    hyp_log_w: jax.Array


def anchored_targets(key: jax.Array, geom, obj: jax.Array, T_world_obj: jax.Array, cloud, n: int,
                     distance, pool: int = 4) -> tuple[jax.Array, jax.Array]:
    """``n`` (static) points of one hypothesis's surface (the model ``obj`` at ``T_world_obj``)
    and their outward normals, (n, 3) world, chosen among ``pool · n`` random ones as those whose
    distance to the nearest point of the contact ``cloud`` is nearest ``distance`` (m). With an
    empty cloud every point ties and the first n random ones are taken."""
    p, nrm = random_surface_targets(key, geom, obj, T_world_obj, pool * n)
    d2 = jnp.where(cloud.mask[None, :], sq_distances(p, cloud.points), jnp.inf)
    d = jnp.sqrt(jnp.min(d2, axis=1))
    off = jnp.where(jnp.isfinite(d), jnp.abs(d - distance), 0.0)
    _, idx = jax.lax.top_k(-off, n)
    return p[idx], nrm[idx]


def _stack(a, b):
    return jax.tree.map(lambda x, y: jnp.concatenate([x, y]), a, b)


def plan_gain(plan: GraspPlan, gripper, model, field, hyp_obj: jax.Array, hyp_T: jax.Array,
              hyp_log_w: jax.Array, profile, params: InfoGainParams) -> jax.Array:
    """() score of one grasp plan over the hypotheses (obj (M,) with −1 in empty slots,
    T_world_obj (M, 4, 4), log_w (M,)): the grasp simulated, noise off, on each hypothesis's
    model (steps 2-4 of the module docstring); its expected information gain, plus
    ``params.contact_bonus`` × the expected number of its contacts."""
    quiet = profile.noiseless()
    active = jnp.repeat(jnp.asarray(profile.active, bool), gripper.pad.n_sensels)

    def predict(o, T):
        """The grasp's sensels if hypothesis (o, T) were true: the contacts, and the sensels of
        active pads that touch nothing at all (an untouched sensel beside a contact lies within
        millimetres of the surface, where eq. 9 would read curvature as evidence)."""
        meas = measure(jax.random.key(0), gripper, model, quiet, jnp.maximum(o, 0), T, plan)
        sensed = meas.grasp.swept_mask.any() & (o >= 0)          # not a grasp through the object
        pad_free = ~meas.valid.reshape(6, -1).any(1)
        free = active & jnp.repeat(pad_free, gripper.pad.n_sensels) & sensed
        return meas.points, meas.valid & sensed, free

    def loglik(points, contact, free):
        """(M,) log p(y | h_j) of one predicted observation under every hypothesis."""
        return params.scale * jax.vmap(lambda o, T: predicted_log_likelihood(
            field, jnp.maximum(o, 0), T, points, contact, free, params.d_contact, params.d_free))(hyp_obj, hyp_T)

    pts, con, free = jax.vmap(predict)(hyp_obj, hyp_T)           # (M, S, ...): y_i
    eig = expected_information_gain(hyp_log_w, jax.vmap(loglik)(pts, con, free))   # (M, M) rows y_i
    w = jnp.exp(_normalise(hyp_log_w))                           # 0 in empty slots
    return eig + params.contact_bonus * jnp.sum(w * jnp.sum(con, axis=1))


def info_gain_pad_grasp(key: jax.Array, gripper, model, field, belief, cloud, directions: jax.Array,
                        centre: jax.Array, profile, params: InfoGainParams,
                        s_obj_max=0.2) -> InfoGainChoice:
    """Choose the grasp of largest expected information gain (module docstring, steps 1-4).

    Nothing here reads the object on the table: candidates are planned on the hypotheses'
    models and predicted on them.

    Args:
      key: PRNG key of the candidates' plans.
      model: the database's objects as a :class:`~tactile_jax.sensing.TrueGeometry` (signed
        distances and triangles, for simulating a grasp on a hypothesis); field: the
        database's distance fields (the filter's likelihood, eq. 5 and eq. 9).
      belief: ``(obj (P,), T_world_obj (P, 4, 4), log_w (P,))``, the filter's particles.
      cloud, directions, centre: the robot's contact cloud, the cone directions and a fallback
        aim (the widest-cone proposal's inputs, :func:`cone_pad_grasp`).
      profile: the sensing profile (its noise is switched off for the predictions).

    Returns an :class:`InfoGainChoice`; ``plans[best]`` is the grasp to execute. With no live
    hypothesis every gain is 0 and candidate 0 is chosen: call it only once the filter holds
    one (:func:`tactile_jax.runs.simulate_run` explores at random until then).
    """
    obj_h, T_h, lw_h = distinct_hypotheses(*belief, params.n_hypotheses, params.tol_pos, params.tol_rot)
    n_live = jnp.maximum(jnp.sum(obj_h >= 0), 1)
    k_rand, k_cone = params.n_candidates - params.n_candidates // 2, params.n_candidates // 2
    slot = lambda i: jnp.mod(i, n_live)       # candidate i is planned on hypothesis i mod (live ones)
    o_plan = jnp.maximum(obj_h, 0)
    keys = jax.random.split(key, params.n_candidates)

    def plan_random(k, i):
        return random_pad_grasp(k, gripper, model, o_plan[slot(i)], T_h[slot(i)], profile.lead_pad,
                                n_candidates=params.plan_targets)

    def plan_cone(k, i):
        return cone_pad_grasp(k, gripper, model, o_plan[slot(i)], T_h[slot(i)], cloud, directions, centre,
                              profile.lead_pad, s_obj_max, n_candidates=params.plan_targets)

    def plan_anchored(k, i):
        k_t, k_p = jax.random.split(k)
        o, T = o_plan[slot(i)], T_h[slot(i)]
        p, nrm = anchored_targets(k_t, model, o, T, cloud, params.plan_targets, params.anchor_distance)
        return plan_pad_grasp(k_p, gripper, model, o, T, p, -nrm, profile.lead_pad)

    n_free = k_rand - params.anchored
    plans = jax.vmap(plan_random)(keys[:n_free], jnp.arange(n_free))
    if params.anchored:
        plans = _stack(plans, jax.vmap(plan_anchored)(keys[n_free:k_rand], jnp.arange(n_free, k_rand)))
    if k_cone:
        plans = _stack(plans, jax.vmap(plan_cone)(keys[k_rand:], jnp.arange(k_cone)))
    # candidates scored score_batch at a time: a vmap over all K held K · M simulated grasps per
    # run at once (16 · 8 = 128; 24 runs of them ran a 24 GB CPU machine out of memory)
    gain = jax.lax.map(lambda pl: plan_gain(pl, gripper, model, field, obj_h, T_h, lw_h, profile, params),
                       plans, batch_size=params.score_batch)
    gain = jnp.where(plans.clear, gain, -jnp.inf)                # not executable: scores nothing
    best = jnp.argmax(gain)
    return InfoGainChoice(plans, gain, best, obj_h, T_h, lw_h)
