"""Noise-free partial views of database objects at random poses, shared by the estimator tests."""

from tactile_jax import partial_view  # noqa: F401  (the public helper; tests import it from here)
