"""Recognition by parts, one exploration step (§5.3, Fig. 10): region segmentation, BRICPPF per
region against the part database, part match evaluation, part fitting.

Regions. The cumulative edges of edge following (:class:`~tactile_jax.edges.EdgeState`), split
at their corners into segments (:func:`~tactile_jax.edges.segments.split_at_corners`, as the part
database's edges are), define the regions: region g holds the contact points within
``region_radius`` of the edge points of one segment (``edge_label`` below holds segment ids).
G fixed region slots follow the G labels with the most edge points; a slot keeps its BRICPPF
particles while its label stays, and restarts from the dead state when a new label takes it
(labels that merge during exploration fuse their regions, as in the paper).

Free space. The single pad of edge following sweeps no links, so PC_free is empty here and eq. 10
contributes nothing; eq. 7 reduces to the contact term.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import NamedTuple

import jax
import jax.numpy as jnp

from .bricppf import BRICPPFParams, Observation, ParticleState, dead_state, step as bricppf_step
from .part_fitting import (PartFittingParams, PartHypotheses, PartMatches, best_hypothesis,
                           overlap_fraction, part_fitting, region_recognised, top_distinct_parts, top_matches)


@dataclass(frozen=True)
class PartRecognitionParams:
    """n_regions: G region slots; region_radius: contact points this close to an edge's points
    form its region (m); min_region_points: fewer and the slot is empty; top_k: parts reported
    per region (Fig. 19 counts a region right when a correct part is among the top five)."""

    n_regions: int = 4
    region_radius: float = 0.015
    min_region_points: int = 10
    top_k: int = 5
    bricppf: BRICPPFParams = field(default_factory=BRICPPFParams)
    fitting: PartFittingParams = field(default_factory=PartFittingParams)


class RegionSlots(NamedTuple):
    """label: (G,) int32 edge label of each slot (-1: empty); particles: ParticleState with a
    leading G axis (part index as ``obj``, ``T_world_obj`` = T_world_part)."""

    label: jax.Array
    particles: ParticleState


class PartStepInfo(NamedTuple):
    """obj: () recognised object (-1: none); T_world_obj: (4, 4); weight: () eq. 11 weight;
    region_valid: (G,); region_points: (G,) pts_r; top_parts: (G, top_k) distinct part indices
    ranked by their best particle (−1: fewer live parts), top_T_world_part: (G, top_k, 4, 4)
    their poses;
    overlap: (G,) n_overlap / N of the best match; recognised: (G,) both criteria hold;
    member: (G,) regions in the best hypothesis; region_mask: (G, M) each region's contact points."""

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


def init_slots(params: PartRecognitionParams) -> RegionSlots:
    G = params.n_regions
    d = dead_state(params.bricppf.n_particles)
    return RegionSlots(jnp.full(G, -1, jnp.int32), jax.tree.map(lambda a: jnp.stack([a] * G), d))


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
    d2 = jnp.sum((contacts[:, None] - edge_points[None]) ** 2, -1)                # (M, C)
    r2 = params.region_radius ** 2

    def region(l):
        near = jnp.any((d2 < r2) & (edge_label[None] == l) & ok[None], axis=1)
        return near & contact_mask & (l >= 0)

    masks = jax.vmap(region)(lab)
    enough = jnp.sum(masks, 1) >= params.min_region_points
    return jnp.where(enough, lab, -1), masks & enough[:, None]


def parts_step(key: jax.Array, slots: RegionSlots, edge_points, edge_label, contacts, contact_mask,
               part_db, part_object, T_obj_part, params: PartRecognitionParams, max_labels: int):
    """One recognition-by-parts step. ``part_db`` is the parts' ObjectDatabase; part_object (P,)
    and T_obj_part (P, 4, 4) place the parts on their objects. Returns (slots, PartStepInfo)."""
    G = params.n_regions
    k_pf, k_fit = jax.random.split(key)
    lab, masks = segment_regions(edge_points, edge_label, contacts, contact_mask, params, max_labels)
    # slots: keep particles where the label stays, restart where a new label arrives
    dead = dead_state(params.bricppf.n_particles)
    same = lab == slots.label
    particles = jax.tree.map(lambda a, d: jnp.where(same.reshape((G,) + (1,) * (a.ndim - 1)), a, d[None]),
                             slots.particles, dead)
    no_free = jnp.zeros((1, 3))

    def one(k, st, mask):
        obs = Observation(contacts, mask, no_free, jnp.zeros(1, bool))
        return bricppf_step(k, st, obs, part_db, params.bricppf)

    new_p, _ = jax.vmap(one)(jax.random.split(k_pf, G), particles, masks)
    valid = lab >= 0
    new_p = jax.tree.map(lambda a, d: jnp.where(valid.reshape((G,) + (1,) * (a.ndim - 1)), a, d[None]),
                         new_p, dead)
    part, T_wp, w = jax.vmap(lambda p: top_matches(p.obj, p.T_world_obj, p.score, params.fitting.t_matches))(new_p)
    n_pts = jnp.sum(masks, 1)
    m = PartMatches(part, T_wp, w, n_pts, valid)
    hyp = part_fitting(k_fit, m, part_object, T_obj_part, params.fitting)
    obj, T, weight, member = best_hypothesis(hyp)

    # part match evaluation of each region's best match
    def evaluate(g):
        bp = jnp.maximum(part[g, 0], 0)
        ov = overlap_fraction(part_db.fine_points[bp], part_db.fine_mask[bp], T_wp[g, 0], contacts,
                              masks[g], params.fitting.overlap_dist)
        best_score = jnp.max(new_p.score[g])
        per_point = best_score / jnp.maximum(n_pts[g], 1)
        return ov, region_recognised(ov, per_point, params.fitting) & valid[g] & (part[g, 0] >= 0)

    ov, rec = jax.vmap(evaluate)(jnp.arange(G))
    # the reported ranking (Fig. 19): distinct parts, each at its best particle
    top_p, top_T = jax.vmap(lambda p: top_distinct_parts(p.obj, p.T_world_obj, p.score, params.top_k))(new_p)
    top_p = jnp.where(valid[:, None], top_p, -1)
    info = PartStepInfo(obj, T, weight, valid, n_pts, top_p, top_T, jnp.where(valid, ov, 0.0), rec,
                        member, masks)
    return RegionSlots(lab, new_p), info
