"""End-to-end runs: exploration + sensing + fusion + estimation, scanned and vmapped."""

import chex
import jax
import jax.numpy as jnp
import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from tactile_jax.estimation import BRICPPFParams, RansacParams
from tactile_jax.runs import RunConfig, simulate_run
from tactile_jax.sensing import GROUND, Gripper

SMALL = BRICPPFParams(n_particles=12, ransac=RansacParams(n_triplets=8, n_registrations=64),
                      eval_contacts=256, icp_iter=6)


@pytest.mark.slow      # a whole-run program of its own (75 s of make test's 15 minutes): make test-slow
@pytest.mark.parametrize("estimator,strategy", [("bricppf", "cone")])
def test_runs_are_finite_grow_their_cloud_and_compile_once(db45, true45, rng, estimator, strategy):
    """The widest-cone strategy end to end (no experiment uses it). Random grasps with both
    estimators are checked the same way on the shared tiny experiment's records
    (tests/test_experiment.py::test_recorded_runs_are_finite_and_grow_their_cloud)."""
    g = Gripper()
    cfg = RunConfig(n_steps=3, strategy=strategy, tries=2, estimator=estimator, bricppf=SMALL)
    objs = jnp.array([db45.index("pitcher"), db45.index("nut")])
    T = np.stack([np.eye(4)] * 2)
    T[:, :3, :3] = Rotation.random(2, random_state=rng).as_matrix()
    T[:, :3, 3] = rng.normal(size=(2, 3)) * 0.05
    chex.clear_trace_counter()

    # the database and geometry are arguments, not constants folded into the program
    @jax.jit
    @chex.assert_max_traces(n=1)
    def runs(db, geom, run_id, obj, T_world_obj):
        def one(i, o, T_):
            return simulate_run(jax.random.fold_in(jax.random.key(0), i), db, geom, g, GROUND, o, T_, cfg)
        return jax.vmap(one)(run_id, obj, T_world_obj)

    r = runs(db45, true45, jnp.arange(2), objs, jnp.asarray(T, jnp.float32))
    assert r.obj.shape == (2, 3) and r.T_world_obj.shape == (2, 3, 4, 4)
    assert np.isfinite(np.asarray(r.T_world_obj)).all()
    assert np.asarray(r.contact).all()
    size = np.asarray(r.cloud_size)
    assert (np.diff(size, axis=1) >= 0).all() and (size[:, -1] > size[:, 0]).all()
    assert ((np.asarray(r.obj) >= -1) & (np.asarray(r.obj) < db45.n_objects)).all()
    ok = np.asarray(r.obj) >= 0                              # a hypothesis exists: finite score
    assert np.isfinite(np.asarray(r.score)[ok]).all()
    r2 = runs(db45, true45, jnp.arange(2), objs, jnp.asarray(T, jnp.float32))   # no new trace
    np.testing.assert_array_equal(np.asarray(r2.obj), np.asarray(r.obj))
    # a traced object index out of range (issue 22): nothing is sensed and nothing is answered,
    # where a gather would have sensed the last object (the same program: no new trace)
    bad = runs(db45, true45, jnp.arange(2), jnp.array([db45.n_objects, -1]), jnp.asarray(T, jnp.float32))
    assert not np.asarray(bad.contact).any() and (np.asarray(bad.obj) == -1).all()
    assert (np.asarray(bad.cloud_size) == 0).all()


def test_run_config_names_bad_fields():
    with pytest.raises(ValueError, match="strategy"):
        RunConfig(strategy="spiral")
    with pytest.raises(ValueError, match="estimator"):
        RunConfig(estimator="icp_only")


def test_the_readme_estimator_runs_through_the_protocol(db45, true45):
    """README's "A new estimator" example, executed as written: registered by one line, it is a
    valid ``RunConfig.estimator`` and a whole run traces with it (eval_shape: shapes only, no new
    program compiled). Unknown names and a built-in name to replace are refused, naming them."""
    import re
    from pathlib import Path

    from tactile_jax.estimation import Estimator, get_estimator, register_estimator
    readme = (Path(__file__).resolve().parents[1] / "README.md").read_text()
    code = re.search(r"<!-- estimator-example -->\n```python\n(.*?)```", readme, re.S).group(1)
    ns: dict = {}
    exec(compile(code, "README.md (estimator example)", "exec"), ns)
    cfg = ns["config"]
    assert cfg.estimator == "ransac_memory" and get_estimator("ransac_memory").step is ns["step"]
    cfg = RunConfig(n_steps=2, tries=1, estimator="ransac_memory", bricppf=SMALL)
    r = jax.eval_shape(lambda k: simulate_run(k, db45, true45, Gripper(), GROUND, jnp.int32(0), jnp.eye(4), cfg),
                       jax.random.key(0))
    assert r.obj.shape == (2,) and r.T_world_obj.shape == (2, 4, 4) and r.score.shape == (2,)
    with pytest.raises(ValueError, match=r"estimator\.name: 'icp_only' is not one of .*register_estimator"):
        RunConfig(estimator="icp_only")
    with pytest.raises(ValueError, match="'bricppf' is built in"):
        register_estimator("bricppf", get_estimator("batch_ransac"))
    with pytest.raises(TypeError, match=r"expected an Estimator\(init, step\)"):
        register_estimator("mine", (ns["init"], ns["step"]))
    assert isinstance(get_estimator("bricppf"), Estimator)


def test_the_runner_gives_the_neighbour_table_only_to_variants_that_lend_poses(db45):
    """``database_for``: a BRICPPF variant with ``transfer_top`` reads the database with a table
    of its K, variants of one K share one computation, another K gets its own, and a variant
    without the transfer (or Batch RANSAC alone) reads no table, whatever database it is given."""
    import dataclasses
    from tactile_jax.experiment.runner import database_for
    lend = RunConfig(bricppf=BRICPPFParams(transfer_top=2, transfer_k=3))
    tables: dict = {}
    a = database_for(db45, lend, tables)
    assert a.neighbours.shape == (45, 3)
    assert database_for(db45, RunConfig(bricppf=BRICPPFParams(transfer_top=4, transfer_k=3)), tables) is a
    wide = database_for(db45, RunConfig(bricppf=BRICPPFParams(transfer_top=2, transfer_k=5)), tables)
    assert wide.neighbours.shape == (45, 5) and sorted(tables) == [3, 5]
    np.testing.assert_array_equal(np.asarray(wide.neighbours)[:, :3], np.asarray(a.neighbours))
    assert database_for(a, RunConfig(), tables).neighbours is None
    assert database_for(a, dataclasses.replace(lend, estimator="batch_ransac"), tables).neighbours is None
    assert database_for(db45, RunConfig(), tables) is db45
