"""Shared fixtures. The paper45 database is built once into the shared test cache (a file lock
makes the pytest workers wait for the first one's build instead of building it twice), and the
persistent XLA compilation cache lets every worker and every CLI subprocess a test starts reuse
what another one compiled."""

import fcntl
import os
from contextlib import contextmanager
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[1]
os.environ.setdefault("JAX_PLATFORMS", "cpu")
# one cache folder for the databases and (under xla/) the compiled programs; subprocesses inherit it
os.environ.setdefault("TACTILE_JAX_CACHE", str(ROOT / ".cache" / "tactile_jax"))

import tactile_jax as tj  # noqa: E402  (turns the compilation cache on, under TACTILE_JAX_CACHE)


@contextmanager
def file_lock(path: Path):
    """An exclusive lock on ``path`` across processes (pytest-xdist workers)."""
    path.parent.mkdir(parents=True, exist_ok=True)
    with open(path, "w") as f:
        fcntl.flock(f, fcntl.LOCK_EX)
        try:
            yield
        finally:
            fcntl.flock(f, fcntl.LOCK_UN)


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
    with file_lock(cache_dir / "paper45.lock"):
        return tj.load_database("paper45", out=cache_dir, progress=False)


@pytest.fixture
def rng():
    return np.random.default_rng(1234)


@pytest.fixture(scope="session")
def true45(db45):
    """The simulator's true geometry (SDFs and triangles) of the 45 objects."""
    from tactile_jax.sensing import true_geometry_from_database
    return true_geometry_from_database(db45)
