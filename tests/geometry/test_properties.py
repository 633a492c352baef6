"""Property-based checks (hypothesis) of invariants the estimator relies on."""

import jax.numpy as jnp
import numpy as np
from hypothesis import assume, given, settings
from hypothesis import strategies as st
from scipy.spatial import cKDTree
from scipy.spatial.transform import Rotation

from tactile_jax.geometry import DistanceField, build_distance_field, field_distance
from tactile_jax.geometry.fpfh import pair_features

_rng = np.random.default_rng(7)
_CLOUD = np.concatenate([_rng.normal(size=(300, 3)) * [0.04, 0.02, 0.01],
                         _rng.uniform(-0.05, 0.05, (100, 3)) * [1, 1, 0.1] + [0, 0, 0.03]])
_FIELD = DistanceField(*map(jnp.asarray, build_distance_field(_CLOUD, 24, 0.02, 16, 0.22)))
_TREE = cKDTree(_CLOUD)

coord = st.floats(-1.0, 1.0, allow_nan=False, allow_infinity=False)


@settings(max_examples=300, deadline=None)
@given(st.tuples(coord, coord, coord))
def test_field_never_overestimates_outside_the_grid(xyz):
    p = np.array(xyz)
    u = (p - np.asarray(_FIELD.origin)) / float(_FIELD.cell)
    d = float(field_distance(_FIELD, jnp.asarray(p, jnp.float32)))
    truth = _TREE.query(p)[0]
    assert np.isfinite(d) and d >= 0
    if ((u < 0) | (u > 23)).any():
        assert d <= truth + 1e-5


unit = st.tuples(coord, coord, coord).filter(lambda v: np.linalg.norm(v) > 0.1)


@settings(max_examples=200, deadline=None)
@given(unit, unit, st.tuples(coord, coord, coord), st.integers(0, 2**31 - 1))
def test_pair_features_are_rigid_invariant(n1, n2, offset, seed):
    n1 = np.array(n1) / np.linalg.norm(n1)
    n2 = np.array(n2) / np.linalg.norm(n2)
    p1, p2 = np.zeros(3), 0.01 * np.array(offset)
    dn = p2 / max(np.linalg.norm(p2), 1e-12)
    assume(np.linalg.norm(p2) > 1e-3)
    assume(abs(abs(n1 @ dn) - abs(n2 @ dn)) > 1e-3)            # no tie in the source choice
    assume(np.linalg.norm(np.cross(dn, n1 if abs(n1 @ dn) >= abs(n2 @ dn) else n2)) > 1e-2)
    R = Rotation.random(random_state=seed).as_matrix()
    t = np.array([0.3, -0.1, 0.2])
    a = pair_features(*(jnp.asarray(x, jnp.float32) for x in (p1, n1, p2, n2)))
    b = pair_features(*(jnp.asarray(x, jnp.float32) for x in (R @ p1 + t, R @ n1, R @ p2 + t, R @ n2)))
    assert bool(a[3]) and bool(b[3])
    for x, y in zip(a[1:3], b[1:3]):           # alpha, phi
        assert abs(float(x) - float(y)) < 1e-3
    dtheta = abs(float(a[0]) - float(b[0]))    # theta is undefined where n_t is along v
    assert min(dtheta, 2 * np.pi - dtheta) < 1e-2 or abs(float(a[1])) > 0.999
