"""Recognition by parts, one exploration step (§5.3, Fig. 10): region segmentation, BRICPPF per
region against the part database, part match evaluation, part fitting.

Regions. The cumulative edges of edge following (:class:`~tactile_jax.exploration.edge_following.EdgeState`), split
at their corners into segments (:func:`~tactile_jax.sensing.edge_segments.split_at_corners`, as the part
database's edges are), define the regions: region g holds the contact points within
``region_radius`` of the edge points of one segment (``edge_label`` below holds segment ids).
G fixed region slots follow the G labels with the most edge points; a slot keeps its BRICPPF
particles while its label stays, and restarts from the dead state when a new label takes it
(labels that merge during exploration fuse their regions, as in the paper).

Part memory (an addition to the paper). After resampling, a region's particles sit on one or two
parts, so its "top five parts" (Fig. 19) and the t matches given to part fitting would be copies of
those few. Each slot therefore also keeps, for every part of the database, the best pose any of
its particles or its Batch RANSAC hypotheses has had (``part_T``, ``part_seen``). Every step
those poses are re-scored by eq. 6 on the region's current points, next to this step's best
particle and best hypothesis of each part, and the best of the three is kept. The parts are
ranked, and part fitting takes its t matches, from this memory (``part_memory=True``; ``False``
ranks the particles, as before, and keeps no memory). It costs 3·P eq. 6 evaluations per region
and step, no ICP.

Free space. The single pad of edge following sweeps no links, so PC_free is empty here and eq. 10
contributes nothing; eq. 7 reduces to the contact term.

Whole-object verification (an addition to the paper, ``verify``; off: the paper's answer). Eq. 11
weighs a hypothesis by its part matches alone, and a match counts the same whether the part is a
straight edge that many objects share or a handle only one object has; nothing in Algorithm 2
asks whether the rest of the region's contacts, or the other regions' contacts that no part
matched, lie on the hypothesised object. :func:`verify_objects` does: the object poses that the
step proposes (each object's best hypothesis of part fitting, the pose implied by each region's
top parts, and each object's verified pose of the previous steps) are polished by ICP against the
whole object's database entry and scored by eq. 6 over *all* contact points; each object keeps
its best pose (an object memory, as the part memory keeps parts'), and the answer is the best
object. So the parts still propose every pose, and the whole object's fit decides between them.
With ``object_proposals`` > 0 whole-object Batch RANSAC on the run's cloud proposes poses too
(:func:`ransac_candidates`).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import NamedTuple

import jax
import jax.numpy as jnp

from ..config import check_number, param_tree, traced_field
from ..geometry.se3 import inverse
from ..geometry.vec import sq_distances
from .batch_ransac import Hypotheses, RansacParams, batch_ransac, random_valid_subset
from .bricppf import (BRICPPFParams, Observation, ParticleState, contact_weight, dead_state, polish,
                      step_with_hypotheses)
from .likelihood import (log_contact_likelihood, log_contact_likelihood_of_distances, log_free_inside_likelihood,
                         surface_distances)
from .part_fitting import (PartFittingParams, PartHypotheses, PartMatches, balanced_matches, best_hypothesis,
                           best_of_each_part, match_prior, overlap_fraction, part_fitting, region_recognised,
                           top_distinct_parts, top_matches)


@param_tree
@dataclass(frozen=True)
class PartRecognitionParams:
    """n_regions: G region slots; region_radius: contact points this close to an edge's points
    form its region (m); min_region_points: fewer and the slot is empty; top_k: parts reported
    per region (Fig. 19 counts a region right when a correct part is among the top five).
    bricppf: BRICPPF per region, with the paper's triplet registration
    (``geometric_registrations=0``) and the paper's ICP on every evaluation contact
    (``icp_contacts=0``): whole-object BRICPPF's geometric registrations and ICP subset have not
    been measured on parts.
    verify, free_lam, free_margin: the whole-object verification (module docstring) and its
    free space; context_share: with ``verify``, a part of a verified object counts as a region's
    in Fig. 19's ranking when this share of the region's contacts lie within
    ``fitting.overlap_dist`` of it (:func:`rank_in_context`); object_proposals: with the
    verification, the objects (at most this many, static; 0: none, the parts alone propose) whose
    best pose by whole-object Batch RANSAC on the run's whole cloud (``object_ransac``, BRICPPF's
    settings) joins the verification's proposals (:func:`ransac_candidates`);
    disagreement_jump: with the verification, a recognition run's jumps go to where its two
    best verified objects disagree most
    (:func:`~tactile_jax.exploration.edge_scan.disagreement_jump`), not to the answer's least
    explored part (traced; off: the jumps of the recorded figures)."""

    n_regions: int = 4
    region_radius: float = 0.015
    min_region_points: int = 10
    top_k: int = 5
    part_memory: bool = True
    verify: bool = traced_field(False)
    free_lam: float = 0.0
    free_margin: float = 0.01
    context_share: float = 0.5
    object_proposals: int = 0
    disagreement_jump: bool = traced_field(False)
    object_ransac: RansacParams = field(default_factory=lambda: BRICPPFParams().ransac)
    bricppf: BRICPPFParams = field(default_factory=lambda: BRICPPFParams(
        ransac=RansacParams(prune_per_object=True, geometric_registrations=0), icp_contacts=0))
    fitting: PartFittingParams = field(default_factory=PartFittingParams)

    def __post_init__(self):
        check_number("estimator.context_share", self.context_share, lo=0, hi=1,
                     why="a share of the region's contacts")
        check_number("estimator.object_proposals", self.object_proposals, lo=0,
                     why="a count of objects; 0 turns the whole-object proposals off")


class RegionSlots(NamedTuple):
    """label: (G,) int32 edge label of each slot (-1: empty); particles: ParticleState with a
    leading G axis (part index as ``obj``, ``T_world_obj`` = T_world_part); part_T: (G, P, 4, 4)
    the best T_world_part found so far for each of the P parts; part_seen: (G, P) bool, whether
    that part has had a particle or a Batch RANSAC hypothesis in the slot (both stay empty when
    ``part_memory`` is off)."""

    label: jax.Array
    particles: ParticleState
    part_T: jax.Array
    part_seen: jax.Array


class PartStepInfo(NamedTuple):
    """obj: () recognised object (-1: none); T_world_obj: (4, 4); weight: () eq. 11 weight;
    region_valid: (G,); region_points: (G,) pts_r; top_parts: (G, top_k) distinct part indices
    ranked by their best particle (−1: fewer live parts), top_T_world_part: (G, top_k, 4, 4)
    their poses;
    overlap: (G,) n_overlap / N of the best match; recognised: (G,) both criteria hold;
    member: (G,) regions in the best hypothesis; region_mask: (G, M) each region's contact points;
    hypotheses: the step's set S of Algorithm 2 (:class:`PartHypotheses`)."""

    obj: jax.Array
    T_world_obj: jax.Array
    weight: jax.Array
    region_valid: jax.Array
    region_points: jax.Array
    top_parts: jax.Array
    top_T_world_part: jax.Array
    overlap: jax.Array
    recognised: jax.Array
    member: jax.Array
    region_mask: jax.Array
    hypotheses: PartHypotheses


