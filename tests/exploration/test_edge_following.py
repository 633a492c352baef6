"""Edge following in simulation (§5.1.2): a box's long edge traced from end to end."""

import numpy as np
import pytest

import jax
import jax.numpy as jnp
import trimesh

import tactile_jax as tj
from tactile_jax.exploration import FollowParams, follow_edges

SIZE = np.array([0.16, 0.06, 0.06])
N_STEPS = 13


def _box_edges():
    h = SIZE / 2
    v = np.array([[x, y, z] for x in (-1, 1) for y in (-1, 1) for z in (-1, 1)]) * h
    return [(v[a], v[b]) for a in range(8) for b in range(a + 1, 8)
            if int(np.sum(np.abs(v[a] - v[b]) > 1e-9)) == 1]


def _dist_to_edges(p):
    d = []
    for a, b in _box_edges():
        L2 = np.sum((b - a) ** 2)
        u = np.clip((p - a) @ (b - a) / L2, 0, 1)
        d.append(np.linalg.norm(p - (a + u[:, None] * (b - a)), axis=1))
    return np.min(d, axis=0)


@pytest.fixture(scope="module")
def traced():
    geom = tj.sensing.build_true_geometry([trimesh.creation.box(SIZE)])
    R = jnp.array(np.stack([[1, 0, 0], [0, -1, 0], [0, 0, -1]], 1), jnp.float32)   # facing down, x along the edge
    starts = jnp.array([[-0.06, 0.026, 0.04], [-0.058, 0.022, 0.045]], jnp.float32)
    p = FollowParams()
    run = lambda k, t: follow_edges(k, geom, jnp.int32(0), jnp.eye(4), R, t, tj.GROUND, N_STEPS, p)
    keys = jnp.stack([jax.random.key(0), jax.random.key(1)])
    batched = jax.jit(jax.vmap(run))(keys, starts)
    single = jax.jit(run)(keys[1], starts[1])
    return batched, single


def test_long_edge_traced_from_end_to_end(traced):
    (st, info), _ = traced
    for r in range(2):
        assert bool(info.contact[r].all())
        lab = np.asarray(st.label[r])
        P = np.asarray(st.points[r])[lab >= 0]
        # every cumulative edge point lies on a true edge of the box: within half a sensel pitch
        # (1.25 mm, the step's place between two sensels) plus 3 σ of the arm's 0.5 mm error
        # (the single-image acceptance of 2 mm is in test_detect)
        assert _dist_to_edges(P).max() < 0.0025
        # the top long edge y = +3 cm, z = +3 cm is covered from corner to corner, without gaps
        on = P[(np.abs(P[:, 1] - 0.03) < 0.002) & (np.abs(P[:, 2] - 0.03) < 0.002)][:, 0]
        assert on.min() < -0.08 + 0.003 and on.max() > 0.08 - 0.003, (on.min(), on.max())
        assert np.diff(np.sort(on)).max() < 0.005
        # one connected cumulative edge
        assert len(np.unique(lab[lab >= 0])) == 1


def test_vmap_over_runs_equals_single_runs(traced):
    (st, info), (st1, info1) = traced
    np.testing.assert_allclose(np.asarray(st.points[1]), np.asarray(st1.points), atol=1e-6)
    np.testing.assert_array_equal(np.asarray(st.label[1]), np.asarray(st1.label))
    np.testing.assert_allclose(np.asarray(info.t[1]), np.asarray(info1.t), atol=1e-6)
    assert np.isfinite(np.asarray(st.points)).all() and np.isfinite(np.asarray(info.t)).all()


def test_explored_end_slots_are_reused():
    from tactile_jax.exploration import merge_edges, init_follow
    from tactile_jax.sensing.edges import PadEdges
    p = FollowParams(max_ends=4, capacity=64)
    st = init_follow(jnp.eye(3), jnp.zeros(3), p)
    # every end slot holds an explored (closed) end of edge 0
    st = st._replace(points=st.points.at[0].set(jnp.array([0.0, 0.0, 0.0])), label=st.label.at[0].set(0),
                     ends=jnp.arange(12.0).reshape(4, 3) * 0.01, end_label=jnp.zeros(4, jnp.int32),
                     end_open=jnp.zeros(4, bool), n_labels=jnp.int32(1))
    n = 6
    pts = jnp.zeros((n, 3)).at[:, 0].set(0.2 + 0.002 * jnp.arange(n))     # a new edge, far away
    ends = jnp.zeros((n, 3)).at[0].set(jnp.array([0.2, 0.0, 0.0])).at[1].set(jnp.array([0.21, 0.0, 0.0]))
    dirs = jnp.zeros((n, 3)).at[0, 0].set(-1.0).at[1, 0].set(1.0)
    e = PadEdges(pts, jnp.ones(n, bool), ends, dirs, jnp.arange(n) < 2)
    new, lab = jax.jit(lambda s, e: merge_edges(s, e, p))(st, e)
    assert int(lab) == 1                                       # a new edge label
    # both new ends are stored (open, on the new edge) in slots the closed ends held
    stored = np.asarray(new.end_open) & (np.asarray(new.end_label) == 1)
    assert stored.sum() == 2
    np.testing.assert_allclose(np.sort(np.asarray(new.ends)[stored][:, 0]), [0.2, 0.21], atol=1e-7)


def test_swept_free_space_lies_outside_the_box_along_the_pad_path(traced):
    """Every press's swept free points (FollowInfo.free) lie outside the box, up to the arm's
    error (3 σ of 0.5 mm plus the 0.1° tilt over the pad), within the pad's footprint and behind
    its uncompressed foam front at the stop."""
    (st, info), _ = traced
    pad = tj.sensing.PAD_324
    h = SIZE / 2
    for r in range(2):
        m = np.asarray(info.free_mask[r])
        assert m.sum() >= 0.9 * m.size                      # every press was clear, from outside
        free = np.asarray(info.free[r])
        depth = np.min(h - np.abs(free), axis=-1)           # > 0 inside the box
        assert depth[m].max() < 0.002, depth[m].max()
        assert (depth[m] < -0.005).mean() > 0.4             # most of the sweep is well away from it
        for s in range(N_STEPS):
            R, t = np.asarray(info.R[r, s]), np.asarray(info.t[r, s])
            loc = (free[s][m[s]] - t) @ R
            assert np.all(np.abs(loc[:, 0]) <= pad.size_x / 2 + 0.002)
            assert np.all(np.abs(loc[:, 1]) <= pad.size_y / 2 + 0.002)
            assert np.all(loc[:, 2] <= pad.foam + 0.002)
