"""Per-object work in processes (tactile_jax.workers): the same results in the same order as a
serial loop, errors that name the object, and the database and true geometry built in two
processes equal, array for array, to a serial build."""

import dataclasses
import math
import time

import jax
import numpy as np
import pytest

from tactile_jax.objects import catalog
from tactile_jax.objects.database import DatabaseParams, build_database
from tactile_jax.sensing import build_true_geometry
from tactile_jax.workers import default_jobs, map_objects, worker_environment


def test_map_objects_serially_keeps_order_names_the_failing_object_and_checks_its_arguments():
    xs = [9.0, 1.0, 4.0, 16.0, 25.0]
    names = list("abcde")
    assert map_objects(math.sqrt, xs, names, jobs=1, progress=False) == [3.0, 1.0, 2.0, 4.0, 5.0]
    with pytest.raises(RuntimeError, match="roots: object 'c' failed: math domain error"):
        map_objects(math.sqrt, [1.0, 4.0, -1.0], ["a", "b", "c"], jobs=1, desc="roots", progress=False)
    with pytest.raises(ValueError, match="jobs must be ≥ 0"):
        map_objects(math.sqrt, xs, names, jobs=-1)
    with pytest.raises(ValueError, match="5 items but 2 names"):
        map_objects(math.sqrt, xs, ["a", "b"])
    assert default_jobs() >= 1
    with pytest.raises(ValueError, match="jobs must be an integer"):
        build_database({"cube_6cm": catalog.make_object("cube_6cm")}, use_cache=False, jobs=-2)