def init_slots(params: PartRecognitionParams, n_parts: int) -> RegionSlots:
    """Empty slots for a part database of ``n_parts`` parts."""
    G = params.n_regions
    d = dead_state(params.bricppf.n_particles)
    return RegionSlots(jnp.full(G, -1, jnp.int32), jax.tree.map(lambda a: jnp.stack([a] * G), d),
                       jnp.tile(jnp.eye(4), (G, n_parts, 1, 1)), jnp.zeros((G, n_parts), bool))


def update_part_memory(key: jax.Array, part_T: jax.Array, part_seen: jax.Array, particles: ParticleState,
                       hypotheses, contacts: jax.Array, region_mask: jax.Array, part_db,
                       params: PartRecognitionParams):
    """One slot's best pose per part (module docstring), for P parts.

    part_T (P, 4, 4), part_seen (P,): the memory; particles: the slot's particles after this
    step's BRICPPF (n_p); hypotheses: that step's Batch RANSAC hypotheses (H);
    contacts (M, 3) world, region_mask (M,). For each part, three candidates are scored by eq. 6
    on the same random subset of the region's points: its stored pose, this step's best particle
    of that part and its best hypothesis (each picked by its own score), and the best is kept.
    Returns (part_T, part_seen, score (P,)); the score is −inf for a part never proposed.
    """
    P = part_T.shape[0]
    pc, mc = random_valid_subset(key, contacts, region_mask, params.bricppf.eval_contacts)
    d_out = params.bricppf.d_outlier
    score = jax.vmap(lambda o, T_: log_contact_likelihood(part_db.field, o, T_, pc, mc, d_out))
    parts = jnp.arange(P)
    best = lambda o, T_, s_: best_of_each_part(o, T_, s_, P)[::2]                      # (pose, has)
    cands = [(part_T, part_seen), best(particles.obj, particles.T_world_obj, particles.score),
             best(hypotheses.obj, hypotheses.T_world_obj, hypotheses.log_w)]
    T_c = jnp.stack([c[0] for c in cands])                                                # (C, P, 4, 4)
    has = jnp.stack([c[1] for c in cands])                                                # (C, P)
    s_c = jnp.where(has, jax.vmap(lambda T_: score(parts, T_))(T_c), -jnp.inf)
    c = jnp.argmax(s_c, axis=0)                                    # ties keep the stored pose
    return (T_c[c, parts], jnp.any(has, axis=0), jnp.max(s_c, axis=0))


