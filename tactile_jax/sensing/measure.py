"""One data-collection grasp, end to end: EEF error, approach, Close Fingers, sensor model, fusion.

The wrist pose the robot *believes* (commanded, measured by the arm) differs from the true one by
the arm's EEF error: T_true = T_cmd · δ with δ ~ N(0, σ_pos², σ_rot²) per grasp. The physics
(approach, closing, tactile images) uses the true pose; the measurements (eq. 3 and the swept
volume) use the believed pose, so the estimator sees the error as the paper describes.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import NamedTuple

import jax
import jax.numpy as jnp

from ..config import param_tree, static_field
from ..geometry.se3 import check_pose, se3_exp_unit_axis
from .fusion import (OCCUPIED, ContactCloud, Occupancy, add_points, box_samples, empty_cloud,
                     empty_occupancy, mark, mark_swept_links, mark_swept_prisms)
from .gripper import Gripper
from .contact import (Grasp, approach, close_fingers, open_hand_boxes, open_hand_surface_probes,
                      sensels_inside)
from .sensor_model import SensorProfile, contact_points_pad, contact_points_world, read_pads
from .world import TrueGeometry, check_object_index


@param_tree
@dataclass(frozen=True)
class FusionConfig:
    """Fixed sizes and resolutions of the fused representation (a parameter pytree: sizes, occ_res
    and swept_spacing static, cloud_res and travel traced).

    cloud_capacity: slots of the cumulative contact cloud; cloud_res: its voxel side (m).
    occ_size, occ_res: occupancy grid cells per axis and cell side (m).
    swept_spacing: spacing of the points that fill a link box when marking free space (m).
    travel: maximum approach distance of the wrist (m).
    approach_free: also mark free the volume the open hand (palm and every link) swept along its
      approach, up to ``approach_backoff`` short of the first contact (§4.1.2: the hand's whole
      path is free), not only the finger links' closing sweep (static; off by default, so that
      the recorded results stay those of the code that wrote them). With it the approach also
      keeps every face of those boxes out of the object (at 5 mm spacing,
      :func:`~.contact.open_hand_surface_probes`): the default probes leave the boxes' sides
      unchecked, and an open hand measured without them was found to pass up to 2 cm into a
      sphere, whose cells would then be marked free.
    approach_backoff: how far short of the contact pose the approach's free volume ends (m).
    free_clearance: keep each free cell's clearance in the grid (its certified distance to
      anything not swept, :class:`~.fusion.Occupancy`), and make it eq. 9's threshold of each
      free-space point: min(d_thresh, clearance) (static; off: the paper's d_thresh for every
      point). A free point nearer the unswept space than d_thresh can lie that near the true
      surface, and eq. 9 would then charge the truth for it; with its clearance it says only what
      the sweeps prove: no surface within that distance.
    grasp_ids: keep each cloud slot's grasp (static; :class:`~.fusion.ContactCloud`), for Batch
      RANSAC's triplets within one grasp (``ransac.triplets_within_grasp``) and BRICPPF's wrist
      correction (``wrist_correction``); a run with either turns it on.
    """

    cloud_capacity: int = 4096
    cloud_res: float = 0.003
    occ_size: int = 64
    occ_res: float = static_field(0.01)        # static: with res_free, sets the free-space cubes
    swept_spacing: float = static_field(0.006)  # static: sets the number of box samples
    travel: float = 0.45
    approach_free: bool = static_field(False)
    approach_backoff: float = 0.01
    free_clearance: bool = static_field(False)
    grasp_ids: bool = static_field(False)


class Fused(NamedTuple):
    """Everything known after some grasps: the contact cloud and the occupancy grid."""

    cloud: ContactCloud
    occ: Occupancy


class Measurement(NamedTuple):
    """One grasp as the robot measured it (world frame, believed wrist pose).

    points: (6·n, 3) contact points (eq. 3); valid: (6·n,) sensels that reported contact.
    T_eef: (4, 4) believed wrist pose at contact; touched: () whether the approach met the object.
    grasp: the physical :class:`Grasp` (true frames), for diagnostics and pictures.
    signal: (6, n) tactile images.
    approach_axis: (3,) the approach's direction as measured (world); approach_length: () how
      far the open hand moved along it to ``T_eef`` (the approach ended where the closing began).
    """

    points: jax.Array
    valid: jax.Array
    T_eef: jax.Array
    touched: jax.Array
    grasp: Grasp
    signal: jax.Array
    approach_axis: jax.Array
    approach_length: jax.Array


def init_fused(centre: jax.Array, config: FusionConfig = FusionConfig()) -> Fused:
    """Empty fusion state with the occupancy grid centred at ``centre`` (world)."""
    return Fused(empty_cloud(config.cloud_capacity, config.grasp_ids),
                 empty_occupancy(centre, config.occ_size, config.occ_res, config.free_clearance))


def measure(key: jax.Array, gripper: Gripper, geom: TrueGeometry, profile: SensorProfile,
            obj: jax.Array, T_world_obj: jax.Array, plan,
            config: FusionConfig = FusionConfig()) -> Measurement:
    """One grasp from a commanded start: approach, close, read, contacts (eq. 1-3).

    Args:
      plan: a :class:`~tactile_jax.exploration.GraspPlan` (start pose, approach axis in the
        wrist frame, travel), or a (4, 4) commanded wrist pose that approaches palm first along
        its z axis for ``config.travel``.

    A concrete ``obj`` outside the geometry's objects, or a ``T_world_obj`` that is not rigid
    and finite, is refused (IndexError / ValueError). A traced ``obj`` (inside jit or vmap)
    outside them gives a measurement of nothing: no valid contact and ``touched`` False, so a
    run on it answers "no object" (−1) instead of sensing the object a gather would clamp it
    to. A traced pose is the caller's to check. A grasp whose hand ends partly inside the object
    (a sensel's base deeper than half the foam) is likewise a measurement of nothing.
    """
    check_object_index(obj, geom.sdf.shape[0])
    check_pose(T_world_obj, "T_world_obj")
    if hasattr(plan, "axis_eef"):
        T_cmd_eef, axis_eef, travel = plan.T_eef, plan.axis_eef, plan.travel
    else:
        T_cmd_eef, axis_eef, travel = plan, None, config.travel
    k_eef_r, k_eef_t, k_read, k_model = jax.random.split(key, 4)
    delta = se3_exp_unit_axis(profile.eef_sigma_rot * jax.random.normal(k_eef_r, (3,)),
                     profile.eef_sigma_pos * jax.random.normal(k_eef_t, (3,)))
    T_start = T_cmd_eef @ delta
    # the approach's free volume (approach_free) needs a hand that stops before any of its boxes
    # enters the object: probe every face of them
    probes = open_hand_surface_probes(gripper) if config.approach_free else None
    T_true, touched = approach(gripper, geom, obj, T_world_obj, T_start, travel, axis_eef=axis_eef,
                               box_probes=probes)
    # no sensel may end beyond the signal peak of Fig. 5: eq. 1 would misread it
    g = close_fingers(gripper, geom, obj, T_world_obj, T_true, profile.stop_compression,
                      max_compression=jnp.minimum(2.0 * profile.stop_compression, profile.peak_frac * gripper.pad.foam))
    T_meas = T_true @ jnp.linalg.inv(delta)
    # pad frames as the robot computes them: believed wrist pose and measured joint angles
    to_meas = T_meas @ jnp.linalg.inv(T_true)
    R_meas = jnp.einsum("ij,ljk->lik", to_meas[:3, :3], g.pad_R)
    t_meas = g.pad_t @ to_meas[:3, :3].T + to_meas[:3, 3]
    e = read_pads(k_read, g.compression, profile, gripper.pad.foam)
    p_pad, valid = contact_points_pad(k_model, e, jnp.asarray(gripper.pad.sensel_xy(), jnp.float32),
                                      profile, gripper.pad.foam)
    pts = contact_points_world(p_pad, R_meas, t_meas)
    swept_R = jnp.einsum("ij,sljk->slik", to_meas[:3, :3], g.swept_R)
    swept_t = g.swept_t @ to_meas[:3, :3].T + to_meas[:3, 3]
    g = g._replace(swept_R=swept_R, swept_t=swept_t)       # swept volume as measured
    # A hand that passes through the object (a link, or a pad's back, inside it: the planner's
    # and the approach's probes are sparse along the links) reads sensels as fully compressed
    # from inside, and their contacts lie millimetres to centimetres off the surface (measured:
    # experiments/results/open_mesh_contacts.md). No robot makes such a grasp: it gives no
    # contact and no free space, and steer_until_contact tries another plan.
    through = jnp.any(sensels_inside(gripper, geom, obj, T_world_obj, g.pad_R, g.pad_t))
    g = g._replace(swept_mask=g.swept_mask & ~through)
    # a traced index past the objects: a gather would have read the last object; sense nothing
    sensed = (obj >= 0) & (obj < geom.sdf.shape[0]) & ~through
    moved = T_true[:3, 3] - T_start[:3, 3]
    length = jnp.sqrt(jnp.sum(moved * moved))
    axis_meas = to_meas[:3, :3] @ (moved / jnp.maximum(length, 1e-9))
    return Measurement(pts.reshape(-1, 3), valid.reshape(-1) & sensed, T_meas, touched & sensed, g, e,
                       axis_meas, jnp.where(sensed, length, 0.0))


def fuse(fused: Fused, m: Measurement, gripper: Gripper, config: FusionConfig = FusionConfig()) -> Fused:
    """Add one measurement: contacts into the cloud and the grid, swept links as free space."""
    cloud = add_points(fused.cloud, m.points, m.valid, config.cloud_res)
    half = gripper.link_half_size[0]
    samples = jnp.asarray(box_samples(half, config.swept_spacing), jnp.float32)
    occ = mark_swept_links(fused.occ, m.grasp.swept_R, m.grasp.swept_t, m.grasp.swept_mask, samples,
                           jnp.asarray(half, jnp.float32))
    if config.approach_free:
        occ = mark_approach(occ, m, gripper, config.approach_backoff)
    occ = mark(occ, m.points, m.valid, OCCUPIED)
    return Fused(cloud, occ)


def mark_approach(occ: Occupancy, m: Measurement, gripper: Gripper, backoff) -> Occupancy:
    """Mark free the volume the open hand swept along its approach (as measured): the palm (the
    square inscribed in its disc) and the six link boxes at the open configuration, from the
    start of the approach to ``backoff`` short of where it ended (:func:`~.fusion.mark_swept_prisms`)."""
    R_eef, t_eef, half = open_hand_boxes(gripper)                                  # (7, ...)
    R_w = jnp.einsum("ij,bjk->bik", m.T_eef[:3, :3], R_eef)
    back = m.approach_axis * backoff
    t_w = t_eef @ m.T_eef[:3, :3].T + m.T_eef[:3, 3] - back                     # backed off the contact
    # the path is free whether or not it ended on the object (a miss travelled its whole length)
    return mark_swept_prisms(occ, R_w, t_w, half, -m.approach_axis, m.approach_length - backoff,
                             jnp.array(True))
