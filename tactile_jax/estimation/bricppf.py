"""BRICPPF (Algorithm 1, §4.4): the ICP-augmented particle filter with Batch RANSAC resampling.

State. A particle is a hypothesis ``(obj, T_world_obj)``: an object id of the database and the
object's pose in the world (robot base) frame. The paper writes the state as the sensor pose in
the object frame, T_S^O; with the sensor pose T_S^R known from the arm's kinematics the two carry
the same information (T_O^R = T_S^R (T_S^O)⁻¹), and the object pose is what the user wants.

One step (``step``), for every particle at once (vmapped inside):

1. motion update (line 4): T ← T · exp(δ), δ ~ N(0, σ) with σ = 1 cm per axis and 5° per axis;
2. ICP (line 5) against the particle's object, with a limit on the total pose change;
3. measurement update (line 6): log w = log p_cont (eq. 8) + log p_free (eq. 10) (eq. 7);
4. resampling: Ψ·n_p particles *without replacement* with probability ∝ w (lines 8-10; the
   Gumbel-top-k trick, which draws exactly that way), and (1 − Ψ)·n_p with replacement from the
   Batch RANSAC hypotheses ∝ their weights (lines 11-14); then uniform weights (lines 15-16).
   Both draws use adaptively tempered weights w^β (``ess_frac``; see :func:`temper`). With
   ``transfer_top`` the pool of lines 11-14 also holds the best particles' poses lent to their
   objects' shape neighbours (:func:`transfer_candidates`; off by default);
5. the recognised object and pose: the particle of maximum eq. 6 × eq. 10 weight (§4.4.4).

Clouds are subsampled to fixed sizes (``eval_contacts`` random valid contact points; all free
points) for ICP and scoring, so a step's cost does not grow with the cloud.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from ..config import check_number, param_tree, static_field
from ..geometry.clouds import masked_cloud, per_point
from .batch_ransac import RansacParams, batch_ransac, random_valid_order
from .icp import icp
from .likelihood import log_contact_likelihood, log_free_likelihood, wrist_corrected, wrist_kappa
from ..geometry.se3 import make_pose, so3_exp


@param_tree
@dataclass(frozen=True)
class BRICPPFParams:
    """Parameters (paper defaults, §6.1.5): a pytree whose real values are traced under jit;
    n_particles, Ψ, res_free, icp_iter, eval_contacts and Batch RANSAC's counts are static.

    n_particles: n_p (100); psi: Ψ (0.8); lam: λ of eq. 10 (0.02); res_free: 4 cm, d_thresh is
    res_free / 2; d_outlier: eq. 5 (20 cm); sigma_pos, sigma_rot: motion noise per axis (1 cm,
    5°). ransac: Batch RANSAC inside the filter (N·R = 15 · 200 = 3000 samples), its feature
    pruning by a quota per object (``prune_per_object``, an addition to the paper: underwater it
    lifted Fig. 15 from 0.20 to 0.73 at step 10 at medium scale, experiments/results/diagnosis.md;
    ``RansacParams(prune_per_object=False)`` is the paper's exact top-W), and its registrations
    all geometric (``geometric_registrations=-1``, an addition to the paper: one triplet point
    from its pruned rows, the other two from that object by distance alone; at paper scale it
    lifted Fig. 18 from 0.88 to 0.93 at step 3 and Fig. 17 from 0.87 to 1.00 at step 5;
    ``geometric_registrations=0`` is the paper's registration).
    icp_iter, icp_max_translation, icp_max_rotation: ICP per particle (§4.4.4 "Role of ICP").
    eval_contacts: contact points used for ICP and scoring.
    icp_contacts: ICP (line 5) fits only the first this many of them (static; at most
      ``eval_contacts``; 0: all ``eval_contacts``, the paper's ICP on the whole subset; the
      default 128 departs from it). They are a random subset of the evaluation contacts (the
      valid ones come first, in random order), and the particle is still weighed on all
      ``eval_contacts``: six degrees of freedom inside ICP's 3 cm / 15° limit are fixed by far
      fewer points than the weighing needs to tell objects apart, and ICP's correspondences are
      most of a particle's cost. Measured (issue 25, ``experiments/results/icp_contacts/``): on an
      H200 the particle stage 0.44 → 0.17 ms per run-step; at paper scale (3 objects × 20 runs
      × 20 steps, the same keys) Fig. 17 gives the same answer in all 1,200 run-steps, Fig. 15
      (underwater) 954 against 940 correct of 1,200, 0.9 first at step 9 against 8, within
      the intervals.
    ess_frac: adaptive tempering of the resampling weights (an addition to the paper; 0 turns it
      off). With d_outlier = 20 cm, eq. 5-8 give log weights that differ by 1e-4 between a fit
      of 0.5 mm and one of 3 mm, so drawing ∝ w is nearly uniform: the best Batch RANSAC
      hypothesis is one of thousands and is rarely drawn, and good particles are dropped as often
      as bad ones. Both draws (lines 8-10 and 12-14) therefore use w^β, with the smallest β ≥ 1
      at which the effective sample size falls to ``ess_frac`` × the number of draws. β = 1
      (the paper) wherever the weights are already that peaked.
    free_inside: a free-space point inside the hypothesis's object pays eq. 9's full penalty, as
      if on its surface (static; off: the paper's eq. 9, which reads an unsigned distance and so
      charges nothing for a free point deep inside a wrong object;
      :mod:`~tactile_jax.estimation.likelihood`).
    inside_margin: how deep inside (m) a free point must lie to pay in full (with
      ``free_inside``): more than the EEF error, by which the measured free space can reach into
      the true object.
    wrist_correction: before a particle is weighed, each grasp's contacts are shifted by that
      grasp's MAP wrist offset on the hypothesis, with its Gaussian prior's cost added
      (:func:`~tactile_jax.estimation.likelihood.wrist_corrected`; static; an addition to the
      paper, off by default; it needs the cloud's grasp ids, which a run keeps for it).
      wrist_sigma: the prior's σ per axis (m; the Orion7P's 5 mm); point_sigma: the contacts'
      own noise (m; 1.3 mm, the fit of the true object without wrist error underwater).
      Measured on ``underwater6`` (60 runs on a CPU, 2026-12-22,
      ``experiments/results/underwater6_wrist/``): 0.55 against 0.38 at step 2, 0.82 at step 5
      as without it (the sphere gains, the cuboid loses: a shift along a face's normal suits a
      box of another size). With ``rescore_top`` it adds what that leaves: at paper scale on an
      H100 (60 runs, 2026-12-22) 0.92 at step 5 against 0.85 with ``rescore_top`` alone, the
      sphere's model failures 0.25 → 0.00. Off by default, on in ``experiment=underwater6``
      (conf/experiment/underwater6.yaml): it needs several pads per grasp, since one pad's patch
      slides along its own surface at no cost but the prior's.
    rescore_top: M (static; 64; 0: the paper). Lines 11-14 draw the (1 − Ψ)·n_p new particles
      from Batch RANSAC by its own weight, eq. 6 over the contacts alone. With M > 0 the M best
      hypotheses by eq. 6 are weighed as particles are (eq. 6 × eq. 10, the step's free space
      included) and the new particles are drawn from those M by that weight (an addition to the
      paper). Underwater with six pads and the arm's wrist error, the true nut ranks at the top
      by eq. 6 × eq. 10 but 21st-37th by eq. 6 (median over runs; ``diagnose_search.py``), so
      the 20 draws from 3,000 hypotheses leave it out in a fifth to a third of the runs. M = 64
      there (60 runs on a CPU, 2026-12-22, ``experiments/results/underwater6_wrist/``): 0.92 at
      step 5 against 0.82, search failures 0.12 → 0.02, the same cost per step. At paper scale
      on an H100 (2026-12-22, ``experiments/results/paper_scale.md``): ``underwater6`` 0.85
      against 0.77 at step 5 and 1.00 against 0.93 at step 10; Figs. 15-18 within their
      intervals of M = 0 at every step (Fig. 18 0.93 at step 3 with either, Fig. 17 1.00 at step
      5, Fig. 16 0.95 at step 5, Fig. 15 0.98 against 0.97 at step 20), at the same cost per
      run-step. Default 64; 0 restores the paper's draw.
    wrist_icp: with ``wrist_correction``, ICP fits each grasp's offset too, jointly with the
      pose under the same prior (:func:`~tactile_jax.estimation.icp.icp`'s ``grasp``; static,
      off): the pose is then not pulled by patches that the weighing shifts anyway. On the same
      60 ``underwater6`` runs: 0.87 at step 5 (0.82 without), within the interval, at 1.5× the
      cost per step on the 2-core CPU (1.39 against 0.88 s per run-step); at paper scale with
      ``rescore_top`` (H100, 2026-12-22) 0.93 against 0.92 without it, so it stays off.
    contact_surfel: the particle weight's eq. 5 reads the distance to the *surface* the stored
      points sample, each point a disk of ``surfel_radius`` (m, traced) in its tangent plane
      (:func:`~tactile_jax.geometry.field_surfel_distance`; static, off: the paper's distance to
      the points, through the field). The field puts points of the true surface 0.96-2.42 mm
      from it (median 1.29 mm over paper45, as much as ``point_sigma``, and different per
      object); the disks 0.1-0.4 mm. It applies where particles and the rescored hypotheses are
      weighed (eq. 6 × eq. 10), not to Batch RANSAC's own eq. 6. Measured on Figs. 15 (two
      seeds) and 17 (3 objects × 8 runs × 10 steps each, the same keys; 2-core CPU, 2026-12-24,
      ``experiments/results/surfel.md``): 516 against 497 correct run-steps of 720, at the same
      cost per run-step; on Fig. 15 over four seeds (96 runs) 24 against 5 right after the
      first grasp, where one patch fits the truth and a stand-in within the floor, and the
      same from step 3 on. Off until a paper-scale run on a GPU says more.
    transfer_top: J (static; 0, the default: off, the paper). An addition to the paper for
      databases of related objects: each step the best particle of each of the J best objects
      the particles hold lends its pose to that object's ``transfer_k`` shape neighbours
      (``db.neighbours``, :meth:`~tactile_jax.objects.ObjectDatabase.with_neighbours`, which
      :func:`~tactile_jax.run_experiment` computes): the pose is polished by ICP on each
      neighbour, weighed as a particle, and the J · K candidates join the pool the new particles
      are drawn from beside Batch RANSAC's ``rescore_top`` best (lines 11-14). At 1,000 objects
      two-thirds of the wrong answers at step 10 are a proportion variant of the true object
      (H100, 2026-12-25, ``experiments/results/scale.md``): a search failure whose pose is nearly
      right but whose object is the sibling, which Batch RANSAC must otherwise find afresh
      among 1.6 M feature rows. It needs ``rescore_top`` > 0 (the pool is then weighed as
      particles are) and comparable object frames (a catalog's variants share the bounding-box
      centre as origin); between unrelated meshes it only costs J · K more particles per step.
    transfer_k: K (static; 8): neighbours tried per lending particle (on the CPU protocol at 999
      objects J = 4, K = 8 lifted top-1 at step 10 from 0.75 to 0.97 over 36 runs;
      experiments/results/scale.md).
    """

    n_particles: int = 100
    psi: float = static_field(0.8)             # static: Ψ·n_p is a count
    lam: float = 0.02
    res_free: float = static_field(0.04)       # static: the free-space cube count
    d_outlier: float = 0.2
    sigma_pos: float = 0.01
    sigma_rot: float = float(np.radians(5.0))
    ransac: RansacParams = field(default_factory=lambda: RansacParams(prune_per_object=True,
                                                                      geometric_registrations=-1))
    icp_iter: int = 10
    icp_max_translation: float = 0.03
    icp_max_rotation: float = float(np.radians(15.0))
    eval_contacts: int = 512
    icp_contacts: int = 128
    ess_frac: float = 0.5
    free_inside: bool = static_field(False)
    inside_margin: float = 0.01
    wrist_correction: bool = static_field(False)
    wrist_icp: bool = static_field(False)
    rescore_top: int = static_field(64)
    wrist_sigma: float = 0.005
    point_sigma: float = 0.0013
    contact_surfel: bool = static_field(False)
    surfel_radius: float = 0.001
    transfer_top: int = static_field(0)
    transfer_k: int = static_field(8)

    @property
    def d_thresh(self) -> float:
        return self.res_free / 2

    @property
    def n_keep(self) -> int:
        """Ψ·n_p, rounded: the particles kept from the posterior."""
        return int(round(self.psi * self.n_particles))

    def __post_init__(self):
        if not 0.0 <= self.psi <= 1.0:
            raise ValueError(f"estimator.psi: Ψ must lie in [0, 1], got {self.psi}")
        if not 0.0 <= self.ess_frac <= 1.0:
            raise ValueError(f"estimator.ess_frac: must lie in [0, 1], got {self.ess_frac}")
        if self.n_particles < 1:
            raise ValueError(f"estimator.n_particles: need at least one particle, got {self.n_particles}")
        check_number("estimator.lam", self.lam, lo=0, why="λ weighs free-space violations, eq. 7")
        check_number("estimator.res_free", self.res_free, lo=0, lo_open=True, why="the free-space cube size")
        check_number("estimator.d_outlier", self.d_outlier, lo=0, lo_open=True,
                     why="eq. 5 divides by it: 0 makes every distance an outlier")
        for name in ("sigma_pos", "sigma_rot", "icp_max_translation", "icp_max_rotation", "inside_margin",
                     "wrist_sigma", "point_sigma", "surfel_radius"):
            check_number(f"estimator.{name}", getattr(self, name), lo=0)
        check_number("estimator.icp_iter", self.icp_iter, lo=0)
        check_number("estimator.rescore_top", self.rescore_top, lo=0)
        check_number("estimator.transfer_top", self.transfer_top, lo=0)
        check_number("estimator.transfer_k", self.transfer_k, lo=1, why="neighbour objects per lending particle")
        if self.transfer_top and not self.rescore_top:
            raise ValueError("estimator.transfer_top: its candidates join the pool of rescored hypotheses, "
                             "weighed as particles; set estimator.rescore_top > 0 as well (or transfer_top=0)")
        if self.wrist_icp and not self.wrist_correction:
            raise ValueError("estimator.wrist_icp: fits the wrist offsets of wrist_correction in ICP; "
                             "set estimator.wrist_correction=true too, or wrist_icp=false")
        check_number("estimator.eval_contacts", self.eval_contacts, lo=1,
                     why="0 contact points score every pose perfectly")
        check_number("estimator.icp_contacts", self.icp_contacts, lo=0,
                     why="a count of contact points; 0: all eval_contacts")
        if self.icp_contacts > self.eval_contacts:
            raise ValueError(f"estimator.icp_contacts: ICP fits a subset of the {self.eval_contacts} evaluation "
                             f"contacts, not {self.icp_contacts}; set at most eval_contacts, or 0 for all")


class ParticleState(NamedTuple):
    """obj: (n_p,) int32; T_world_obj: (n_p, 4, 4); log_w: (n_p,) normalised log weights;
    score: (n_p,) log of eq. 6 × eq. 10 of each particle (for the maximum-weight answer)."""

    obj: jax.Array
    T_world_obj: jax.Array
    log_w: jax.Array
    score: jax.Array


class Observation(NamedTuple):
    """The fused measurements at a step (world frame): the cumulative contact cloud and PC_free.
    ``free`` is None for a weight function that uses no free space (:func:`contact_weight`).
    ``free_clearance``: optionally, each free point's certified distance to anything not known to
    be free (:func:`~tactile_jax.sensing.fusion.clearance_at`); eq. 9's threshold of that point
    is then min(d_thresh, clearance). ``contact_grasp``: optionally each contact's grasp
    (:class:`~tactile_jax.sensing.fusion.ContactCloud`), for ``ransac.triplets_within_grasp`` and
    ``wrist_correction``."""

    contacts: jax.Array
    contact_mask: jax.Array
    free: jax.Array | None = None
    free_mask: jax.Array | None = None
    free_clearance: jax.Array | None = None
    contact_grasp: jax.Array | None = None


class StepInfo(NamedTuple):
    """obj: () recognised object; T_world_obj: (4, 4) its pose; score: () its log weight;
    ess: () effective sample size before resampling; icp_iterations: () mean ICP iterations."""

    obj: jax.Array
    T_world_obj: jax.Array
    score: jax.Array
    ess: jax.Array
    icp_iterations: jax.Array


class StepKeys(NamedTuple):
    """The sub-keys one :func:`step` draws from its key: the motion noise, the evaluation
    contacts, the kept particles, Batch RANSAC (lines 11-14) and the RANSAC draws. A diagnosis
    that replays a step's Batch RANSAC takes ``step_keys(key).ransac``."""

    motion: jax.Array
    subset: jax.Array
    keep: jax.Array
    ransac: jax.Array
    draw: jax.Array


def step_keys(key: jax.Array) -> StepKeys:
    """:class:`StepKeys` of a step's key."""
    return StepKeys(*jax.random.split(key, 5))


def evaluation_contacts(key: jax.Array, obs: Observation, params, grasp_ids: bool = False) -> tuple:
    """The ``params.eval_contacts`` random valid contacts a step scores with (pc (E, 3), mc (E,)),
    and their grasp ids gc (E,) where ``params.wrist_correction`` reads them, or ``grasp_ids``
    (static) asks for them, and the cloud keeps them (else None)."""
    order = random_valid_order(key, obs.contact_mask, params.eval_contacts)
    want = params.wrist_correction or grasp_ids
    gc = obs.contact_grasp[order] if want and obs.contact_grasp is not None else None
    return obs.contacts[order], obs.contact_mask[order], gc


def contact_free_weight(db, params, obj, T, pc, mc, obs: Observation, gc=None) -> jax.Array:
    """The particle weight of Algorithm 1: log of eq. 6 × eq. 10, the contact likelihood of the
    step's evaluation contacts ``pc``/``mc`` and the free-space likelihood of ``obs.free``.
    With ``params.wrist_correction`` the contacts are first shifted per grasp (``gc``: their
    grasp ids) and the shifts' prior cost is added."""
    d_thresh = params.d_thresh if obs.free_clearance is None else jnp.minimum(params.d_thresh, obs.free_clearance)
    prior = 0.0
    if params.wrist_correction:
        if gc is None:
            raise ValueError("estimator.wrist_correction: the contacts carry no grasp ids; build the cloud "
                             "with empty_cloud(C, grasp_ids=True) (fusion.grasp_ids=true)")
        pc, cost = wrist_corrected(db.field, db.fine_points, db.fine_normals, obj, T, pc, mc, gc,
                                   params.point_sigma, params.wrist_sigma)
        prior = -cost / params.d_outlier ** 2
    surfel = (db.fine_points, db.fine_normals, params.surfel_radius) if params.contact_surfel else None
    return (prior + log_contact_likelihood(db.field, obj, T, pc, mc, params.d_outlier, surfel)
            + log_free_likelihood(db.field, obj, T, obs.free, obs.free_mask, d_thresh, params.lam,
                                  (db.fine_points, db.fine_normals, params.inside_margin) if params.free_inside else None))


def contact_weight(db, params, obj, T, pc, mc, obs: Observation, gc=None) -> jax.Array:
    """A weight of contacts alone (log of eq. 6): recognition by parts weighs a region against a
    part, and the free space of the whole hand says nothing about one part (a part's database
    entry has no surface where the rest of its object is)."""
    return log_contact_likelihood(db.field, obj, T, pc, mc, params.d_outlier)


def temper(log_w: jax.Array, n_draws: int, ess_frac: float, n_bisect: int = 40) -> jax.Array:
    """β · log_w with the smallest β ≥ 1 at which ESS(w^β) ≤ ``ess_frac`` · n_draws (bisection
    on log β up to β = 1e12); unchanged where ESS(w) is already below it or ``ess_frac`` is 0.
    −inf entries stay −inf. (n,) → (n,). ``ess_frac`` may be traced (0 is then a select, not
    a branch, so one program serves tempering on and off)."""
    ok = jnp.isfinite(log_w)
    x = jnp.where(ok, log_w - jnp.max(jnp.where(ok, log_w, -jnp.inf)), 0.0)     # ≤ 0, finite
    target = ess_frac * n_draws

    def ess(log_beta):
        a = jnp.where(ok, jnp.exp(log_beta) * x, -jnp.inf)
        w = jnp.exp(a - jax.nn.logsumexp(a))
        return 1.0 / jnp.maximum(jnp.sum(w * w), 1e-30)

    def body(_, lohi):
        lo, hi = lohi
        mid = 0.5 * (lo + hi)
        above = ess(mid) > target
        return jnp.where(above, mid, lo), jnp.where(above, hi, mid)

    lo, hi = jax.lax.fori_loop(0, n_bisect, body, (jnp.float32(0.0), jnp.float32(np.log(1e12))))
    log_beta = jnp.where(ess(0.0) > target, hi, 0.0)
    return jnp.where(ess_frac > 0.0, jnp.where(ok, jnp.exp(log_beta) * x, -jnp.inf), log_w)


def answer(state: ParticleState):
    """The maximum-weight particle; obj = −1 and the identity when every particle is dead."""
    i = jnp.argmax(state.score)
    ok = jnp.isfinite(state.score[i])
    return (jnp.where(ok, state.obj[i], -1), jnp.where(ok, state.T_world_obj[i], jnp.eye(4)),
            state.score[i])


def _uniform_log_w(n: int) -> jax.Array:
    """(n,) log weights 1/n, float32 and not weakly typed (a weakly typed leaf from a Python scalar
    would not match a stepped state, and a jitted step would compile a second time for it)."""
    return jnp.full(n, -jnp.log(jnp.float32(n)))


def dead_state(n_particles: int) -> ParticleState:
    """n_p particles with no hypothesis (weight −inf): the state before any measurement."""
    n = n_particles
    return ParticleState(jnp.full(n, -1, jnp.int32), jnp.tile(jnp.eye(4, dtype=jnp.float32), (n, 1, 1)),
                         _uniform_log_w(n), jnp.full(n, -jnp.inf, jnp.float32))


def init(key: jax.Array, db, obs: Observation, params: BRICPPFParams = BRICPPFParams()) -> ParticleState:
    """X_0 (line 1) from Batch RANSAC on the first clouds: one :func:`step` from :func:`dead_state`
    (every particle is replaced: Ψ·n_p by the best hypotheses, the rest drawn ∝ their weights)."""
    return step(key, dead_state(params.n_particles), obs, db, params)[0]


def step(key: jax.Array, state: ParticleState, obs: Observation, db,
         params: BRICPPFParams = BRICPPFParams()) -> tuple[ParticleState, StepInfo]:
    """One BRICPPF step (Algorithm 1) with the clouds of the current exploration step."""
    new, info, _ = step_with_hypotheses(key, state, obs, db, params)
    return new, info


def polish(db, params: BRICPPFParams, obj: jax.Array, T_world_obj: jax.Array, pc: jax.Array, mc: jax.Array,
           gc: jax.Array | None):
    """A particle's ICP (line 5, §4.4.4 "Role of ICP") on the evaluation contacts (pc, mc), which
    also fits each grasp's wrist offset with ``params.wrist_icp`` (``gc``: their grasp ids).
    The diagnosis polishes the truth with it, so truth and particles are refined alike.
    Returns (T_world_obj (4, 4), :class:`~tactile_jax.estimation.icp.ICPInfo`)."""
    if params.icp_contacts:                       # a random subset: the valid contacts come first
        k = params.icp_contacts
        pc, mc, gc = pc[:k], mc[:k], (None if gc is None else gc[:k])
    wrist = (dict(grasp=gc, kappa=wrist_kappa(params.point_sigma, params.wrist_sigma))
             if params.wrist_icp and gc is not None else {})
    return icp(db.field, db.fine_points, obj, T_world_obj, pc, mc, db.fine_normals,
               max_iter=params.icp_iter, max_translation=params.icp_max_translation,
               max_rotation=params.icp_max_rotation, **wrist)


def transfer_candidates(db, params: BRICPPFParams, obj: jax.Array, T_world_obj: jax.Array, score: jax.Array,
                        pc: jax.Array, mc: jax.Array, obs: Observation, gc, weight_fn=None):
    """The ``transfer_top`` candidates of a step (see :class:`BRICPPFParams`): from the weighed
    particles (obj (n,), T_world_obj (n, 4, 4), score (n,), −inf where dead), the best particle
    of each of the J best objects; each lends its pose to its object's K neighbours
    (``db.neighbours``), polished by ICP on the neighbour and weighed by ``weight_fn``
    (:func:`contact_free_weight` by default). An object marked unknown, a missing neighbour (−1)
    or a dead lender gives −inf. Returns obj (J·K,) int32, T_world_obj (J·K, 4, 4), score (J·K,)."""
    if db.neighbours is None:
        raise ValueError("estimator.transfer_top: the database has no neighbour table; use "
                         f"db.with_neighbours({params.transfer_k}) (run_experiment does it)")
    if db.neighbours.shape[1] < params.transfer_k:
        raise ValueError(f"estimator.transfer_k: {params.transfer_k} neighbours asked for, the database's table has "
                         f"{db.neighbours.shape[1]}; use db.with_neighbours({params.transfer_k})")
    weight_fn = contact_free_weight if weight_fn is None else weight_fn
    n_obj, n, K = db.coarse_mask.shape[0], obj.shape[0], params.transfer_k
    J = min(params.transfer_top, n_obj)
    o = jnp.maximum(obj, 0)
    best = jnp.full(n_obj, -jnp.inf, score.dtype).at[o].max(score)            # (O,) each object's best
    is_best = jnp.isfinite(score) & (score == best[o])
    lender = jnp.full(n_obj, -1, jnp.int32).at[o].max(jnp.where(is_best, jnp.arange(n, dtype=jnp.int32), -1))
    top_s, top_o = jax.lax.top_k(best, J)                                       # (J,)
    src = lender[top_o]
    ok = jnp.isfinite(top_s) & (src >= 0)
    nb = db.neighbours[top_o, :K]                                               # (J, K)
    c_obj = nb.reshape(-1)
    c_ok = jnp.repeat(ok, K) & (c_obj >= 0) & db.known[jnp.maximum(c_obj, 0)]
    c_obj = jnp.maximum(c_obj, 0).astype(jnp.int32)
    T0 = jnp.repeat(T_world_obj[jnp.maximum(src, 0)], K, axis=0)               # (J·K, 4, 4)

    def one(o_, T_):
        T_icp, _ = polish(db, params, o_, T_, pc, mc, gc)
        return T_icp, weight_fn(db, params, o_, T_icp, pc, mc, obs, gc)

    T_c, s_c = jax.vmap(one)(c_obj, T0)
    good = c_ok & jnp.isfinite(s_c) & jnp.all(jnp.isfinite(T_c), axis=(1, 2))
    return c_obj, jnp.where(good[:, None, None], T_c, T0), jnp.where(good, s_c, -jnp.inf)


def step_with_hypotheses(key: jax.Array, state: ParticleState, obs: Observation, db,
                         params: BRICPPFParams = BRICPPFParams(), weight_fn=contact_free_weight):
    """:func:`step`, also returning the step's Batch RANSAC hypotheses (lines 11-14), all N·R of
    them with their weights: (state, info, Hypotheses). Recognition by parts keeps each part's
    best pose from them (:mod:`.part_recognition`).

    ``weight_fn(db, params, obj, T_world_obj, pc, mc, obs, gc)``: a particle's log weight (lines 6-7;
    ``gc``: the evaluation contacts' grasp ids, None unless ``params.wrist_correction``);
    :func:`contact_free_weight` (Algorithm 1) by default, :func:`contact_weight` for parts.
    """
    free, clear = (None, None), None
    if obs.free is not None:
        free = masked_cloud(obs.free, obs.free_mask, "Observation.free")
        clear = per_point(obs.free_clearance, obs.free.shape[0], free[0].shape[0], 0.0, "Observation.free_clearance")
    contacts, contact_mask = masked_cloud(obs.contacts, obs.contact_mask, "Observation.contacts")
    grasp = per_point(obs.contact_grasp, obs.contacts.shape[0], contacts.shape[0], -1, "Observation.contact_grasp")
    obs = Observation(contacts, contact_mask, *free, clear, grasp)
    n, n_keep = params.n_particles, params.n_keep
    k_motion, k_sub, k_keep, k_ransac, k_draw = step_keys(key)
    pc, mc, gc = evaluation_contacts(k_sub, obs, params)

    # lines 3-7: motion update, ICP, measurement update, for every particle
    def particle(k, obj, T):
        k_r, k_t = jax.random.split(k)
        delta = make_pose(so3_exp(params.sigma_rot * jax.random.normal(k_r, (3,))),
                          params.sigma_pos * jax.random.normal(k_t, (3,)))
        T_bar = T @ delta
        T_icp, info = polish(db, params, obj, T_bar, pc, mc, gc)
        return T_icp, weight_fn(db, params, obj, T_icp, pc, mc, obs, gc), info.iterations

    # dead particles (obj −1) are carried through on object 0 and masked below
    T_new, score, iters = jax.vmap(particle)(jax.random.split(k_motion, n), jnp.maximum(state.obj, 0),
                                             state.T_world_obj)
    alive = jnp.isfinite(state.score) & jnp.isfinite(score) & jnp.all(jnp.isfinite(T_new), axis=(1, 2))
    score = jnp.where(alive, score, -jnp.inf)                            # dead particles stay dead
    T_new = jnp.where(alive[:, None, None], T_new, state.T_world_obj)
    lse = jax.nn.logsumexp(score)
    log_w = jnp.where(jnp.isfinite(lse), score - lse, -jnp.log(n))      # all dead: uniform, no NaN
    w = jnp.exp(log_w)
    ess = 1.0 / jnp.maximum(jnp.sum(w * w), 1e-30)

    # lines 8-10: Ψ·n_p without replacement ∝ w (Gumbel-top-k)
    g = jax.random.gumbel(k_keep, (n,))
    _, keep = jax.lax.top_k(temper(log_w, n_keep, params.ess_frac) + g, n_keep)
    obj_k, T_k, s_k = state.obj[keep], T_new[keep], score[keep]

    # lines 11-14: (1 − Ψ)·n_p from Batch RANSAC ∝ its weights (eq. 6). Kept particles that are
    # dead (no hypothesis yet, or lost) are replaced by the best RANSAC hypotheses instead: at the
    # first step every particle is dead, and this is the initialisation X_0 (line 1).
    # the objects the live particles hold, where ransac.focus_share of the registrations start
    held = jnp.zeros(db.coarse_mask.shape[0], jnp.int32).at[jnp.maximum(state.obj, 0)].max(alive.astype(jnp.int32))
    h = batch_ransac(k_ransac, db, obs.contacts, obs.contact_mask, params.ransac, obs.contact_grasp, held > 0)
    h_ok = jnp.isfinite(h.log_w)
    weigh = jax.vmap(lambda o, T_: weight_fn(db, params, o, T_, pc, mc, obs, gc))
    # the pool the new particles come from: every hypothesis by eq. 6 (the paper), or the M best
    # by eq. 6, weighed as particles (rescore_top)
    if params.rescore_top:
        _, pool = jax.lax.top_k(jnp.where(h_ok, h.log_w, -jnp.inf), min(params.rescore_top, h.log_w.shape[0]))
        pool_w = weigh(h.obj[pool], h.T_world_obj[pool])
        pool_w = jnp.where(h_ok[pool] & jnp.isfinite(pool_w), pool_w, -jnp.inf)
    else:
        pool, pool_w = jnp.arange(h.log_w.shape[0]), jnp.where(h_ok, h.log_w, -jnp.inf)
    pool_obj, pool_T, pool_ok = h.obj[pool], h.T_world_obj[pool], h_ok[pool]
    if params.transfer_top:        # the particles' poses lent to their objects' shape neighbours
        t_obj, t_T, t_w = transfer_candidates(db, params, state.obj, T_new, score, pc, mc, obs, gc, weight_fn)
        pool_obj = jnp.concatenate([pool_obj, t_obj])
        pool_T = jnp.concatenate([pool_T, t_T])
        pool_w = jnp.concatenate([pool_w, t_w])
        pool_ok = jnp.concatenate([pool_ok, jnp.isfinite(t_w)])
    n_new = n - n_keep
    dead = ~jnp.isfinite(s_k)
    if n_keep:
        k_top = min(n_keep, pool_w.shape[0])
        _, top = jax.lax.top_k(pool_w, k_top)
        j = jnp.cumsum(dead) - 1                                             # j-th dead ← j-th best
        fill = top[jnp.clip(j, 0, k_top - 1)]
        dead_ok = j < k_top
    else:
        fill, dead_ok = jnp.zeros(0, jnp.int32), jnp.zeros(0, bool)
    pick = jax.random.categorical(k_draw, temper(pool_w, n_new, params.ess_frac), shape=(n_new,))
    src_pool = jnp.concatenate([fill, pick])                               # (n,) index into the pool
    from_ransac = jnp.concatenate([dead, jnp.ones(n_new, bool)])
    new_obj, new_T = pool_obj[src_pool], pool_T[src_pool]
    s_r = pool_w[src_pool] if params.rescore_top else weigh(new_obj, new_T)
    src_ok = pool_ok[src_pool] & jnp.concatenate([dead_ok, jnp.ones(n_new, bool)])
    s_r = jnp.where(src_ok & jnp.isfinite(s_r), s_r, -jnp.inf)
    pad = lambda a: jnp.concatenate([a, a[:1].repeat(n_new, 0)]) if n_new else a
    obj_k = jnp.where(from_ransac, new_obj, pad(obj_k))
    T_k = jnp.where(from_ransac[:, None, None], new_T, pad(T_k))
    s_k = jnp.where(from_ransac, s_r, pad(s_k))

    # lines 15-16: uniform weights
    new = ParticleState(obj_k.astype(jnp.int32), T_k, _uniform_log_w(n), s_k)
    o, T_best, s_best = answer(new)
    return new, StepInfo(o, T_best, s_best, ess, jnp.mean(iters.astype(jnp.float32))), h