def segment_regions(edge_points, edge_label, contacts, contact_mask, params: PartRecognitionParams,
                    max_labels: int):
    """The G largest edge labels and their regions.

    Returns labels (G,) int32 (-1: none) and region masks (G, M) over the contact points.
    """
    G = params.n_regions
    ok = edge_label >= 0
    counts = jax.ops.segment_sum(ok.astype(jnp.int32), jnp.where(ok, edge_label, max_labels),
                                 num_segments=max_labels + 1)[:max_labels]
    c, lab = jax.lax.top_k(counts, G)
    lab = jnp.where(c > 0, lab, -1).astype(jnp.int32)
    d2 = sq_distances(contacts, edge_points)                                      # (M, C)
    r2 = params.region_radius ** 2

    def region(l):
        near = jnp.any((d2 < r2) & (edge_label[None] == l) & ok[None], axis=1)
        return near & contact_mask & (l >= 0)

    masks = jax.vmap(region)(lab)
    enough = jnp.sum(masks, 1) >= params.min_region_points
    return jnp.where(enough, lab, -1), masks & enough[:, None]


def parts_step(key: jax.Array, slots: RegionSlots, edge_points, edge_label, contacts, contact_mask,
               part_db, part_object, T_obj_part, params: PartRecognitionParams, max_labels: int,
               part_class=None, evidence=None):
    """One recognition-by-parts step. ``part_db`` is the parts' ObjectDatabase; part_object (P,)
    and T_obj_part (P, 4, 4) place the parts on their objects; part_class (P,) and evidence (P,)
    (:class:`~tactile_jax.objects.PartDatabase`; None: every part its own class, evidence 1) feed
    ``fitting.balance`` and ``fitting.distinct_weight``. Returns (slots, PartStepInfo)."""
    G = params.n_regions
    P = part_object.shape[0]
    k_pf, k_fit, k_mem = jax.random.split(key, 3)
    lab, masks = segment_regions(edge_points, edge_label, contacts, contact_mask, params, max_labels)
    # slots: keep particles where the label stays, restart where a new label arrives
    dead = dead_state(params.bricppf.n_particles)
    same = lab == slots.label
    particles = jax.tree.map(lambda a, d: jnp.where(same.reshape((G,) + (1,) * (a.ndim - 1)), a, d[None]),
                             slots.particles, dead)
    def one(k, st, mask):
        # BRICPPF per region with a weight of the region's contacts alone (no free space)
        return step_with_hypotheses(k, st, Observation(contacts, mask), part_db, params.bricppf, contact_weight)

    new_p, _, hyp_r = jax.vmap(one)(jax.random.split(k_pf, G), particles, masks)
    valid = lab >= 0
    new_p = jax.tree.map(lambda a, d: jnp.where(valid.reshape((G,) + (1,) * (a.ndim - 1)), a, d[None]),
                         new_p, dead)
    if params.part_memory:
        # the part memory restarts with its slot, and stays empty in an empty slot
        keep = (same & valid)[:, None]
        mem_T, mem_seen, mem_s = jax.vmap(
            lambda k, T_, sn, p_, h_, m_: update_part_memory(k, T_, sn, p_, h_, contacts, m_, part_db, params))(
            jax.random.split(k_mem, G), slots.part_T, slots.part_seen & keep, new_p, hyp_r, masks)
        mem_seen = mem_seen & valid[:, None]
        mem_s = jnp.where(mem_seen, mem_s, -jnp.inf)
        # distinct parts, each at its best pose so far
        source = (jnp.broadcast_to(jnp.arange(P, dtype=jnp.int32), (G, P)), mem_T, mem_s)
    else:
        mem_T, mem_seen = slots.part_T, slots.part_seen          # unused: stays as initialised
        source = (new_p.obj, new_p.T_world_obj, new_p.score)
    part, T_wp, w = jax.vmap(lambda o, T_, s_: top_matches(o, T_, s_, params.fitting.t_matches,
                                                                 params.fitting.match_temperature))(*source)
    n_pts = jnp.sum(masks, 1)
    P_idx = jnp.arange(P, dtype=jnp.int32)
    prior = match_prior(part_object, P_idx if part_class is None else part_class)
    m = balanced_matches(PartMatches(part, T_wp, w, n_pts, valid), jnp.log(prior),
                         jnp.ones(P) if evidence is None else evidence, params.fitting)
    hyp = part_fitting(k_fit, m, part_object, T_obj_part, params.fitting)
    obj, T, weight, member = best_hypothesis(hyp)

    # part match evaluation of each region's best match
    def evaluate(g):
        bp = jnp.maximum(part[g, 0], 0)
        ov = overlap_fraction(part_db.fine_points[bp], part_db.fine_mask[bp], T_wp[g, 0], contacts,
                              masks[g], params.fitting.overlap_dist)
        # eq. 7 of the best match; eq. 6 is already a mean over points, so no division by pts_r
        best_score = jnp.max(source[2][g])
        return ov, region_recognised(ov, best_score, params.fitting) & valid[g] & (part[g, 0] >= 0)

    ov, rec = jax.vmap(evaluate)(jnp.arange(G))
    # the reported ranking (Fig. 19): distinct parts, each at its best pose (memory or particle)
    top_p, top_T = jax.vmap(lambda o, T_, s_: top_distinct_parts(o, T_, s_, params.top_k, P))(*source)
    top_p = jnp.where(valid[:, None], top_p, -1)
    info = PartStepInfo(obj, T, weight, valid, n_pts, top_p, top_T, jnp.where(valid, ov, 0.0), rec,
                        member, masks, hyp)
    return RegionSlots(lab, new_p, mem_T, mem_seen), info


