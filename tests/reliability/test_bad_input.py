"""Bad input at the public API boundary (issue 22): each case is refused before any work, with
an error that names the argument and says how to fix it. One row per case.

The checks read only shapes and concrete values, so a stand-in geometry of five objects is
enough: an error raised here is raised before anything is traced or computed."""

from types import SimpleNamespace

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import tactile_jax as tj
from tactile_jax.geometry.se3 import check_pose
from tactile_jax.sensing.world import check_object_index

N_OBJ = 5
GEOM = SimpleNamespace(sdf=np.zeros((N_OBJ, 2, 2, 2), np.float32))
DB = SimpleNamespace(fine_points=np.zeros((N_OBJ, 1, 3), np.float32))
EYE = np.eye(4, dtype=np.float32)


def _shear():
    T = EYE.copy()
    T[0, 1] = 0.3
    return T


def _nan():
    T = EYE.copy()
    T[1, 3] = np.nan
    return T


def _reflect():
    return np.diag([1.0, 1.0, -1.0, 1.0]).astype(np.float32)


BAD = [  # (case, obj, T_world_obj, error, message)
    ("object index past the end (was: silently the last object)", 5, EYE, IndexError, "out of range.*5 objects"),
    ("object index 99", 99, EYE, IndexError, "out of range"),
    ("object index -1 (was: the last object)", -1, EYE, IndexError, "out of range"),
    ("object index as a float", 1.0, EYE, TypeError, "must be an integer"),
    ("a scaled pose diag(2, 2, 2, 1)", 0, np.diag([2.0, 2, 2, 1]).astype(np.float32), ValueError, "not a rotation.*rigid"),
    ("a sheared pose", 0, _shear(), ValueError, "not a rotation"),
    ("a reflection", 0, _reflect(), ValueError, "not a rotation"),
    ("NaN in the pose (was: no contact)", 0, _nan(), ValueError, "non-finite"),
    ("a (3, 4) pose", 0, EYE[:3], ValueError, r"\(4, 4\)"),
    ("a last row other than (0, 0, 0, 1)", 0, EYE + np.eye(4, k=-3, dtype=np.float32), ValueError, "last row"),
]


@pytest.mark.parametrize("case,obj,T,error,message", BAD, ids=[b[0] for b in BAD])
def test_measure_refuses(case, obj, T, error, message):
    with pytest.raises(error, match=message):
        tj.measure(jax.random.key(0), None, GEOM, tj.GROUND, obj, T, EYE)


@pytest.mark.parametrize("case,obj,T,error,message", BAD, ids=[b[0] for b in BAD])
def test_simulate_run_refuses(case, obj, T, error, message):
    with pytest.raises(error, match=message):
        tj.simulate_run(jax.random.key(0), DB, GEOM, None, tj.GROUND, obj, T)


def test_simulate_run_refuses_a_geometry_of_another_database():
    other = SimpleNamespace(fine_points=np.zeros((N_OBJ + 1, 1, 3)))
    with pytest.raises(ValueError, match="6 objects and the true geometry 5.*true_geometry_from_database"):
        tj.simulate_run(jax.random.key(0), other, GEOM, None, tj.GROUND, 0, EYE)


def test_valid_and_traced_inputs_pass_the_checks():
    check_object_index(np.int32(N_OBJ - 1), N_OBJ)
    check_object_index(np.arange(N_OBJ), N_OBJ)
    check_pose(tj.geometry.se3.make_pose(tj.geometry.so3_exp(jnp.array([0.3, -1.0, 2.0])), jnp.ones(3)))
    # under jit the values are not known: the checks let them through (the runner passes names)
    jax.jit(lambda o, T: (check_object_index(o, N_OBJ), check_pose(T), o)[-1])(jnp.int32(99), jnp.full((4, 4), jnp.nan))


def test_an_obj_with_a_latin1_comment_loads(tmp_path):
    """Was: refused with "No module named 'charset_normalizer'" (a trimesh extra missing from the
    environment; now a dependency)."""
    obj = "# café modèle\n" + "".join(f"v {x} {y} {z}\n" for x, y, z in
                                      [(0, 0, 0), (0.05, 0, 0), (0, 0.05, 0), (0, 0, 0.05)])
    p = tmp_path / "latin1.obj"
    p.write_bytes((obj + "f 1 3 2\nf 1 2 4\nf 1 4 3\nf 2 3 4\n").encode("latin-1"))
    m = tj.load_mesh(p)
    assert len(m.faces) == 4 and m.is_watertight


def test_random_bytes_are_a_mesh_load_error_naming_the_file(tmp_path):
    p = tmp_path / "noise.stl"
    p.write_bytes(np.random.default_rng(0).bytes(3000))
    with pytest.raises(tj.MeshLoadError, match="noise.stl"):
        tj.load_mesh(p)
