"""Shared fixtures. The paper45 database is built once per test session into a temporary cache."""

import os

import numpy as np
import pytest

os.environ.setdefault("JAX_PLATFORMS", "cpu")
# Persistent XLA compilation cache, shared by the pytest workers and the CLI subprocesses the tests
# start (they inherit the environment): most of the suite's time is compilation, and several
# modules compile the same run function at the same shapes. Keyed by the HLO, so it never changes
# a result; a stale entry is only a miss.
os.environ.setdefault("JAX_COMPILATION_CACHE_DIR",
                      os.path.join(os.path.dirname(os.path.dirname(os.path.abspath(__file__))), ".cache", "jax"))
os.environ.setdefault("JAX_PERSISTENT_CACHE_MIN_COMPILE_TIME_SECS", "1")

import jax  # noqa: E402

import tactile_jax as tj  # noqa: E402

jax.config.update("jax_compilation_cache_dir", os.environ["JAX_COMPILATION_CACHE_DIR"])
jax.config.update("jax_persistent_cache_min_compile_time_secs",
                  float(os.environ["JAX_PERSISTENT_CACHE_MIN_COMPILE_TIME_SECS"]))


@pytest.fixture(scope="session")
def cache_dir(tmp_path_factory):
    return tmp_path_factory.mktemp("db_cache")


@pytest.fixture(scope="session")
def db45(cache_dir) -> "tj.ObjectDatabase":
    """The full built-in database, built with default parameters (about a minute on 2 cores)."""
    return tj.load_database("paper45", out=cache_dir, progress=False)


@pytest.fixture
def rng():
    return np.random.default_rng(1234)


@pytest.fixture(scope="session")
def true45(db45):
    """The simulator's true geometry (SDFs and triangles) of the 45 objects."""
    from tactile_jax.sensing import true_geometry_from_database
    return true_geometry_from_database(db45)