class ObjectMemory(NamedTuple):
    """The verified pose of every database object so far (:func:`verify_objects`):
    T_world_obj (O, 4, 4), seen (O,) bool (whether the object has been proposed), score (O,) its
    verification score on the latest step's contacts (−inf: not seen)."""

    T_world_obj: jax.Array
    seen: jax.Array
    score: jax.Array


def init_object_memory(n_objects: int) -> ObjectMemory:
    return ObjectMemory(jnp.tile(jnp.eye(4), (n_objects, 1, 1)), jnp.zeros(n_objects, bool),
                        jnp.full(n_objects, -jnp.inf))


def object_candidates(info: PartStepInfo, part_object: jax.Array, T_obj_part: jax.Array, n_objects: int):
    """The object poses one parts step proposes: each object's best hypothesis of part fitting
    (by eq. 11) and the object pose implied by each region's top parts. Returns obj (C,) int32
    (−1: none) and T_world_obj (C, 4, 4), C = n_objects + G · top_k."""
    h = info.hypotheses
    T_best, _, has = best_of_each_part(h.obj, h.T_world_obj, jnp.where(h.obj >= 0, h.weight, -jnp.inf),
                                       n_objects)
    o_fit = jnp.where(has, jnp.arange(n_objects, dtype=jnp.int32), -1)
    p = info.top_parts.reshape(-1)
    pp = jnp.maximum(p, 0)
    T_reg = jnp.einsum("cij,cjk->cik", info.top_T_world_part.reshape(-1, 4, 4),
                       jax.vmap(inverse)(T_obj_part[pp]))
    o_reg = jnp.where(p >= 0, part_object[pp], -1).astype(jnp.int32)
    return jnp.concatenate([o_fit, o_reg]), jnp.concatenate([T_best, T_reg])


