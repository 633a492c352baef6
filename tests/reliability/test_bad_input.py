"""Bad input at the public API boundary (issue 22): each case is refused before any work, with
an error that names the argument and says how to fix it. One row per case.

The checks read only shapes and concrete values, so a stand-in geometry of five objects is
enough: an error raised here is raised before anything is traced or computed."""

import dataclasses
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


VALUES = [  # (case, the config's overrides, message): issue 22, case 4; each passed validation before
    ("pose_offset=abc", {"experiment": {"pose_offset": "abc"}}, r"experiment\.pose_offset: .*got 'abc'"),
    ("pose_offset=nan", {"experiment": {"pose_offset": float("nan")}}, r"experiment\.pose_offset"),
    ("pose_offset=-1", {"experiment": {"pose_offset": -1}}, r"experiment\.pose_offset"),
    ("d_outlier=0", {"estimator": {"d_outlier": 0}}, r"^estimator\.d_outlier: must be > 0"),
    ("eval_contacts=0 (was: a perfect score at 23 mm)", {"estimator": {"eval_contacts": 0}},
     r"^estimator\.eval_contacts: must be ≥ 1"),
    ("icp_iter=-3", {"estimator": {"icp_iter": -3}}, r"^estimator\.icp_iter: must be ≥ 0"),
    ("icp_contacts above eval_contacts", {"estimator": {"icp_contacts": 600}},
     r"^estimator\.icp_contacts: ICP fits a subset of the 512 evaluation contacts, not 600"),
    ("sigma_pos<0", {"estimator": {"sigma_pos": -0.01}}, r"^estimator\.sigma_pos"),
    ("lam<0", {"estimator": {"lam": -1}}, r"^estimator\.lam: must be ≥ 0"),
    ("res_free=0", {"estimator": {"res_free": 0}}, r"^estimator\.res_free: must be > 0"),
    ("ransac.d_outlier=0", {"estimator": {"ransac": {"d_outlier": 0}}}, r"^estimator\.ransac\.d_outlier"),
    ("db.params.field_resolution=3", {"db": {"params": {"field_resolution": 3}}},
     r"db\.params\.field_resolution: .*at least 8"),
    ("db.params.wind_resolution=4", {"db": {"params": {"wind_resolution": 4}}},
     r"db\.params\.wind_resolution: .*at least 8"),
    ("parts: context_share=2", {"estimator": {"name": "parts", "context_share": 2.0},
                                "exploration": {"strategy": "edges"}}, r"estimator\.context_share: must be in \[0, 1\]"),
    ("parts: object_proposals=-1", {"estimator": {"name": "parts", "object_proposals": -1},
                                    "exploration": {"strategy": "edges"}}, r"estimator\.object_proposals: must be ≥ 0"),
]


@pytest.mark.parametrize("case,override,message", VALUES, ids=[v[0] for v in VALUES])
def test_unusable_values_are_config_errors_naming_the_field(case, override, message):
    cfg = {"db": {"objects": "paper45"}, "estimator": {"name": "bricppf"},
           "experiment": {"name": "x", "objects": ["mug"]}}
    for group, values in override.items():
        for k, v in values.items():
            cfg.setdefault(group, {})
            if isinstance(v, dict):
                cfg[group].setdefault(k, {}).update(v)
            else:
                cfg[group][k] = v
    with pytest.raises(tj.ConfigError, match=message):
        tj.experiment_from_config(cfg)


SIZES = [  # (case, box sides as written in the file, LoadOptions, message or None: accepted); case 2
    ("a 15 cm box written in millimetres (was: a 150 m object, exit 0)", (150.0, 80.0, 40.0), {},
     r"too large: the longest side is 150 m.*looks like millimetres: scale=0\.001 makes it 15 cm"),
    ("a 2 m box (was: 137,979 feature points)", (2.0, 1.0, 1.0), {}, r"too large: .*2 m, over max_size = 1 m"),
    ("a 1 mm cube (was: accepted with 8 points)", (0.001,) * 3, {}, r"too small: the longest side is 1 mm"),
    ("a 15 cm box in millimetres with scale=0.001", (150.0, 80.0, 40.0), {"scale": 0.001}, None),
    ("a 21 cm box, over s_obj_max: accepted with a note", (0.21, 0.1, 0.1), {}, None),
    ("a 2 m box with max_size raised", (2.0, 1.0, 1.0), {"max_size": 3.0}, None),
]


@pytest.mark.parametrize("case,sides,options,message", SIZES, ids=[s[0] for s in SIZES])
def test_mesh_sizes(tmp_path, caplog, case, sides, options, message):
    import trimesh
    p = tmp_path / "box.stl"
    trimesh.creation.box(sides).export(p)
    if message:
        with pytest.raises(tj.MeshLoadError, match=message) as e:
            tj.load_mesh(p, tj.LoadOptions(**options))
        assert "box.stl" in str(e.value)
    else:
        m = tj.load_mesh(p, tj.LoadOptions(**options))
        assert m.extents.max() == pytest.approx(max(sides) * options.get("scale", 1.0), rel=1e-6)
        assert ("s_obj_max" in caplog.text) == (m.extents.max() > 0.2)


