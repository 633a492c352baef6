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