def ransac_candidates(key: jax.Array, points: jax.Array, mask: jax.Array, object_db,
                      params: PartRecognitionParams):
    """Whole-object proposals for the verification (``object_proposals`` > 0; an addition to the
    paper, whose Algorithm 2 proposes object poses from part matches alone). Batch RANSAC
    (``object_ransac``) on the run's whole contact cloud, points (M, 3) world with mask (M,),
    against the whole objects' database; the best hypothesis of each of the
    ``object_proposals`` best objects. Parts propose an object's pose only through a part the
    scan found and a region matched to it; a region that fits the wrong part (a rim arc taken for
    a base's) proposes a wrong pose, and no later step may propose the right one. The whole
    cloud's features propose the object's pose directly. Returns obj (m,) int32 (−1: fewer
    objects with a valid hypothesis) and T_world_obj (m, 4, 4), m = ``object_proposals``."""
    h = batch_ransac(key, object_db, points, mask, params.object_ransac)
    return best_objects(h, params.object_proposals, object_db.n_objects)


def best_objects(h: Hypotheses, m: int, n_objects: int):
    """The best hypothesis of each of the ``m`` (static) best objects among Batch RANSAC's
    hypotheses ``h`` (objects ranked by their best ``log_w``): obj (m,) int32 (−1 where fewer
    objects have a valid hypothesis) and T_world_obj (m, 4, 4)."""
    return top_distinct_parts(h.obj, h.T_world_obj, h.log_w, m, n_objects)


def object_score(object_db, params: PartRecognitionParams, obj: jax.Array, T_world_obj: jax.Array,
                 pc: jax.Array, mc: jax.Array, free: jax.Array | None = None, free_mask: jax.Array | None = None):
    """The verification's log weight of one whole-object hypothesis: eq. 6 of the contacts
    (pc (E, 3), mc (E,)) and, with ``free``, the inside-only eq. 10 of the swept free space."""
    s = log_contact_likelihood(object_db.field, obj, T_world_obj, pc, mc, params.bricppf.d_outlier)
    if free is not None:
        s = s + log_free_inside_likelihood(object_db.field, object_db.fine_points, object_db.fine_normals, obj,
                                           T_world_obj, free, free_mask, params.free_margin, params.free_lam)
    return s


def verify_objects(memory: ObjectMemory, cand_obj: jax.Array, cand_T: jax.Array, pc: jax.Array, mc: jax.Array,
                   object_db, params: PartRecognitionParams, free: jax.Array | None = None,
                   free_mask: jax.Array | None = None):
    """Whole-object verification (module docstring) of one run's step.

    memory: the verified poses so far (O objects); cand_obj (C,), cand_T (C, 4, 4): this step's
    proposals (:func:`object_candidates`); pc (E, 3) world, mc (E,): the evaluation contacts
    (``bricppf.eval_contacts`` random ones of the run's cloud, which the caller draws once and
    also scores its diagnosis on); object_db: the whole objects' database. Each proposal and each
    remembered pose is polished by ICP (the per-particle ICP of BRICPPF, ``params.bricppf``) on
    them and scored by eq. 6 on them, plus, with ``free`` (F, 3) world and
    ``free_mask`` (F,) (the presses' swept free space), ``params.free_lam`` per free point deep
    inside it; every object keeps its best. Returns
    (memory, obj (), T_world_obj (4, 4), score ()); obj is −1 while nothing was proposed.
    """
    O = memory.seen.shape[0]
    bp = params.bricppf
    objs = jnp.concatenate([jnp.where(memory.seen, jnp.arange(O, dtype=jnp.int32), -1), cand_obj])
    Ts = jnp.concatenate([memory.T_world_obj, cand_T])

    def one(o, T):
        oo = jnp.maximum(o, 0)
        T_icp, _ = polish(object_db, bp, oo, T, pc, mc, None)
        s = object_score(object_db, params, oo, T_icp, pc, mc, free, free_mask)
        return T_icp, jnp.where((o >= 0) & jnp.isfinite(s), s, -jnp.inf)

    T_v, s_v = jax.vmap(one)(objs, Ts)
    T_o, s_o, has = best_of_each_part(objs, T_v, s_v, O)
    seen = memory.seen | has
    T_o = jnp.where(has[:, None, None], T_o, memory.T_world_obj)
    s_o = jnp.where(has, s_o, -jnp.inf)
    best = jnp.argmax(s_o)
    ok = jnp.isfinite(s_o[best])
    return (ObjectMemory(T_o, seen, s_o), jnp.where(ok, best, -1).astype(jnp.int32),
            jnp.where(ok, T_o[best], jnp.eye(4)), s_o[best])