def test_skip_bad_reports_each_skipped_file_once(tmp_path, capsys):
    """Issue 22, case 9: ``--skip-bad`` printed each skipped file twice (the library's warning and
    the CLI's report)."""
    import logging

    import trimesh

    from tactile_jax import db as db_cli
    mesh = tmp_path / "meshes"
    mesh.mkdir()
    trimesh.creation.box((0.05, 0.04, 0.03)).export(mesh / "box.stl")
    (mesh / "bad.stl").write_bytes(b"\x00garbage")
    logging.getLogger().addHandler(h := logging.StreamHandler())    # the warning would print here
    try:
        assert db_cli.main(["build", "--folder", str(mesh), "--out", str(tmp_path / "c"), "--skip-bad", "-q"]) == 0
    finally:
        logging.getLogger().removeHandler(h)
    err = capsys.readouterr()
    assert (err.out + err.err).count("bad.stl") == 1, err


def test_a_scene_of_several_meshes_is_merged_with_a_note(tmp_path, caplog):
    """Issue 22, case 9: a GLB scene of several meshes became one object without a word."""
    import logging

    import trimesh
    scene = trimesh.Scene()
    scene.add_geometry(trimesh.creation.box((0.05, 0.05, 0.05)))
    scene.add_geometry(trimesh.creation.icosphere(radius=0.02),
                       transform=trimesh.transformations.translation_matrix([0.06, 0.0, 0.0]))
    scene.export(tmp_path / "two.glb")
    with caplog.at_level(logging.WARNING):
        m = tj.load_mesh(tmp_path / "two.glb")
    assert "two.glb: a scene of 2 meshes, merged into one object" in caplog.text
    assert m.extents[0] == pytest.approx(0.105, abs=1e-6)               # placed as in the scene
    caplog.clear()
    trimesh.creation.box((0.05, 0.04, 0.03)).export(tmp_path / "one.glb")
    with caplog.at_level(logging.WARNING):
        tj.load_mesh(tmp_path / "one.glb")
    assert "scene of" not in caplog.text


def test_the_exploration_radius_follows_the_largest_object(recwarn):
    """Issue 22, case 2: an object over s_obj_max (accepted with a note at load) is explored with
    s_obj_max raised to it (the cone's start radius, eq. 4's free-space box, the part scan's
    jumps); a database within the paper's 0.20 m changes nothing. Traced: no new program."""
    from tactile_jax.experiment import fit_exploration_radius
    cube = lambda side: (np.array([[0, 0, 0], [side, side, side], [0, 0, 0]], np.float32), np.array([True, True, False]))
    big = SimpleNamespace(**dict(zip(("fine_points", "fine_mask"), map(np.stack, zip(cube(0.1), cube(0.45))))))
    small = SimpleNamespace(**dict(zip(("fine_points", "fine_mask"), map(np.stack, zip(cube(0.1), cube(0.19))))))
    runs = [tj.RunConfig(), tj.PartsRunConfig()]
    same, scan = fit_exploration_radius(small, runs, tj.PartScanParams())
    assert same == runs and scan == tj.PartScanParams() and not recwarn.list
    with pytest.warns(UserWarning, match=r"largest object is 0\.450 m, over s_obj_max = 0\.200 m"):
        fitted, scan = fit_exploration_radius(big, runs, tj.PartScanParams())
    assert fitted[0].s_obj_max == pytest.approx(0.45) and fitted[1].scan.s_obj_max == pytest.approx(0.45)
    assert scan.s_obj_max == pytest.approx(0.45)
    assert tj.static_part(fitted[0]) == tj.static_part(runs[0])        # the same compiled program


def test_a_chunk_past_the_candidate_rankings_32_bit_bound_is_refused_before_any_work(tmp_path):
    """Batch RANSAC ranks (triplet_batch or N) × R × 3 × W candidate entries per run in one
    kernel; past 2³¹ in one call a GPU's 32-bit indexing overflows. The runner refuses such a
    chunk before it claims the folder or loads the database, and says what to set."""
    rp = tj.estimation.RansacParams()
    assert rp.max_runs_per_call == (2**31 - 1) // (15 * 200 * 3 * 3000) == 79
    assert dataclasses.replace(rp, triplet_batch=3).max_runs_per_call == (2**31 - 1) // (3 * 200 * 3 * 3000)
    cfg = {"db": {"objects": "paper45"}, "estimator": {"name": "bricppf"},
           "experiment": {"name": "x", "objects": ["mug"], "n_runs": 100, "chunk": 100}}
    exp = tj.experiment_from_config(cfg)
    with pytest.raises(tj.ConfigError, match=r"experiment\.chunk: 100 runs per device .* at most 79, or "
                                             r"estimator\.ransac\.triplet_batch lower .* 3 allows 397"):
        tj.run_experiment(exp, tmp_path / "out", devices=jax.local_devices()[:1])
    assert not (tmp_path / "out" / "experiment.json").exists()        # nothing claimed
    cfg["estimator"]["ransac"] = {"triplet_batch": 3}                 # the fix it names lifts the bound
    assert tj.experiment_from_config(cfg).variants[0].run.bricppf.ransac.max_runs_per_call == 397
