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

from dataclasses import dataclass, field
from typing import NamedTuple

import jax
import jax.numpy as jnp

from .estimation.batch_ransac import batch_ransac, best
from .estimation.bricppf import BRICPPFParams, Observation, dead_state, step
from .exploration import cone_directions, cone_pad_grasp, random_pad_grasp, steer_until_contact
from .sensing.fusion import free_space_cloud
from .sensing.measure import FusionConfig, fuse, init_fused, measure

STRATEGIES = ("random", "cone")
ESTIMATORS = ("bricppf", "batch_ransac")


@dataclass(frozen=True)
class RunConfig:
    """Static description of a run (hashable: safe as a jit static argument).

    n_steps: exploration steps (the paper: 40). strategy: ``random`` (the data-collection grasps
    of §6.1.1-6.1.2) or ``cone`` (§4.1.3). tries: grasp retries until an active pad reports
    contact. estimator: ``bricppf`` or ``batch_ransac``. s_obj_max: §4.1.2 (20 cm).
    """

    n_steps: int = 40
    strategy: str = "random"
    tries: int = 3
    estimator: str = "bricppf"
    s_obj_max: float = 0.2
    fusion: FusionConfig = field(default_factory=FusionConfig)
    bricppf: BRICPPFParams = field(default_factory=BRICPPFParams)

    def __post_init__(self):
        if self.strategy not in STRATEGIES:
            raise ValueError(f"exploration.strategy: {self.strategy!r} is not one of {STRATEGIES}")
        if self.estimator not in ESTIMATORS:
            raise ValueError(f"estimator.name: {self.estimator!r} is not one of {ESTIMATORS}")
        if self.n_steps < 1 or self.tries < 1:
            raise ValueError(f"run: n_steps and tries must be ≥ 1, got {self.n_steps}, {self.tries}")


class RunResult(NamedTuple):
    """Per exploration step (leading axis n_steps): the recognised obj () (−1 while no hypothesis
    exists: too few contacts yet), its T_world_obj (4, 4) and log weight (); whether the grasp
    made contact; the contact cloud's size."""

    obj: jax.Array
    T_world_obj: jax.Array
    score: jax.Array
    contact: jax.Array
    cloud_size: jax.Array


def simulate_run(key: jax.Array, db, geom, gripper, profile, obj: jax.Array, T_world_obj: jax.Array,
                 config: RunConfig = RunConfig()) -> RunResult:
    """One run on object ``obj`` (true geometry ``geom``) at the true pose ``T_world_obj`` (4, 4).

    Args:
      key: the run's key (use ``fold_in(base_key, run_id)``).
      db: the database the estimator matches against; geom: the simulator's true geometry (the
        same object order); gripper, profile: the simulated hand and sensing profile.
    """
    dirs = cone_directions()
    centre = T_world_obj[:3, 3]
    p = config.bricppf

    def observe(fused, k):
        """One grasp fused: the new fusion state, the observation, whether it touched, and the
        estimator's key of this step."""
        k_s, k_e = jax.random.split(k)

        def plan(kp):
            if config.strategy == "cone":
                return cone_pad_grasp(kp, gripper, geom, obj, T_world_obj, fused.cloud, dirs, centre,
                                      profile.lead_pad, config.s_obj_max)
            return random_pad_grasp(kp, gripper, geom, obj, T_world_obj, profile.lead_pad)

        m, _ = steer_until_contact(k_s, plan, lambda km, pl: measure(km, gripper, geom, profile, obj,
                                                                     T_world_obj, pl, config.fusion),
                                   config.tries)
        fused = fuse(fused, m, gripper, config.fusion)
        free, fmask = free_space_cloud(fused.occ, fused.cloud, config.s_obj_max, p.res_free,
                                         config.fusion.occ_res)
        obs = Observation(fused.cloud.points, fused.cloud.mask, free, fmask)
        return fused, obs, m.valid.any(), k_e

    if config.estimator == "batch_ransac":
        def body(fused, k):
            fused, obs, touched, k_e = observe(fused, k)
            o, T, s = best(batch_ransac(k_e, db, obs.contacts, obs.contact_mask, p.ransac))
            return fused, (o, T, s, touched, fused.cloud.mask.sum())

        carry = init_fused(centre, config.fusion)
    else:
        # every particle starts dead: the first step initialises them from Batch RANSAC (X_0)
        def body(carry, k):
            fused, state = carry
            fused, obs, touched, k_e = observe(fused, k)
            state, info = step(k_e, state, obs, db, p)
            return (fused, state), (info.obj, info.T_world_obj, info.score, touched, fused.cloud.mask.sum())

        carry = (init_fused(centre, config.fusion), dead_state(p.n_particles))
    # one scan body for all steps: sensing and the estimator compile once
    _, out = jax.lax.scan(body, carry, jax.random.split(key, config.n_steps))
    return RunResult(out[0].astype(jnp.int32), *out[1:])