def test_worker_environment_cuts_each_process_to_its_share_of_the_cpus(monkeypatch):
    monkeypatch.setenv("XLA_FLAGS", "--xla_dump_to=/tmp/x")
    one = worker_environment(16, cpus=16)
    assert one["JAX_PLATFORMS"] == "cpu"
    assert {one[v] for v in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS")} == {"1"}
    # the caller's own XLA flags are kept, the single-thread pair appended
    assert one["XLA_FLAGS"].split() == ["--xla_dump_to=/tmp/x", "--xla_cpu_multi_thread_eigen=false",
                                        "intra_op_parallelism_threads=1"]
    four = worker_environment(4, cpus=16)
    assert four["OMP_NUM_THREADS"] == "4" and "XLA_FLAGS" not in four      # XLA keeps its own pool
    assert worker_environment(32, cpus=16)["OMP_NUM_THREADS"] == "1"        # never below one thread


def _env(name: str):
    import os
    return os.environ.get(name)


def _sleep_then(x: float) -> float:
    time.sleep(x)
    return x


@pytest.mark.slow      # process starts: about 6 s alone, 14 s beside the rest of make test (make test-slow)
def test_map_objects_in_processes_keeps_order_and_names_the_failing_object(monkeypatch):
    """Also: the progress bar counts each object as it ends (a fast object is counted while a
    slow one still runs), not all of them at the end."""
    xs = [9.0, 1.0, 4.0, 16.0, 25.0]
    assert map_objects(math.sqrt, xs, list("abcde"), jobs=2, progress=False) == [3.0, 1.0, 2.0, 4.0, 5.0]
    with pytest.raises(RuntimeError, match="roots: object 'c' failed: math domain error"):
        map_objects(math.sqrt, [1.0, 4.0, -1.0], ["a", "b", "c"], jobs=2, desc="roots", progress=False)
    ticks = []

    class Bar:
        def __init__(self, *a, **k): pass
        def update(self, n=1): ticks.append(time.monotonic())
        def close(self): pass
    monkeypatch.setattr("tqdm.auto.tqdm", Bar)
    assert map_objects(_sleep_then, [3.0, 0.0], ["slow", "fast"], jobs=2) == [3.0, 0.0]
    assert len(ticks) == 2 and ticks[1] - ticks[0] > 1.5, ticks
    # the workers start with their share of the threads; this process's variables are restored
    import os
    before = os.environ.get("OMP_NUM_THREADS")
    want = worker_environment(2)
    got = map_objects(_env, ["OMP_NUM_THREADS", "JAX_PLATFORMS"], ["omp", "jax"], jobs=2, progress=False)
    assert got == [want["OMP_NUM_THREADS"], "cpu"]
    assert os.environ.get("OMP_NUM_THREADS") == before


@pytest.mark.slow      # 12 s of process starts and builds (make test-slow)
def test_two_processes_build_the_same_database_and_true_geometry():
    meshes = {n: catalog.make_object(n) for n in ("cube_6cm", "sphere_v01")}
    small = DatabaseParams(fine_res=0.004, coarse_res=0.008, field_resolution=24, far_resolution=16)
    serial = build_database(meshes, small, use_cache=False, progress=False)
    par = build_database(meshes, small, use_cache=False, progress=False, jobs=2)
    assert serial.names == par.names
    for f in dataclasses.fields(serial):
        if f.name not in ("info", "names", "params"):
            same = jax.tree.map(lambda a, b: bool(np.array_equal(np.asarray(a), np.asarray(b))),
                                getattr(serial, f.name), getattr(par, f.name))
            assert jax.tree.all(same), f.name
    ms = [serial.mesh(i) for i in range(serial.n_objects)]
    g1, g2 = build_true_geometry(ms, resolution=24, n_surface=512), build_true_geometry(ms, resolution=24, n_surface=512, jobs=2)
    assert jax.tree.all(jax.tree.map(lambda a, b: bool(np.array_equal(np.asarray(a), np.asarray(b))), g1, g2))


def _as_arrays(r: float) -> dict:
    return {"r": np.float64(r)}


def _from_arrays(a: dict) -> float:
    return float(a["r"])


def test_a_checkpointed_map_resumes_where_a_call_cut_short_stopped(tmp_path, caplog):
    """The objects a failed (or killed) call had finished are read back, not computed again; a
    kept file of another object, or a damaged one, is computed again; a folder that cannot be
    written only stops the keeping."""
    import logging
    from tactile_jax.workers import Checkpoint
    calls = []

    def root(x):
        calls.append(x)
        return math.sqrt(x)
    ck = Checkpoint(tmp_path / "parts", _as_arrays, _from_arrays)
    with pytest.raises(RuntimeError, match="object 'c' failed"):
        map_objects(root, [9.0, 1.0, -1.0, 16.0], list("abcd"), progress=False, checkpoint=ck)
    assert sorted(p.name for p in (tmp_path / "parts").iterdir()) == ["00000.npz", "00001.npz"]
    calls.clear()
    assert map_objects(root, [9.0, 1.0, 4.0, 16.0], list("abcd"), progress=False, checkpoint=ck) == [3.0, 1.0, 2.0, 4.0]
    assert calls == [4.0, 16.0]                                  # only what the cut call had not finished
    calls.clear()
    (tmp_path / "parts" / "00001.npz").write_bytes(b"half a file")
    with caplog.at_level(logging.WARNING):
        got = map_objects(root, [9.0, 1.0, 4.0, 25.0], list("abcx"), progress=False, checkpoint=ck)
    assert got == [3.0, 1.0, 2.0, 5.0] and calls == [1.0, 25.0]  # damaged, and another object's
    assert "unreadable" in caplog.text
    ck.clear()
    assert not (tmp_path / "parts").exists()
    (tmp_path / "file").write_text("not a folder")
    bad = Checkpoint(tmp_path / "file", _as_arrays, _from_arrays)
    with caplog.at_level(logging.WARNING):
        assert map_objects(math.sqrt, [4.0, 9.0], ["a", "b"], progress=False, checkpoint=bad) == [2.0, 3.0]
    assert "cannot be kept" in caplog.text and (tmp_path / "file").read_text() == "not a folder"
