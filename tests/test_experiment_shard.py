"""1 vs 4 forced CPU devices (make test-slow: each 4-device run is another whole-run program,
sharded, which the exported-program cache cannot keep): the same runs, the same records, with the
runs split over the devices and with the database split over them (``db.shard``)."""

import json
import os
import subprocess
import sys
import textwrap

import jax
import numpy as np
import pytest

import tactile_jax as tj

from .test_experiment import ROOT, records_table

# the shapes of the tiny experiment's Batch RANSAC variant (tests/test_experiment.py)
SHARD = {"db": {"objects": "paper45"}, "sensor": {"profile": "ground", "pads": 72},
         "exploration": {"strategy": "random", "tries": 3}, "seed": 3,
         "estimator": {"name": "batch_ransac", "ransac": {"n_triplets": 4, "n_registrations": 32}},
         "experiment": {"name": "shard", "objects": ["nut", "sphere"], "n_runs": 4, "n_steps": 3, "chunk": 2}}
SHARD_SCRIPT = textwrap.dedent("""
    import dataclasses, json, sys
    import jax
    import tactile_jax as tj
    assert len(jax.devices()) == 4, jax.devices()
    exp = tj.experiment_from_config(json.loads(sys.argv[3]))
    db = tj.load_database("paper45", out=sys.argv[1], progress=False)
    tj.run_experiment(exp, sys.argv[2], db=db, progress=False, devices=jax.devices())
    tj.run_experiment(dataclasses.replace(exp, db_shard=True), sys.argv[4], db=db, progress=False,
                      devices=jax.devices())
    # what db.shard places: 12 of the 45 (padded to 48) objects' rows on each device
    import numpy as np
    from jax.sharding import Mesh
    from tactile_jax.experiment.runner import object_lengths, shard_objects
    mesh = Mesh(np.array(jax.devices()), ("runs",))
    lengths = object_lengths(db, (db.n_objects, db.feat_matrix.shape[0]))
    split = shard_objects(db, mesh, lengths)
    for x, n in zip(jax.tree.leaves(split), lengths):
        shapes = {s.data.shape[0] for s in x.addressable_shards}
        assert shapes == ({-(-n // 4)} if n else {x.shape[0]}), (x.shape, n, shapes)
    assert split.field.dist.addressable_shards[0].data.shape[0] == 12
""")


@pytest.fixture(scope="module")
def three_runs(db45, cache_dir, tmp_path_factory):
    """The same experiment on one device, in this process (chunks of 2: the tiny experiment's
    Batch RANSAC program, already compiled here), and in one subprocess on four forced CPU
    devices: runs split over them (one chunk of 4, one run per device), then the database split
    over them along its objects too (``db.shard``: the same chunk of 4, one run per device)."""
    root = tmp_path_factory.mktemp("shard")
    a, b, c = root / "one", root / "four", root / "objects"
    tj.run_experiment(tj.experiment_from_config(SHARD), a, db=db45, progress=False, devices=jax.devices()[:1])
    flags = (os.environ.get("XLA_FLAGS", "") + " --xla_force_host_platform_device_count=4").strip()
    env = {**os.environ, "XLA_FLAGS": flags, "JAX_PLATFORMS": "cpu"}
    subprocess.run([sys.executable, "-c", SHARD_SCRIPT, str(cache_dir), str(b), json.dumps(SHARD), str(c)],
                   env=env, check=True, cwd=ROOT, timeout=1800)
    return a, b, c


@pytest.mark.slow          # two more whole-run programs (sharded over 4 devices): make test-slow
def test_one_and_four_devices_give_the_same_results(db45, three_runs):
    a, b, _ = three_runs
    _assert_same_runs(db45, a, b)


@pytest.mark.slow
def test_a_database_split_over_four_devices_gives_the_same_results(db45, three_runs):
    """``db.shard=true``: every per-object array of the database and of the true geometry split
    over the 4 devices (45 objects padded to 48, 12 a device), the program slicing the padding
    off before it computes: the same records as the one-device run (as the runs split alone
    give them)."""
    a, _, c = three_runs
    manifest = json.loads((c / "experiment.json").read_text())
    assert "db_shard" not in json.dumps(manifest)            # no part of the experiment's identity
    _assert_same_runs(db45, a, c)


def _assert_same_runs(db45, a, b):
    ta, tb = records_table(a / "runs.csv"), records_table(b / "runs.csv")
    assert len(ta) == len(tb) == 2 * 4 * 3
    # the same runs on 1 device (chunks of 2) and on 4 (one chunk of 4, one run per device): so
    # neither the device count nor the chunk size changes a run's outcome. Sensing is exact (the
    # same keys, the same grasps, the same clouds), and so is whether each step is right. XLA may
    # vectorise the two batch shapes differently, so the search agrees to float rounding
    # amplified by near-tied hypotheses, not bit for bit: a wrong answer is one of several
    # near-tied wrong objects (the nut's 53-point cloud fits a star prism and an octahedron
    # alike), and CI's machine has answered either, so a wrong answer's name is not compared.
    exact = ("variant", "object", "run", "step", "correct", "cloud_size", "contact")
    assert [[r[k] for k in exact] for r in ta] == [[r[k] for k in exact] for r in tb]
    assert [r["answer"] for r in ta if r["correct"] == "1"] == [r["answer"] for r in tb if r["correct"] == "1"]
    assert any(r["correct"] == "1" for r in ta) and any(r["correct"] == "0" and r["answer"] for r in ta)
    # poses: for an object with a rotational symmetry (both here) a near tie may turn the pose
    # about its axis, which moves §6.1.3's pose error but not ADD-S
    from tactile_jax.metrics import symmetry_of_points
    sym = {o: symmetry_of_points(np.asarray(db45.fine_points[db45.index(o)])[np.asarray(db45.fine_mask[db45.index(o)])])[0]
           for o in {r["object"] for r in ta}}
    for k in ("pose_error_mm", "adds_mm"):
        rows = [(ra, rb) for ra, rb in zip(ta, tb) if k == "adds_mm" or not sym[ra["object"]]]
        va = np.array([float(ra[k]) if ra[k] else np.nan for ra, _ in rows])
        vb = np.array([float(rb[k]) if rb[k] else np.nan for _, rb in rows])
        np.testing.assert_allclose(va, vb, atol=0.1, equal_nan=True)
    sa = json.loads((a / "summary.json").read_text())
    sb = json.loads((b / "summary.json").read_text())
    assert [g["rate"] for g in sa["groups"]] == [g["rate"] for g in sb["groups"]]
    def by_run(d):                      # the chunks differ (2 and 4 runs): index by object and run
        out = {}
        for p in (d / "records").glob("*.npz"):
            z = np.load(p)
            for i, run in enumerate(z["runs"]):
                out[int(z["obj_true"][i]), int(run)] = (z["obj"][i], z["T_world_obj"][i])
        return out

    ra, rb = by_run(a), by_run(b)
    assert sorted(ra) == sorted(rb) and len(ra) == 2 * 4
    for (o, run), (obj_a, T_a) in ra.items():
        obj_b, T_b = rb[o, run]
        np.testing.assert_array_equal(obj_a == o, obj_b == o)
        # positions where the object is right (a sphere's rotation is arbitrary, so a near tie
        # may rotate it; a wrong object's pose is one of several near-tied wrong hypotheses)
        right = obj_a == o
        np.testing.assert_allclose(T_a[right][:, :3, 3], T_b[right][:, :3, 3], atol=1e-3)