def rank_in_context(key: jax.Array, top_parts: jax.Array, top_T_world_part: jax.Array, memory: ObjectMemory,
                    contacts: jax.Array, region_mask: jax.Array, part_db, part_object: jax.Array,
                    T_obj_part: jax.Array, params: PartRecognitionParams):
    """One region's part ranking in the context of the verified objects (with ``verify``).

    The region's own ranking (top_parts (k,), top_T_world_part (k, 4, 4), by eq. 6 on the region
    alone) cannot tell apart parts that fit it equally (a straight edge fits many objects' edges).
    The verification (:func:`verify_objects`) holds every proposed object at its verified pose
    and its score on all contacts (``memory``); each object places its parts there. A part is
    the region's when the region's contacts lie on it at that placement: at least
    ``context_share`` of them within ``fitting.overlap_dist`` of it (a region that spans a corner
    lies half on each of two parts), or eq. 6 of them against it at least
    ``fitting.quality_index`` (the part match evaluation's quality test). Each object's best such
    part by eq. 6 comes first, the objects in the order of their verification scores (the
    recognised object's first), then the region's own ranking; a part is not repeated. With no
    verified object (or none with such a part) the ranking is the region's. Returns (parts (k,),
    poses (k, 4, 4)). Not the paper's ranking: §6.2.2 ranks the part matches of the region alone."""
    P = part_object.shape[0]
    O = memory.seen.shape[0]
    k = top_parts.shape[0]
    fp = params.fitting
    pc, mc = random_valid_subset(key, contacts, region_mask, params.bricppf.eval_contacts)
    T_wp = jnp.einsum("pij,pjk->pik", memory.T_world_obj[part_object], T_obj_part)

    def fit(p, T):
        d = surface_distances(part_db.field, p, T, pc)        # one field lookup serves both tests
        on = jnp.sum(mc & (d <= fp.overlap_dist)) / jnp.maximum(jnp.sum(mc), 1)
        return log_contact_likelihood_of_distances(d, mc, params.bricppf.d_outlier), on

    s, on = jax.vmap(fit)(jnp.arange(P), T_wp)
    alive = memory.seen & jnp.isfinite(memory.score)
    fits = (alive[part_object] & jnp.any(mc) & ((s >= fp.quality_index) | (on >= params.context_share)))
    s_fit = jnp.where(fits, s, -jnp.inf)
    # each object's best fitting part (ties: the lower index), its rank key from the object's score
    best_s = jax.ops.segment_max(s_fit, part_object, num_segments=O)
    cand = fits & (s_fit >= best_s[part_object])
    first = jax.ops.segment_min(jnp.where(cand, jnp.arange(P), P), part_object, num_segments=O)
    chosen = cand & (jnp.arange(P) == first[part_object])
    order = jnp.argsort(-jnp.where(alive, memory.score, -jnp.inf))
    rank = jnp.zeros(O, jnp.int32).at[order].set(jnp.arange(O, dtype=jnp.int32))
    # rank keys: the objects' parts in (2, 3], then the region's ranking in (−1, 0]
    key_obj = jnp.where(chosen, 2.0 + (O - rank[part_object]) / O, -jnp.inf)
    slot = jnp.where(top_parts >= 0, top_parts, P)
    reg = jnp.full(P, -jnp.inf).at[slot].max(-jnp.arange(k) / k, mode="drop")
    T_reg = jnp.tile(jnp.eye(4), (P, 1, 1)).at[slot].set(top_T_world_part, mode="drop")
    key_ = jnp.maximum(key_obj, reg)
    top, j = jax.lax.top_k(key_, min(k, P))
    ok = jnp.isfinite(top)
    parts = jnp.where(ok, j, -1).astype(jnp.int32)
    T = jnp.where(chosen[j][:, None, None], T_wp[j], T_reg[j])
    if k > P:
        parts = jnp.concatenate([parts, jnp.full(k - P, -1, jnp.int32)])
        T = jnp.concatenate([T, jnp.tile(jnp.eye(4), (k - P, 1, 1))])
    return parts, T
