"""One exploration run, end to end: exploration, simulated sensing, fusion and estimation per step.

A run explores one object at one true pose for ``n_steps`` exploration steps (§6.1.3): at each
step the exploration strategy plans a grasp from what the robot has fused so far, the simulator
measures it (approach, Close Fingers, eq. 1-3), the contact cloud, the occupancy grid and PC_free
(eq. 4) are updated, and the estimator runs: Batch RANSAC alone, or one BRICPPF step (Algorithm 1;
its particles start dead, so the first step initialises them from Batch RANSAC).

``simulate_run`` is one run; ``jax.vmap`` it over runs with keys ``fold_in(base_key, run_id)``,
so a run's result does not depend on what it is batched with. Everything is ``lax.scan``.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from typing import NamedTuple

import jax
import jax.numpy as jnp

from .config import param_tree, traced_field
from .estimation.batch_ransac import random_valid_subset
from .estimation.bricppf import BRICPPFParams, Observation, polish
from .estimation.diagnosis import truth_and_answer_scores
from .estimation.part_recognition import (PartRecognitionParams, init_object_memory, init_slots, object_candidates,
                                         object_score, parts_step, rank_in_context, ransac_candidates,
                                         verify_objects)
from .estimation.registry import estimator_names, get_estimator
from .exploration import cone_directions, cone_pad_grasp, random_pad_grasp, steer_until_contact
from .exploration.edge_following import FollowParams, follow_step, init_follow
from .exploration.info_gain import InfoGainParams, info_gain_pad_grasp
from .exploration.edge_scan import (PartScanParams, ScanState, command_jump, finish_jump, jump_pose, needs_jump,
                                    part_jump, sweep_instead, disagreement_jump)
from .geometry.se3 import check_pose, inverse
from .metrics import part_recognition_metrics
from .sensing.edge_segments import split_at_corners
from .sensing.fusion import add_points, clearance_at, empty_cloud, free_space_cloud
from .sensing.gripper import PAD_324
from .sensing.measure import FusionConfig, fuse, init_fused, measure
from .sensing.world import check_object_index

STRATEGIES = ("random", "cone", "info_gain")


@param_tree
@dataclass(frozen=True)
class RunConfig:
    """Description of a run: a parameter pytree (:func:`~tactile_jax.config.param_tree`) whose
    real values (s_obj_max and everything nested) are traced under jit; n_steps, strategy, tries
    and estimator are static.

    n_steps: exploration steps (the paper: 40). strategy: ``random`` (the data-collection grasps
    of §6.1.1-6.1.2), ``cone`` (§4.1.3) or ``info_gain`` (beyond the paper: the grasp of largest
    expected information gain over the filter's hypotheses, :mod:`~tactile_jax.exploration.info_gain`,
    with ``info_gain``'s settings; random grasps until the filter holds a hypothesis; BRICPPF
    only). tries: grasp retries until an active pad reports contact. estimator: a registered
    estimator's name (:mod:`~tactile_jax.estimation.registry`: ``bricppf`` and ``batch_ransac``
    built in). s_obj_max: §4.1.2 (20 cm). ``bricppf.ransac.triplets_within_grasp``,
    ``bricppf.ransac.features_within_grasp`` and ``bricppf.wrist_correction`` turn
    ``fusion.grasp_ids`` on (they read each contact's grasp).
    """

    n_steps: int = 40
    strategy: str = "random"
    tries: int = 3
    estimator: str = "bricppf"
    s_obj_max: float = 0.2
    fusion: FusionConfig = field(default_factory=FusionConfig)
    bricppf: BRICPPFParams = field(default_factory=BRICPPFParams)
    info_gain: InfoGainParams = field(default_factory=InfoGainParams)

    def __post_init__(self):
        if self.strategy not in STRATEGIES:
            raise ValueError(f"exploration.strategy: {self.strategy!r} is not one of {STRATEGIES}")
        if self.strategy == "info_gain" and self.estimator != "bricppf":
            raise ValueError(f"exploration.strategy: info_gain reads the filter's particles, so it needs "
                             f"estimator=bricppf, not {self.estimator!r}")
        share = self.bricppf.ransac.focus_share
        if self.estimator == "batch_ransac" and isinstance(share, (int, float)) and share != 0:
            raise ValueError("estimator.ransac.focus_share: Batch RANSAC alone holds no particles whose objects "
                             "its registrations could start from; use estimator=bricppf, or focus_share=0")
        if self.estimator not in estimator_names():
            get_estimator(self.estimator)             # the error names the known ones
        if self.n_steps < 1 or self.tries < 1:
            raise ValueError(f"run: n_steps and tries must be ≥ 1, got {self.n_steps}, {self.tries}")
        # triplets and features within one grasp and the wrist correction read each contact's grasp: the cloud keeps them
        r = self.bricppf.ransac
        if (r.triplets_within_grasp or r.features_within_grasp or self.bricppf.wrist_correction) and not self.fusion.grasp_ids:
            object.__setattr__(self, "fusion", dataclasses.replace(self.fusion, grasp_ids=True))


class RunResult(NamedTuple):
    """Per exploration step (leading axis n_steps): the recognised obj () (−1 while no hypothesis
    exists: too few contacts yet), its T_world_obj (4, 4) and log weight (); whether the grasp
    made contact; the contact cloud's size; and the diagnosis of the step
    (:mod:`~tactile_jax.estimation.diagnosis`): true_score, the log of eq. 6 × eq. 10 of the true
    object at its true pose polished by ICP, and answer_score, the answer's under the same model
    and contacts (−inf without an answer). A wrong answer with true_score > answer_score is a
    search failure, otherwise a model failure. answer_fit: (n_steps, 3) how far the contacts lie
    from the answer's surface (m): RMS, 90th percentile, maximum
    (:func:`~tactile_jax.estimation.diagnosis.answer_fit`; +inf without an answer), which the
    open-set decision reads."""

    obj: jax.Array
    T_world_obj: jax.Array
    score: jax.Array
    contact: jax.Array
    cloud_size: jax.Array
    true_score: jax.Array
    answer_score: jax.Array
    answer_fit: jax.Array


def observe(key: jax.Array, fused, geom, gripper, profile, obj: jax.Array, T_world_obj: jax.Array,
            config: RunConfig, dirs: jax.Array, belief=None, db=None):
    """One exploration step of :func:`simulate_run` up to the estimator: plan a grasp (the run's
    strategy), measure it on the true object (retries until a pad reports contact), fuse it and
    form the step's :class:`~tactile_jax.estimation.bricppf.Observation` (contacts, PC_free and,
    with ``fusion.free_clearance``, each free point's clearance).

    Returns (fused, obs, touched (), the estimator's key of this step). ``dirs``:
    :func:`~tactile_jax.exploration.cone_directions` (read by the cone strategy). Diagnostics that
    need more of a step than :class:`RunResult` keeps call this, so they see the run's own data.

    ``belief`` (strategy info_gain): the filter's particles ``(obj, T_world_obj, log_w)`` before
    this step, and ``db`` the database whose fields score the predictions. The chosen grasp is
    the first try; a retry, or a step before the filter holds a hypothesis, grasps at random.
    """
    k_s, k_e = jax.random.split(key)
    centre = T_world_obj[:3, 3]

    def plan(kp):
        if config.strategy == "cone":
            return cone_pad_grasp(kp, gripper, geom, obj, T_world_obj, fused.cloud, dirs, centre,
                                  profile.lead_pad, config.s_obj_max)
        return random_pad_grasp(kp, gripper, geom, obj, T_world_obj, profile.lead_pad)

    first, live = None, True
    if config.strategy == "info_gain":
        if belief is None or db is None:
            raise ValueError("observe: strategy info_gain needs the filter's belief and the database")
        k_s, k_ig = jax.random.split(k_s)
        # without a live hypothesis (the first step) the first try is a random pad-first grasp
        first, live, _ = next_best_touch(k_ig, fused.cloud, geom, gripper, profile, config, dirs, belief, db)

    m, _ = steer_until_contact(k_s, plan, lambda km, pl: measure(km, gripper, geom, profile, obj,
                                                                 T_world_obj, pl, config.fusion),
                               config.tries, first_plan=first, first_ok=live)
    fused = fuse(fused, m, gripper, config.fusion)
    free, fmask = free_space_cloud(fused.occ, fused.cloud, config.s_obj_max, config.bricppf.res_free,
                                   config.fusion.occ_res)
    clear = clearance_at(fused.occ, free) if config.fusion.free_clearance else None
    obs = Observation(fused.cloud.points, fused.cloud.mask, free, fmask, clear, fused.cloud.grasp)
    return fused, obs, m.valid.any(), k_e


def next_best_touch(key: jax.Array, cloud, model, gripper, profile, config: RunConfig, dirs: jax.Array,
                    belief, db):
    """Strategy info_gain's grasp (:func:`~tactile_jax.exploration.info_gain_pad_grasp`) from the
    robot's contact ``cloud`` and the filter's ``belief`` ``(obj, T_world_obj, log_w)``, on the
    database's objects ``model`` (a :class:`~tactile_jax.sensing.TrueGeometry` of them: in
    simulation the same arrays as the simulator's) and fields ``db.field``. It takes no true
    object and no true pose: only the hypotheses' entries of ``model`` are read.

    Returns (the chosen :class:`~tactile_jax.exploration.GraspPlan`, () whether the belief holds a
    live hypothesis (else the plan means nothing), the :class:`~tactile_jax.exploration.InfoGainChoice`).
    """
    b_obj, b_T, b_lw = belief
    live = (b_obj >= 0) & jnp.isfinite(b_lw)
    # the cone proposal's fallback aim: where the filter believes the object is
    aim = b_T[jnp.argmax(jnp.where(live, b_lw, -jnp.inf)), :3, 3]
    choice = info_gain_pad_grasp(key, gripper, model, db.field, belief, cloud, dirs, aim, profile,
                                 config.info_gain, config.s_obj_max)
    return jax.tree.map(lambda a: a[choice.best], choice.plans), live.any(), choice


def simulate_run(key: jax.Array, db, geom, gripper, profile, obj: jax.Array, T_world_obj: jax.Array,
                 config: RunConfig = RunConfig()) -> RunResult:
    """One run on object ``obj`` (true geometry ``geom``) at the true pose ``T_world_obj`` (4, 4).

    Args:
      key: the run's key (use ``fold_in(base_key, run_id)``).
      db: the database the estimator matches against; geom: the simulator's true geometry (the
        same object order); gripper, profile: the simulated hand and sensing profile.

    Refused before any work: a database and a geometry of different object counts, a concrete
    ``obj`` out of range, a concrete ``T_world_obj`` that is not rigid and finite.
    """
    if db.fine_points.shape[0] != geom.sdf.shape[0]:
        raise ValueError(f"simulate_run: the database has {db.fine_points.shape[0]} objects and the true "
                         f"geometry {geom.sdf.shape[0]}; build geom from the same database "
                         "(true_geometry_from_database(db))")
    check_object_index(obj, geom.sdf.shape[0])
    check_pose(T_world_obj, "T_world_obj")
    p = config.bricppf
    dirs = cone_directions()

    # the estimator protocol (estimation/registry.py): init before the first step, step per step.
    # BRICPPF's init is its dead state (the first step initialises it from Batch RANSAC, X_0);
    # the init key is not one of the steps' keys, so no step's random stream moves
    est = get_estimator(config.estimator)

    def body(carry, k):
        fused, state = carry
        belief = (state.obj, state.T_world_obj, state.log_w) if config.strategy == "info_gain" else None
        fused, obs, touched, k_e = observe(k, fused, geom, gripper, profile, obj, T_world_obj, config, dirs,
                                           belief, db)
        state, info = est.step(k_e, state, obs, db, p)
        # the diagnosis draws from a key of its own: the estimator's streams are unchanged
        s_true, s_ans, fit = truth_and_answer_scores(jax.random.fold_in(k_e, 1), db, obs, p, obj, T_world_obj,
                                                       info.obj, info.T_world_obj)
        return (fused, state), (info.obj, info.T_world_obj, info.score, touched, fused.cloud.mask.sum(),
                                s_true, s_ans, fit)

    carry = (init_fused(T_world_obj[:3, 3], config.fusion), est.init(jax.random.fold_in(key, config.n_steps), db, p))
    # one scan body for all steps: sensing and the estimator compile once
    _, out = jax.lax.scan(body, carry, jax.random.split(key, config.n_steps))
    return RunResult(out[0].astype(jnp.int32), *out[1:])


# ----------------------------------------------------------------------------- recognition by parts
@param_tree
@dataclass(frozen=True)
class PartsRunConfig:
    """Description of an edge-following run with recognition by parts (§5, §6.2): a parameter
    pytree, real values traced, counts and switches static.

    n_steps: exploration steps. follow: edge following; scan: the cone jumps and the run's contact
    cloud (the same settings as the part database's scan); recognition: regions, BRICPPF per
    region, part fitting. explore_recognised: leave a region once part match evaluation accepts
    it, and jump to the best hypothesis's unexplored part (the feedback of Fig. 10).
    finish_part: when the followed edge ends and its region's match has not passed the quality
    test, jump to the unexplored side of the region's best part match (the point of it farthest
    from every contact, :func:`~tactile_jax.exploration.finish_jump`) instead of to a new part:
    §5's exploration "directed to explore a part until it is successfully recognized". Traced:
    one compiled program serves both settings. Off by default, as the recorded figures ran.
    """

    n_steps: int = 20
    follow: "FollowParams" = traced_field(None)            # sub-trees: their real values are traced
    scan: "PartScanParams" = traced_field(None)
    recognition: "PartRecognitionParams" = traced_field(None)
    explore_recognised: bool = True
    finish_part: bool = traced_field(False)

    def __post_init__(self):
        for name, cls in (("follow", FollowParams), ("scan", PartScanParams),
                          ("recognition", PartRecognitionParams)):
            if getattr(self, name) is None:
                object.__setattr__(self, name, cls())
        if self.n_steps < 1:
            raise ValueError(f"run: n_steps must be ≥ 1, got {self.n_steps}")


class PartsRunResult(NamedTuple):
    """Per step (leading axis n_steps): obj, T_world_obj, score of the answer (eq. 11's weight of
    the best hypothesis; with ``recognition.verify``, eq. 6 of the verified object); contact;
    cloud_size; part_top5: a correct part (one of the true object's) is among the top five
    matches of the largest region (with ``verify``, ranked in the context of the verified
    objects: :func:`~tactile_jax.estimation.part_recognition.rank_in_context`), the measure of Fig. 19 left (§6.2.2 counts "at
    least one correct part ranked in the top five", pose unchecked); part_top5_placed: the same,
    with that part also placed within CheckPartPlacement's thresholds of its true pose (ours,
    stricter); explored: the largest share of a true part covered by that region (Fig. 19
    right); n_regions: regions with enough points; true_score, answer_score: the verification's
    log weight (:func:`~tactile_jax.estimation.part_recognition.object_score`, on its contacts) of
    the true object at its true pose polished by ICP and of the answer (a diagnosis, as
    :class:`RunResult`'s: a wrong answer below the truth is a search failure; NaN without
    ``object_db``)."""

    obj: jax.Array
    T_world_obj: jax.Array
    score: jax.Array
    contact: jax.Array
    cloud_size: jax.Array
    part_top5: jax.Array
    part_top5_placed: jax.Array
    explored: jax.Array
    n_regions: jax.Array
    true_score: jax.Array
    answer_score: jax.Array


def simulate_parts_run(key: jax.Array, part_db, geom, profile, obj: jax.Array, T_world_obj: jax.Array,
                       config: PartsRunConfig = PartsRunConfig(), object_db=None) -> PartsRunResult:
    """One edge-following run with recognition by parts on object ``obj`` at ``T_world_obj``.

    ``part_db`` is a :class:`~tactile_jax.objects.parts.PartDatabase` whose parts come from the
    objects of the simulator's ``geom`` (same object order). The sensor is the 324-sensel pad.
    A concrete ``obj`` out of range or a non-rigid ``T_world_obj`` is refused before any work.
    ``object_db``: the whole objects' database the parts were cut from, which
    ``recognition.verify`` needs (:func:`~tactile_jax.estimation.part_recognition.verify_objects`);
    with it the verification runs at every step and ``verify`` (traced) picks the answer.
    """
    check_object_index(obj, geom.sdf.shape[0])
    if isinstance(config.recognition.verify, bool) and config.recognition.verify and object_db is None:
        raise ValueError("simulate_parts_run: recognition.verify needs the whole objects' database "
                         "(object_db=..., the database the part database was built from)")
    if object_db is not None and object_db.n_objects != geom.sdf.shape[0]:
        raise ValueError(f"simulate_parts_run: object_db has {object_db.n_objects} objects, the "
                         f"simulator's geometry {geom.sdf.shape[0]}; pass the database the parts came from")
    check_pose(T_world_obj, "T_world_obj")
    fp, sp, rp = config.follow, config.scan, config.recognition
    dirs = cone_directions(sp.n_directions)
    pdb = part_db.parts
    P = part_db.part_object.shape[0]
    k0, k_steps = jax.random.split(key)

    st0 = init_follow(jnp.eye(3), jnp.zeros(3), fp)
    cloud0 = empty_cloud(sp.cloud_capacity)
    # the first press: from a random direction towards the workspace centre (the object's place)
    R, t = jump_pose(k0, st0, cloud0, T_world_obj, dirs, sp)
    st0 = command_jump(st0, jnp.array(True), R, t, sp.s_obj_max)
    n_obj = geom.sdf.shape[0]
    # every press's swept free space, one block of free_sensels · free_depths points per step
    n_free = fp.free_sensels * fp.free_depths
    free0 = (jnp.zeros((config.n_steps * n_free, 3)), jnp.zeros(config.n_steps * n_free, bool))
    carry0 = (ScanState(st0, cloud0, jnp.int32(0), jnp.int32(0)), init_slots(rp, P), init_object_memory(n_obj),
              free0)

    def body(carry, xs):
        s, slots, memory, (free, free_mask) = carry
        k, i_step = xs
        k_f, k_j, k_r = jax.random.split(k, 3)
        st, info = follow_step(k_f, s.edges, geom, obj, T_world_obj, profile, fp, PAD_324)
        cloud = add_points(s.cloud, info.contacts, info.contact_mask, sp.cloud_res)
        free = jax.lax.dynamic_update_slice(free, info.free, (i_step * n_free, 0))
        free_mask = jax.lax.dynamic_update_slice(free_mask, info.free_mask, (i_step * n_free,))
        # regions follow edge segments, split at corners as the part database's edges were
        seg = split_at_corners(st.points, st.label, sp.split)
        slots, pi = parts_step(k_r, slots, st.points, seg, cloud.points, cloud.mask, pdb,
                               part_db.part_object, part_db.T_obj_part, rp, fp.capacity,
                               part_db.part_class, part_db.evidence)
        if object_db is not None:
            # the whole object's fit decides between the poses the parts propose (its own key:
            # the paper's draws stay as they were)
            c_obj, c_T = object_candidates(pi, part_db.part_object, part_db.T_obj_part, n_obj)
            if rp.object_proposals > 0:
                r_obj, r_T = ransac_candidates(jax.random.fold_in(k, 7), cloud.points, cloud.mask, object_db, rp)
                c_obj, c_T = jnp.concatenate([c_obj, r_obj]), jnp.concatenate([c_T, r_T])
            pc, mc = random_valid_subset(jax.random.fold_in(k, 3), cloud.points, cloud.mask, rp.bricppf.eval_contacts)
            memory, v_obj, v_T, v_s = verify_objects(memory, c_obj, c_T, pc, mc, object_db, rp, free, free_mask)
            v = rp.verify
            pi = pi._replace(obj=jnp.where(v, v_obj, pi.obj), T_world_obj=jnp.where(v, v_T, pi.T_world_obj),
                             weight=jnp.where(v, v_s, pi.weight))
            # the diagnosis: truth and answer under the verification's weight, on its contacts
            T_t, _ = polish(object_db, rp.bricppf, obj, T_world_obj, pc, mc, None)
            T_t = jnp.where(jnp.all(jnp.isfinite(T_t)), T_t, T_world_obj)
            s_ta = jax.vmap(lambda o, T_: object_score(object_db, rp, o, T_, pc, mc, free, free_mask))(
                jnp.stack([obj, jnp.maximum(pi.obj, 0)]), jnp.stack([T_t, pi.T_world_obj]))
            diag = (s_ta[0], jnp.where(pi.obj >= 0, s_ta[1], -jnp.inf))
        else:
            diag = (jnp.float32(jnp.nan), jnp.float32(jnp.nan))
        # feedback (Fig. 10): leave the current region once it is recognised (a slot's segment id
        # is the index of one of its points, whose edge label is the followed edge's)
        slot_edge = jnp.where(slots.label >= 0, st.label[jnp.maximum(slots.label, 0)], -1)
        on_current = (slot_edge == st.current) & (st.current >= 0)
        done_region = config.explore_recognised & jnp.any(pi.recognised & on_current)
        st, jump, sweeps = sweep_instead(needs_jump(s.edges, st, info.contact), info.contact,
                                         jnp.any(info.edges.mask), s.sweeps, st, sp)
        jump = jump | done_region
        # where to: the best hypothesis's part farthest from every contact, else the widest cone
        R_j, t_j = part_jump(k_j, st, cloud, T_world_obj, dirs, sp, pi.obj, pi.T_world_obj,
                             part_db.part_object, part_db.T_obj_part, rp.region_radius,
                             config.explore_recognised)
        if object_db is not None:
            # or where the two best verified objects disagree most (recognition.disagreement_jump)
            use_d, R_d, t_d = disagreement_jump(memory.score, memory.T_world_obj, object_db.coarse_points,
                                                object_db.coarse_mask, object_db.field, cloud, rp.region_radius,
                                                rp.fitting.overlap_dist, sp.s_obj_max, st.R[:, 0])
            dis = config.explore_recognised & rp.verify & rp.disagreement_jump & use_d
            R_j, t_j = jnp.where(dis, R_d, R_j), jnp.where(dis, t_d, t_j)
        # finishing a part (config.finish_part): the edge ended before its region was recognised
        g = jnp.argmax(on_current)
        p_g, T_g = pi.top_parts[g, 0], pi.top_T_world_part[g, 0]
        p0 = jnp.maximum(p_g, 0)
        use_f, R_f, t_f = finish_jump(cloud, pdb.coarse_points[p0], pdb.coarse_mask[p0], T_g,
                                      inverse(part_db.T_obj_part[p0]), rp.region_radius, sp.s_obj_max, st.R[:, 0])
        finish = (config.finish_part & jnp.any(on_current) & ~done_region & ~pi.recognised[g] & pi.region_valid[g]
                  & (p_g >= 0) & use_f)
        R_j, t_j = jnp.where(finish, R_f, R_j), jnp.where(finish, t_f, t_j)
        st = command_jump(st, jump, R_j, t_j, sp.s_obj_max)
        # Fig. 19 metrics on the largest region (slot 0); with the verification, its parts ranked in
        # the context of the verified objects
        top_p0, top_T0 = pi.top_parts[0], pi.top_T_world_part[0]
        if object_db is not None:
            c_p, c_T = rank_in_context(jax.random.fold_in(k, 5), top_p0, top_T0, memory, cloud.points,
                                       pi.region_mask[0], pdb, part_db.part_object, part_db.T_obj_part, rp)
            top_p0 = jnp.where(rp.verify & pi.region_valid[0], c_p, top_p0)
            top_T0 = jnp.where(rp.verify & pi.region_valid[0], c_T, top_T0)
        top5, top5_placed, explored = part_recognition_metrics(
            obj, T_world_obj, top_p0, top_T0, pi.region_valid[0], pi.region_mask[0],
            cloud.points, part_db.part_object, part_db.T_obj_part, pdb.coarse_points, pdb.coarse_mask, rp.fitting)
        out_ = (pi.obj, pi.T_world_obj, pi.weight, info.contact, cloud.mask.sum(), top5, top5_placed,
                explored, jnp.sum(pi.region_valid)) + diag
        return (ScanState(st, cloud, s.n_jumps + jump.astype(jnp.int32), jnp.where(jump, 0, sweeps)), slots,
                memory, (free, free_mask)), out_

    keys = jax.vmap(lambda i: jax.random.fold_in(k_steps, i))(jnp.arange(config.n_steps))
    _, out = jax.lax.scan(body, carry0, (keys, jnp.arange(config.n_steps)))
    return PartsRunResult(out[0].astype(jnp.int32), *out[1:])
