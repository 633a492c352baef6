from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np
import pytest
import trimesh

from tactile_jax.exploration import (line_surface_targets, plan_pad_grasp, random_pad_grasp, random_surface_targets,
                                     steer_until_contact)
from tactile_jax.sensing import Gripper, build_true_geometry
from tactile_jax.sensing.contact import closing_q, hand_penetration


def _geom(mesh):
    return build_true_geometry([mesh], resolution=32)


def test_targets_lie_on_the_surface_and_line_hits_first_surface(rng):
    box = trimesh.creation.box((0.06, 0.08, 0.1))
    geom = _geom(box)
    T = jnp.eye(4).at[:3, 3].set(jnp.array([0.1, -0.05, 0.02]))
    p, n = random_surface_targets(jax.random.key(0), geom, 0, T, 64)
    p_obj = np.asarray(p) - [0.1, -0.05, 0.02]
    assert np.abs(trimesh.proximity.signed_distance(box, p_obj)).max() < 1e-6
    np.testing.assert_allclose(np.linalg.norm(n, axis=1), 1.0, atol=1e-5)
    # a ray down the z axis from above meets the top face (z = +5 cm) first
    pts = np.asarray(line_surface_targets(geom, 0, T, jnp.array([0.1, -0.05, 0.5]),
                                          jnp.array([0.0, 0.0, -1.0]), 8))
    np.testing.assert_allclose(pts[0], [0.1, -0.05, 0.07], atol=1e-5)
    assert np.linalg.norm(pts[1:] - pts[0], axis=1).max() < 0.03    # neighbours of the hit point


