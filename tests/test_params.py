"""Parameter objects are pytrees: real values traced, shapes and counts static (issue: compile
once per shape). Checked on the real classes, under jit, with a trace counter."""

import dataclasses

import chex
import jax
import jax.numpy as jnp
import numpy as np
import pytest

import tactile_jax as tj


def test_real_values_are_leaves_and_counts_are_static():
    p = tj.BRICPPFParams()
    leaves = jax.tree_util.tree_leaves_with_path(p)
    names = {jax.tree_util.keystr(k) for k, _ in leaves}
    for n in (".lam", ".d_outlier", ".sigma_pos", ".sigma_rot", ".ess_frac", ".ransac.d_outlier",
              ".ransac.min_spacing", ".icp_max_translation"):
        assert n in names, n
    # counts, Ψ (Ψ·n_p is a count) and res_free (sets the free-space cubes) stay static
    for n in (".n_particles", ".psi", ".res_free", ".icp_iter", ".ransac.n_triplets", ".ransac.w_prune"):
        assert n not in names, n
    q = jax.tree.unflatten(jax.tree.structure(p), jax.tree.leaves(p))
    assert q == p and hash(q) == hash(p)                        # a round trip gives the same object


def test_one_program_serves_every_value_and_a_count_retraces():
    chex.clear_trace_counter()

    @jax.jit
    @chex.assert_max_traces(n=2)
    def f(p, x):
        return p.lam * x + p.ransac.d_outlier * p.n_particles

    a = tj.BRICPPFParams()
    for lam in (0.01, 0.02, np.float64(0.05), np.float32(0.1)):
        b = tj.traced(dataclasses.replace(a, lam=lam))
        np.testing.assert_allclose(float(f(b, jnp.float32(2.0))), 2 * float(lam) + 0.2 * 100, rtol=1e-6)
    assert f._cache_size() == 1
    f(tj.traced(dataclasses.replace(a, n_particles=7)), jnp.float32(2.0))   # a static field: new program
    assert f._cache_size() == 2


def test_traced_fixes_the_dtypes():
    p = tj.traced(tj.RunConfig())
    kinds = {np.asarray(x).dtype for x in jax.tree.leaves(p)}
    assert kinds <= {np.dtype(np.float32), np.dtype(np.int32), np.dtype(np.bool_)}
    assert tj.static_part(p) == tj.static_part(tj.RunConfig())


def test_the_two_sensor_profiles_share_one_structure():
    """Ground and underwater differ only in traced values (the active-pad mask and the lead pad
    included) and in their name, a label that does not key jit's cache."""
    assert tj.static_part(tj.GROUND) == tj.static_part(tj.UNDERWATER)
    assert tj.GROUND.active_pads == (0, 1, 2, 3, 4, 5) and tj.UNDERWATER.active_pads == (1,)
    g = jax.tree.unflatten(jax.tree.structure(tj.UNDERWATER), jax.tree.leaves(tj.UNDERWATER))
    assert g.name == "underwater" and g == tj.UNDERWATER


def test_profile_fields_are_validated_by_name():
    with pytest.raises(ValueError, match=r"sensor\.active: a mask of the six pads"):
        dataclasses.replace(tj.GROUND, active=(True, False))
    with pytest.raises(ValueError, match=r"sensor\.active: no pad reports contact"):
        dataclasses.replace(tj.GROUND, active=(False,) * 6)
    with pytest.raises(ValueError, match=r"sensor\.lead_pad"):
        dataclasses.replace(tj.GROUND, lead_pad=6)
    with pytest.raises(ValueError, match=r"sensor\.sigma_sensel: expected a finite number ≥ 0"):
        dataclasses.replace(tj.GROUND, sigma_sensel=-0.001)
    with pytest.raises(ValueError, match=r"sensor\.eef_sigma_pos: expected a finite number ≥ 0"):
        dataclasses.replace(tj.GROUND, eef_sigma_pos=float("nan"))
    with pytest.raises(ValueError, match=r"sensor\.gain: must be positive"):
        dataclasses.replace(tj.GROUND, gain=0.0)


def test_validation_still_names_the_field():
    with pytest.raises(ValueError, match=r"db\.parts\.jump_tie: must be ≥ 0"):
        tj.PartScanParams(jump_tie=-0.1)
    with pytest.raises(ValueError, match=r"db\.parts\.sweep_step"):
        tj.PartScanParams(sweep_step=0.0)
    with pytest.raises(ValueError, match=r"db\.parts\.max_sweeps"):
        tj.PartScanParams(max_sweeps=-1)
    with pytest.raises(ValueError, match=r"estimator\.psi"):
        tj.BRICPPFParams(psi=1.5)
    with pytest.raises(ValueError, match=r"estimator\.ess_frac"):
        tj.BRICPPFParams(ess_frac=-0.1)


def test_tempering_off_is_a_select_under_a_traced_fraction():
    """ess_frac is traced: 0 (off) must return the log weights unchanged, as the Python branch did."""
    from tactile_jax.estimation.bricppf import temper
    lw = jnp.log(jnp.array([0.7, 0.2, 0.1]))
    f = jax.jit(lambda a, frac: temper(a, 3, frac))
    np.testing.assert_array_equal(np.asarray(f(lw, jnp.float32(0.0))), np.asarray(lw))
    hot = np.asarray(f(lw, jnp.float32(0.9)))
    np.testing.assert_allclose(hot - hot.max(), np.asarray(lw - lw.max()), rtol=1e-5)   # already peaked: β = 1
