"""Shared by the estimator tests: noise-free partial views of database objects at random poses,
and one small BRICPPF setting with its jitted programs (Batch RANSAC, init, step) at one
observation shape, so that test_bricppf and test_degenerate compile them once per worker (and
read them from the compilation cache in the other)."""

import jax

from tactile_jax import partial_view  # noqa: F401  (the public helper; tests import it from here)
from tactile_jax.estimation import BRICPPFParams, RansacParams, batch_ransac, init, step

#: the tests' BRICPPF: 20 particles, Ψ 0.8, N · R = 10 · 100 RANSAC samples, 256 scored contacts
PARAMS = BRICPPFParams(n_particles=20, psi=0.8, ransac=RansacParams(n_triplets=10, n_registrations=100),
                       eval_contacts=256)
#: the observation shape of these programs: M contact slots, Q free-space slots
M, Q = 1024, 64

# the database is an argument, not a constant folded into the program (half the compile time)
ransac_program = jax.jit(lambda db, key, points, mask: batch_ransac(key, db, points, mask, PARAMS.ransac))
init_program = jax.jit(lambda db, key, obs: init(key, db, obs, PARAMS))
#: how often the step program was traced (Python runs its body once per trace)
STEP_TRACES = [0]


def _step(db, key, state, obs):
    STEP_TRACES[0] += 1
    return step(key, state, obs, db, PARAMS)


step_program = jax.jit(_step)