def test_planned_pose_puts_the_lead_pad_on_the_target():
    g = Gripper()
    geom = _geom(trimesh.creation.icosphere(3, radius=0.03))
    p = jnp.array([[0.0, 0.0, 0.03]] * 4)
    facing = jnp.array([[0.0, 0.0, -1.0]] * 4)
    for lead in (0, 1):
        plan = jax.jit(plan_pad_grasp, static_argnums=(1, 7))(
            jax.random.key(lead), g, geom, 0, jnp.eye(4), p, facing, lead, max_tilt=0.0, max_offset=0.0)
        T_plan = np.asarray(plan.T_eef).copy()
        T_plan[:3, 3] += 0.01 * T_plan[:3, :3] @ np.asarray(plan.axis_eef)      # undo the back-off
        # the lead finger's closing parameter is not returned: search it along the closing path
        best = np.inf
        for s in np.linspace(0.1, 1.0, 181):
            pR, pt, _, _ = map(np.asarray, g.kinematics(closing_q(g, jnp.zeros(3).at[lead // 2].set(s))))
            z = T_plan[:3, :3] @ pR[lead][:, 2]
            top = T_plan[:3, :3] @ (pt[lead] + g.pad.foam * pR[lead][:, 2]) + T_plan[:3, 3]
            if np.dot(z, [0, 0, -1]) > 0.9999:
                best = min(best, np.linalg.norm(top - (np.array([0, 0, 0.03]) + 0.003 * np.array([0, 0, 1]))))
        assert best < 1.5e-3, (lead, best)
        world_axis = T_plan[:3, :3] @ np.asarray(plan.axis_eef)
        np.testing.assert_allclose(world_axis, [0, 0, -1], atol=1e-5)      # approach along the pad normal


class _Meas(NamedTuple):
    valid: jax.Array
    u: jax.Array


def test_steer_until_contact_keeps_the_first_success():
    plan_fn = lambda k: jax.random.uniform(k)                       # a "plan" is a number here
    meas = lambda k, u: _Meas(jnp.array([u > 0.7, False]), u)       # contact when it is large
    key = jax.random.key(4)
    m, tries = jax.jit(lambda k: steer_until_contact(k, plan_fn, meas, 6))(key)
    us = [float(jax.random.uniform(jax.random.split(jax.random.fold_in(key, i))[0])) for i in range(6)]
    first = next((i for i, u in enumerate(us) if u > 0.7), 5)
    assert int(tries) == first + 1
    assert float(m.u) == us[first]


def test_steer_until_contact_first_plan_and_its_fallback():
    """A first plan is the first try's where usable (``first_ok``); where not, the first try
    plans with ``plan_fn`` exactly as without a first plan; later tries always use ``plan_fn``."""
    plan_fn = lambda k: jax.random.uniform(k)
    meas = lambda k, u: _Meas(jnp.array([u > 0.7, False]), u)
    key = jax.random.key(4)
    f = jax.jit(lambda k, p, ok: steer_until_contact(k, plan_fn, meas, 6, first_plan=p, first_ok=ok))
    m, tries = f(key, jnp.float32(0.95), True)
    assert (int(tries), float(m.u)) == (1, np.float32(0.95))
    m_off, t_off = f(key, jnp.float32(0.95), False)
    m_none, t_none = jax.jit(lambda k: steer_until_contact(k, plan_fn, meas, 6))(key)
    assert (int(t_off), float(m_off.u)) == (int(t_none), float(m_none.u))
    m_low, t_low = f(key, jnp.float32(0.1), True)            # a first plan without contact: retried
    us = [float(jax.random.uniform(jax.random.split(jax.random.fold_in(key, i))[0])) for i in range(6)]
    later = next((i for i, u in enumerate(us) if u > 0.7 and i > 0), 5)
    assert int(t_low) == later + 1 and float(m_low.u) == us[later]


def test_steer_until_contact_vmapped_equals_single_calls():
    """Under vmap the loop runs until every run has contact; each run still keeps its own first
    success, or its last try when none touched (threshold 0.9: some runs never touch in 3 tries)."""
    plan_fn = lambda k: jax.random.uniform(k)
    meas = lambda k, u: _Meas(jnp.array([u > 0.9, False]), u)
    f = jax.jit(lambda k: steer_until_contact(k, plan_fn, meas, 3))
    keys = jax.vmap(lambda i: jax.random.fold_in(jax.random.key(7), i))(jnp.arange(16))
    mb, tb = jax.jit(jax.vmap(f))(keys)
    singles = [f(k) for k in keys]
    np.testing.assert_array_equal(np.asarray(tb), [int(t) for _, t in singles])
    np.testing.assert_array_equal(np.asarray(mb.u), [float(m.u) for m, _ in singles])
    assert set(np.asarray(tb).tolist()) >= {1, 3}          # early and late (or failed) runs mixed
    for (m, t) in singles:
        if not bool(m.valid[0]):
            assert int(t) == 3                             # none touched: the last try is kept


def test_a_clear_plan_starts_clear_on_a_round_object():
    """The planner checks the open hand along the approach too (from the start, ``back`` behind
    the planned pose): on a ball the other fingers reach around it, so a start backed off along
    the pad normal can hold them inside the surface, and the approach then stops at once and the
    grasp senses nothing. Checked with the approach's own stopping test (the open hand's
    penetration, :func:`hand_penetration`) at each plan's start: without the approach check
    (``n_approach=0``) plans called clear start up to 8 mm deep in an 8 cm ball; with it none."""
    g = Gripper()
    geom = _geom(trimesh.creation.icosphere(4, radius=0.04))
    q_open = jnp.asarray(g.q_open, jnp.float32)

    def start_penetration(n_approach):
        def one(k):
            k_t, k_p = jax.random.split(k)
            p, n = random_surface_targets(k_t, geom, 0, jnp.eye(4), 64)
            plan = plan_pad_grasp(k_p, g, geom, 0, jnp.eye(4), p, -n, 1, n_approach=n_approach)
            return hand_penetration(g, geom, 0, plan.T_eef, q_open), plan.clear
        pen, clear = jax.jit(jax.vmap(one))(jax.random.split(jax.random.key(3), 24))
        return np.asarray(pen), np.asarray(clear)

    pen_old, clear_old = start_penetration(0)
    pen_new, clear_new = start_penetration(2)
    assert clear_old.mean() > 0.8 and clear_new.mean() > 0.8
    assert pen_old[clear_old].max() > 0.003                  # the case exists without the check
    assert pen_new[clear_new].max() <= 0.0, pen_new[clear_new]


def test_random_pad_grasp_refuses_no_candidates():
    geom = _geom(trimesh.creation.icosphere(2, radius=0.03))
    with pytest.raises(ValueError, match="n_candidates"):
        random_pad_grasp(jax.random.key(0), Gripper(), geom, 0, jnp.eye(4), 1, n_candidates=0)
