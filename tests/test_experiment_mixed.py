"""An experiment on a mixed database (issue 25, point 2): the catalog's ``paper5`` and a folder
of two user meshes in one database, through the experiment's configuration (``db.objects=paper5
db.folder=PATH``), recognising one object of each source. A database of its own shapes compiles
a whole-run program of its own, so this runs in ``make test-slow``."""

import json

import numpy as np
import pytest
import trimesh

import tactile_jax as tj

from .test_experiment import TINY, composed


@pytest.mark.slow
def test_an_experiment_runs_on_a_mixed_database(cache_dir, tmp_path, monkeypatch):
    monkeypatch.setenv("TACTILE_JAX_CACHE", str(cache_dir))      # the database is cached like the others
    d = tmp_path / "lab meshes"
    d.mkdir()
    trimesh.creation.box((0.06, 0.03, 0.02)).export(d / "block.stl")
    trimesh.creation.annulus(0.01, 0.03, 0.02).export(d / "ring.obj")
    exp = tj.experiment_from_config(composed(
        "experiment=demo", "scale=small", *TINY, "db=paper5", f"db.folder={d}",
        "experiment.objects=[block,nut]", "experiment.n_runs=2", "experiment.chunk=2"))
    assert (exp.db, exp.db_folder) == ("paper5", str(d))
    db = tj.load_experiment_database(exp, progress=False)
    assert db.names == tj.object_names("paper5") + ("block", "ring")
    out = tj.run_experiment(exp, tmp_path / "out", db=db, progress=False)
    s = json.loads((out / "summary.json").read_text())
    assert s["db"] == f"paper5 + {d}"
    assert {g["object"] for g in s["groups"]} == {"block", "nut", "all"}
    for g in s["groups"]:
        assert len(g["rate"]) == exp.n_steps and all(0.0 <= x <= 1.0 for x in g["rate"])
        assert all(np.isfinite(g["pose_error_mm"]))
    rows = tj.read_records(out)
    assert len(rows) == 2 * exp.n_runs * exp.n_steps
    # every answer is an object of the mixed database, or none yet ("")
    assert {r["answer"] for r in rows} <= set(db.names) | {""}
