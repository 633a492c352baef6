"""Measurement likelihoods of a hypothesis (object, pose), in log space (§4.3.2, §4.4.3).

A hypothesis is an object id ``obj`` and its pose ``T_world_obj``. The clouds are in the world
frame and are mapped into the object frame by ``T_world_obj⁻¹``; distances to the object's
database fine cloud come from its distance field (:func:`~tactile_jax.field_distance`: trilinear
near the object, a provable lower bound far from it). Padded points carry ``mask = False``.

    e_cont(d)  = (d / d_outlier)²  if d < d_outlier, else 1                       (eq. 5)
    log p_cont = −(1/C) Σ_i e_cont(d_i)                                           (eq. 6 / 8)
    e_free(d)  = (d_thresh² − d²) / d_thresh²  if d ≤ d_thresh, else 0            (eq. 9)
    log p_free = −λ Σ_i e_free(d_i)                                               (eq. 10)
    log p      = log p_cont + log p_free                                          (eq. 7)

Optionally (``inside``, an addition to the paper) a free point that lies *inside* the hypothesis's
object, more than a margin from its surface, counts as on its surface, d = 0, so it pays eq. 9's
full 1: eq. 9 reads an unsigned distance, so a free point deep inside a wrong object (more than
d_thresh from its surface) costs it nothing, although it is the plainest contradiction free
space can show. The margin keeps the true object clear of it: the free space is marked from the
believed wrist pose, so with an EEF error of a few millimetres the swept volume reaches that far
into the true object.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp

from ..geometry.distance_field import DistanceField, field_distance, field_inside, field_nearest, field_surfel_distance
from ..geometry.se3 import inverse, transform
from .icp import grasp_shifts, same_grasp


def contact_error(d: jax.Array, d_outlier: float) -> jax.Array:
    """Eq. 5, elementwise."""
    return jnp.where(d < d_outlier, (d / d_outlier) ** 2, 1.0)


def free_error(d: jax.Array, d_thresh) -> jax.Array:
    """Eq. 9, elementwise (``d_thresh`` a number or one per point; a threshold of 0 gives 0)."""
    safe = jnp.where(d_thresh > 0, d_thresh, 1.0)
    return jnp.where((d <= d_thresh) & (d_thresh > 0), (safe ** 2 - d ** 2) / safe ** 2, 0.0)


def surface_distances(fields: DistanceField, obj, T_world_obj, p_world, surfel=None) -> jax.Array:
    """Distances (P,) of world points (P, 3) to object ``obj`` at ``T_world_obj``: its field's
    (:func:`~tactile_jax.field_distance`), or with ``surfel = (fine_points, fine_normals,
    radius)`` the distance to the stored points' disks (:func:`~tactile_jax.geometry.
    field_surfel_distance`)."""
    p_obj = transform(inverse(T_world_obj), p_world)
    if surfel is None:
        return jax.vmap(lambda p: field_distance(fields, p, obj))(p_obj)
    fine, normals, radius = surfel
    return jax.vmap(lambda p: field_surfel_distance(fields, fine, normals, p, radius, obj))(p_obj)


def log_contact_likelihood_of_distances(d: jax.Array, mask: jax.Array, d_outlier: float = 0.2) -> jax.Array:
    """Eq. 6/8 from the contacts' distances d (C,) with mask (C,); 0 when no point is valid."""
    n = jnp.maximum(jnp.sum(mask), 1)
    return -jnp.sum(jnp.where(mask, contact_error(d, d_outlier), 0.0)) / n


def log_contact_likelihood(fields: DistanceField, obj: jax.Array, T_world_obj: jax.Array,
                           contacts: jax.Array, mask: jax.Array, d_outlier: float = 0.2,
                           surfel=None) -> jax.Array:
    """log p_cont (eq. 6/8) of contacts (C, 3) world with mask (C,); 0 when no point is valid.
    ``surfel``: as :func:`surface_distances`."""
    return log_contact_likelihood_of_distances(surface_distances(fields, obj, T_world_obj, contacts, surfel),
                                               mask, d_outlier)


def log_free_likelihood(fields: DistanceField, obj: jax.Array, T_world_obj: jax.Array,
                        free: jax.Array, mask: jax.Array, d_thresh=0.02,
                        lam: float = 0.02, inside=None) -> jax.Array:
    """log p_free (eq. 10) of free-space points (Q, 3) world with mask (Q,).

    Args:
      inside: None (the paper), or ``(fine_points, fine_normals, margin)`` of the database and a
        depth: a free point inside the object (:func:`~tactile_jax.geometry.field_inside`) and
        more than ``margin`` from its surface then counts as d = 0.
    """
    d = surface_distances(fields, obj, T_world_obj, free)
    if inside is not None:
        fine, normals, margin = inside
        p_obj = transform(inverse(T_world_obj), free)
        within = jax.vmap(lambda p: field_inside(fields, fine, normals, p, obj))(p_obj)
        d = jnp.where(within & (d > margin), 0.0, d)
    e = free_error(d, d_thresh)
    return -lam * jnp.sum(jnp.where(mask, e, 0.0))


def log_free_inside_likelihood(fields: DistanceField, fine_points: jax.Array, fine_normals: jax.Array,
                               obj: jax.Array, T_world_obj: jax.Array, free: jax.Array, mask: jax.Array,
                               margin, lam) -> jax.Array:
    """Eq. 10 with the inside rule alone (eq. 9's d_thresh → 0): −λ times the number of free points
    (Q, 3) world, mask (Q,), that lie inside the hypothesis's object more than ``margin`` from its
    surface. For free space known to be free right up to the true surface (a pad's press), where
    eq. 9's charge on free points *near* a surface would fall on the truth itself."""
    d = surface_distances(fields, obj, T_world_obj, free)
    p_obj = transform(inverse(T_world_obj), free)
    within = jax.vmap(lambda p: field_inside(fields, fine_points, fine_normals, p, obj))(p_obj)
    return -lam * jnp.sum(mask & within & (d > margin)).astype(free.dtype)


def log_likelihood(fields: DistanceField, obj: jax.Array, T_world_obj: jax.Array,
                   contacts: jax.Array, contact_mask: jax.Array, free: jax.Array,
                   free_mask: jax.Array, d_outlier: float = 0.2, d_thresh: float = 0.02,
                   lam: float = 0.02) -> jax.Array:
    """log p(z | x, DB) of eq. 7: contact and free-space terms."""
    return (log_contact_likelihood(fields, obj, T_world_obj, contacts, contact_mask, d_outlier)
            + log_free_likelihood(fields, obj, T_world_obj, free, free_mask, d_thresh, lam))


def wrist_kappa(sigma_point, sigma_wrist):
    """κ = σ_point² / σ_wrist², the weight of the wrist offsets' Gaussian prior against the point
    noise in their MAP fit (:func:`~tactile_jax.estimation.icp.grasp_shifts`)."""
    return sigma_point ** 2 / jnp.maximum(sigma_wrist ** 2, 1e-12)


def wrist_corrected(fields: DistanceField, fine_points: jax.Array, fine_normals: jax.Array, obj: jax.Array,
                    T_world_obj: jax.Array, contacts: jax.Array, mask: jax.Array, grasp: jax.Array,
                    sigma_point, sigma_wrist, d_max: float = 0.03):
    """Contacts (C, 3) world moved by their grasp's wrist offset, and the offsets' prior cost
    in eq. 6's units (an addition to the paper, for an arm whose every grasp carries its own
    pose error: the Orion7P's 5 mm per axis underwater).

    Each grasp g (``grasp`` (C,), −1: none) gets the translation t_g that is the MAP estimate
    of a point-to-plane fit of its contacts to the hypothesis's surface under a Gaussian prior
    t_g ~ N(0, σ_wrist² I) and point noise σ_point: t_g = (Σ n nᵀ + κ I)⁻¹ Σ n ((q − p) · n),
    κ = σ_point² / σ_wrist², over the grasp's valid contacts p with nearest database point q and
    normal n (pairs farther than ``d_max`` left out, as ICP does). A shift moves a patch; it
    cannot bend it, so the true object fits mutually shifted patches up to the point noise while
    a wrong shape still misfits. The cost is κ Σ_g |t_g|² / C: divided by d_out² it is the
    prior's −log N(t_g) in eq. 6's units (eq. 6, −(1/C) Σ (d/d_out)², is a Gaussian
    log-likelihood of σ_point times 2 σ_point² / (C d_out²)). The grasps are compared point by
    point (a (C, C) same-grasp matrix), so no grasp count is static. Returns (moved contacts
    (C, 3) world, the cost ()).
    """
    p_obj = transform(inverse(T_world_obj), contacts)
    d, idx = jax.vmap(lambda p: field_nearest(fields, fine_points, p, obj))(p_obj)
    q, n = fine_points[obj, idx], fine_normals[obj, idx]
    kappa = wrist_kappa(sigma_point, sigma_wrist)
    t = grasp_shifts(p_obj, q, n, mask & (d < d_max), grasp, kappa)
    moved = transform(T_world_obj, p_obj + t)
    # Σ_g |t_g|²: each of a grasp's n_g valid points carries 1 / n_g of its |t_g|²
    n_g = jnp.maximum(same_grasp(grasp, contacts.dtype) @ mask.astype(contacts.dtype), 1.0)
    cost = kappa * jnp.sum(jnp.where(mask, jnp.sum(t * t, -1) / n_g, 0.0)) / jnp.maximum(jnp.sum(mask), 1)
    return moved, cost
