"""Shared fixtures. The paper45 database is built once into the shared test cache (the cache's
lock makes the second pytest worker wait for the first one's build instead of building it
again), and the persistent XLA compilation cache lets every worker and every CLI subprocess a
test starts reuse what another one compiled."""

import os
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[1]
os.environ.setdefault("JAX_PLATFORMS", "cpu")
# one cache folder for the databases and (under xla/) the compiled programs; subprocesses inherit it
os.environ.setdefault("TACTILE_JAX_CACHE", str(ROOT / ".cache" / "tactile_jax"))

import tactile_jax as tj  # noqa: E402  (turns the compilation cache on, under TACTILE_JAX_CACHE)


@pytest.fixture(scope="session")
def cache_dir() -> Path:
    """The shared test cache folder (``$TACTILE_JAX_CACHE``, else ``.cache/tactile_jax``)."""
    d = Path(os.environ["TACTILE_JAX_CACHE"])
    d.mkdir(parents=True, exist_ok=True)
    return d


@pytest.fixture(scope="session")
def db45(cache_dir) -> "tj.ObjectDatabase":
    """The full built-in database, built with default parameters (about a minute on 2 cores, once
    for all workers)."""
    return tj.load_database("paper45", out=cache_dir, progress=False)


@pytest.fixture
def rng():
    return np.random.default_rng(1234)


@pytest.fixture(scope="session")
def true45(db45):
    """The simulator's true geometry (SDFs and triangles) of the 45 objects."""
    from tactile_jax.sensing import true_geometry_from_database
    return true_geometry_from_database(db45)


# ----------------------------------------------------------------------------- scheduling
# `make test` runs two pytest-xdist workers with `--dist loadgroup --no-loadscope-reorder`: every
# test file is one work unit (as with --dist loadfile, so module fixtures are built once), except
# that files sharing compiled programs form one unit, so that they run in one worker, one after
# another, and the later ones reuse the programs in memory (and, in the subprocesses they start,
# from the compilation cache) instead of compiling them at the same time in both workers.
GROUPS = {
    # the tiny experiment's two run programs (BRICPPF, Batch RANSAC at chunks of 2 x 3 steps)
    "tests/test_experiment.py": "tiny-experiment",
    "tests/test_experiment_devices.py": "tiny-experiment",
    "tests/test_notebooks.py": "tiny-experiment",
    # tests/estimation/clouds.py: Batch RANSAC, init and step of the estimator tests' BRICPPF
    "tests/estimation/test_bricppf.py": "estimator-programs",
    "tests/estimation/test_degenerate.py": "estimator-programs",
}
# measured seconds of the heaviest units on the 2-core machine: the longest are handed out first
# (longest-processing-time order), so the two workers finish close together
WEIGHTS = {  # make test (fresh clone, 2026-12-18; the tiny experiment's includes the paper45 build)
           "tiny-experiment": 650, "tests/exploration/test_edge_scan.py": 260, "tests/estimation/test_reference.py": 185,
           "estimator-programs": 115, "tests/test_runs.py": 85, "tests/estimation/test_diagnosis.py": 72,
           "tests/estimation/test_batch_ransac.py": 62, "tests/sensing/test_tactile.py": 60,
           "tests/estimation/test_likelihood_icp.py": 60, "tests/test_metrics.py": 58,
           "tests/geometry/test_distance_field.py": 50, "tests/analysis/test_congruence.py": 41,
           "tests/geometry/test_fpfh.py": 38, "tests/estimation/test_part_fitting.py": 36,
           "tests/sensing/test_fusion.py": 32, "tests/objects/test_database.py": 28,
           "tests/exploration/test_info_gain.py": 40,
           "tests/test_sense_cli.py": 25, "tests/reliability/test_fuzz_loader.py": 23,
           # make test-slow (fresh clone, 2026-12-21, after the figure tests went to one run per object,
           # Fig. 13 to cases a and d, the parts figure to Fig. 19 on two objects; figures incl. db45)
           "tests/test_experiment_figures.py": 500, "tests/test_experiment_parts.py": 260,
           "tests/sensing/test_sensing_all_objects.py": 240, "tests/test_experiment_shard.py": 240,
           "tests/test_experiment_fig13.py": 160, "tests/test_experiment_mixed.py": 110}


def pytest_collection_modifyitems(config, items):
    def unit(item):
        path = item.nodeid.split("::")[0]
        return GROUPS.get(path, path)

    # pytest's -m selection runs after this hook: rank only what `make test` (-m "not slow") or
    # `make test-slow` (-m slow) will run, or the heaviest deselected unit would take the first
    # place and the database build would start only when both workers run out of other work
    expr = (config.getoption("markexpr") or "").strip()
    kept = {"slow": lambda i: i.get_closest_marker("slow") is not None,
            "not slow": lambda i: i.get_closest_marker("slow") is None}.get(expr, lambda i: True)
    needs_db: dict[str, bool] = {}
    for item in items:
        item.add_marker(pytest.mark.xdist_group(unit(item)))
        if kept(item):
            u = unit(item)
            needs_db[u] = needs_db.get(u, False) or "db45" in item.fixturenames   # the closure: true45, ...
    first = max((u for u in needs_db if needs_db[u]), key=lambda u: WEIGHTS.get(u, 0), default=None)

    # The heaviest unit first (its worker builds db45 and its true geometry, about 110 s, under a
    # file lock); then the units that need no db45, so that the other worker has work instead
    # of waiting on that lock; then the rest, longest first. A stable sort: tests keep their
    # order within a unit.
    def rank(item):
        u = unit(item)
        return (0 if u == first else 1 if not needs_db.get(u, False) else 2, -WEIGHTS.get(u, 0))

    items.sort(key=rank)
