"""Shared fixtures. The paper45 database is built once per test session into a temporary cache."""

import os

import numpy as np
import pytest

os.environ.setdefault("JAX_PLATFORMS", "cpu")

import tactile_jax as tj  # noqa: E402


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
